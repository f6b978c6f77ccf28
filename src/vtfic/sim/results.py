"""Writing a run's result directory; every file is written atomically.

Layout of ``DIR``: ``scenario.yaml`` (resolved), ``metrics.json``,
``timeseries.csv`` (``time`` then ``<signal>_<leg>`` columns, SI units, see
:data:`vtfic.sim.runner.SIGNALS`), ``force.png``, ``position.png``.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import yaml

from .runner import BODY_SIGNALS, SIGNALS, Result


_UMASK = os.umask(0)
os.umask(_UMASK)


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write via a temporary file in the same folder, flush, fsync, rename: never half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are ordinary files
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, obj) -> None:
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def timeseries_csv(result: Result) -> str:
    cols = ["time"]
    data = [result.time]
    for name in SIGNALS:
        for i, leg in enumerate(result.leg_names):
            cols.append(f"{name}_{leg}")
            data.append(result.signals[name][:, i])
    for name in BODY_SIGNALS:
        if name in result.body:
            cols.append(name)
            data.append(result.body[name])
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    return buf.getvalue()


def write_run(out: Path, scenario_dict: dict, metrics: dict, result: Result, figures: dict[str, bytes]) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "scenario.yaml", yaml.safe_dump(scenario_dict, sort_keys=False, allow_unicode=True))
    write_atomic(out / "timeseries.csv", timeseries_csv(result))
    for name, png in figures.items():
        write_atomic(out / name, png)
    write_json(out / "metrics.json", metrics)  # last: its presence marks a complete run
