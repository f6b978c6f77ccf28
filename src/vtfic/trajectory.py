"""A simulated (or recorded) trajectory: the type every metric, report and run directory reads.

A leaf module (numpy only; pyarrow lazily, for the Parquet time series), so analysis and reports do not
depend on the simulator.  It also owns the time series' file formats (`timeseries_parquet`,
`timeseries_csv`, `read_timeseries`), so that writers and readers of run directories share them.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: signals logged per leg: name → (description, unit)
SIGNALS = {
    "F_e": ("contact force F^e (true, at the sample)", "N"),
    "F_d": ("nominal target force F^d", "N"),
    "F_df": ("1st updated target F^df (FDFE output)", "N"),
    "F_di": ("2nd updated target F^di (FCAC output, impedance input)", "N"),
    "F_dis": ("disturbance force estimate F^dis (before Γ)", "N"),
    "theta": ("slope estimate θ_t", "rad"),
    "theta_hat": ("predicted slope θ̂_{t+1}", "rad"),
    "gamma": ("event trigger Γ", "-"),
    "contact": ("contact flag q^f", "-"),
    "foot_height": ("foot height X^a (world; wheel's lowest point on the six-leg plant)", "m"),
    "terrain_height": ("terrain height X^e under the foot", "m"),
    "foot_x": ("foot x along the track", "m"),
    "cmd_velocity": ("commanded foot velocity Ẋ^c", "m/s"),
    "cmd_position": ("commanded foot position X^c (the leg's frame)", "m"),
    "F_sensor": ("force reading the controller saw (after injected faults)", "N"),
    "mode": ("supervisor mode: 0 vtfic, 1 ic, 2 estimated, 3 hold, 4 stop", "-"),
    "rejected": ("a sample of this leg was rejected this cycle", "-"),
}


#: body signals (six-leg plants), each (N,)
BODY_SIGNALS = {
    "body_height": ("body height z", "m"),
    "pitch": ("pitch β, nose up", "rad"),
    "roll": ("roll α, left side up", "rad"),
}


@dataclass
class Result:
    """A simulated trajectory: ``time`` (N,), each leg signal (N, n_legs), body signals (N,).

    ``diagnostics``: a controller of the API's own named diagnostics, each (N, n_legs) (units its own);
    ``failure``: None, or what stopped the run early (the controller, the period, the time [s], the
    message), the trajectory then holding the periods before it; ``stopped``: None, or why the plant ended
    the run early (a lost link: the reason and the time of the stop [s])."""

    time: np.ndarray
    leg_names: tuple[str, ...]
    signals: dict[str, np.ndarray]
    counters: dict[str, Any] = field(default_factory=dict)
    body: dict[str, np.ndarray] = field(default_factory=dict)
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    failure: dict | None = None
    stopped: dict | None = None

    def leg(self, name: str, leg: str) -> np.ndarray:
        """The signal ``name`` of the leg named ``leg``, (N,), in the signal's unit (`SIGNALS`)."""
        return self.signals[name][:, self.leg_names.index(leg)]


TIMESERIES_PARQUET = "timeseries.parquet"
TIMESERIES_CSV = "timeseries.csv"


def timeseries_columns(result: Result) -> dict[str, np.ndarray]:
    """A run's time series as named columns: ``time`` [s], then ``<signal>_<leg>`` (SI units,
    `vtfic.trajectory.SIGNALS`), the body signals, and an API controller's diagnostics
    ``diag.<name>_<leg>`` (its own units)."""
    cols = {"time": result.time}
    for name in SIGNALS:
        for i, leg in enumerate(result.leg_names):
            cols[f"{name}_{leg}"] = result.signals[name][:, i]
    for name in BODY_SIGNALS:
        if name in result.body:
            cols[name] = result.body[name]
    for name, arr in result.diagnostics.items():
        for i, leg in enumerate(result.leg_names):
            cols[f"diag.{name}_{leg}"] = arr[:, i]
    return cols


def timeseries_parquet(result: Result) -> bytes:
    """The time series as a Parquet file (float64 columns, zstd over byte-stream-split floats: about a
    quarter of the CSV's size, written in a tenth of its time)."""
    import pyarrow as pa  # lazily: 0.2 s to import, and only a writer or a reader of runs needs it
    import pyarrow.parquet as pq

    cols = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in timeseries_columns(result).items()}
    # from the arrays' buffers, not pa.array(): that imports pandas (0.3 s) to ask whether it was given a frame
    table = pa.Table.from_arrays(
        [pa.Array.from_buffers(pa.float64(), len(v), [None, pa.py_buffer(v)]) for v in cols.values()], names=list(cols)
    )
    buf = pa.BufferOutputStream()
    pq.write_table(
        table, buf, compression="zstd", compression_level=1, use_dictionary=False, use_byte_stream_split=True
    )
    return buf.getvalue().to_pybytes()


def timeseries_csv(result: Result) -> str:
    """The time series as CSV (``--csv``): a header row, then one row per period, 9 significant digits."""
    cols = timeseries_columns(result)
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    return buf.getvalue()


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """A run directory's time series, column name → array, from ``timeseries.parquet`` or, where the run
    was written with ``--csv``, ``timeseries.csv``."""
    path = Path(path)
    if (path / TIMESERIES_PARQUET).exists():
        import pyarrow.parquet as pq

        table = pq.read_table(path / TIMESERIES_PARQUET)
        return {name: table.column(name).to_numpy() for name in table.column_names}
    if (path / TIMESERIES_CSV).exists():
        with open(path / TIMESERIES_CSV) as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path / TIMESERIES_CSV, delimiter=",", skiprows=1, ndmin=2)
        return {name: data[:, i] for i, name in enumerate(header)}
    raise FileNotFoundError(f"{path}: no {TIMESERIES_PARQUET} or {TIMESERIES_CSV}")
