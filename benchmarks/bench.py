"""Benchmark (not a test): prints medians over repeats and ratios measured side by side in one run.

    .venv/bin/python benchmarks/bench.py [--repeats 7]

* controller step time per preset, single leg (shape (1,)) and six legs (shape (6,));
* online predictor update against statsmodels ``extend()`` and a full refit on the same series;
* simulation real-time factor (simulated time / wall time) per preset, single leg and six legs;
* the MuJoCo plant's real-time factor per leg model: physics alone, plant, closed loop.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

from vtfic.analysis import arima_oracle
from vtfic.control import PRESET_OPTIONS, Measurement, PredictorParams, VTFICController, predictors, preset
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario


def median_time(fn, repeats: int, inner: int) -> float:
    """Median over ``repeats`` of the mean time of ``inner`` calls [s]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner)
    return statistics.median(out)


def controller_steps(repeats: int) -> None:
    print("controller step time [µs], median over repeats")
    print(f"  {'preset':12s}{'1 leg':>10s}{'6 legs':>10s}{'6/1':>8s}")
    rng = np.random.default_rng(0)
    for name in PRESET_OPTIONS:
        row = []
        for n in (1, 6):
            c = VTFICController(preset(name), (n,))
            ms = [Measurement(force=600 + 50 * rng.standard_normal(n), foot_height=-0.12 + 1e-4 * k * np.ones(n),
                              foot_velocity=0.1 * np.ones(n), speed=1.0, time=1e-3 * k) for k in range(200)]
            c.reset(ms[0])
            it = iter(range(1, 10**9))

            def step():  # fresh, advancing time stamps: the supervisor's normal (quiet) path
                k = next(it)
                c.step(Measurement(**{**ms[k % 200].__dict__, "time": 1e-3 * k}))
            row.append(median_time(step, repeats, 2000))
        print(f"  {name:12s}{row[0] * 1e6:10.1f}{row[1] * 1e6:10.1f}{row[1] / row[0]:8.2f}")


def predictor_vs_statsmodels(repeats: int) -> None:
    rng = np.random.default_rng(1)
    series = np.cumsum(np.cumsum(rng.normal(scale=1e-4, size=600)))
    p = PredictorParams(kind="arima-rls")
    state = predictors.init_state(p, (1,))
    for s in series[:-1]:
        predictors.update(p, state, np.array([s]))
    online = median_time(lambda: predictors.update(p, state, np.array([series[-1]])), repeats, 2000)
    res = arima_oracle.fit(series[:-1], (2, 1, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        extend = median_time(lambda: res.extend(series[-1:]).forecast(1), repeats, 5)
        refit = median_time(lambda: arima_oracle.fit(series, (2, 1, 0)).forecast(1), max(3, repeats // 2), 1)
    print("slope predictor, one update + forecast (series of 600 samples)")
    print(f"  online arima-rls        {online * 1e6:10.1f} µs")
    print(f"  statsmodels extend()    {extend * 1e6:10.1f} µs   ratio {extend / online:8.0f}×")
    print(f"  statsmodels full refit  {refit * 1e6:10.1f} µs   ratio {refit / online:8.0f}×")


def realtime_factor(repeats: int) -> None:
    print("simulation real-time factor, single slope 1 m/s (2.42 s simulated, T = 1 ms; "
          "leg dt = 0.25 ms, hexapod dt = 0.5 ms)")
    print(f"  {'preset':12s}{'leg':>10s}{'hexapod':>10s}")
    for name in PRESET_OPTIONS:
        row = []
        for plant in ("leg", "hexapod"):
            sc = load_scenario("single-slope", [f"plant.kind={plant}"], control={"preset": name})
            walls = []
            for _ in range(max(3, repeats // 2)):
                t0 = time.perf_counter()
                run_scenario(sc)
                walls.append(time.perf_counter() - t0)
            row.append(sc.duration() / statistics.median(walls))
        print(f"  {name:12s}{row[0]:9.2f}×{row[1]:9.2f}×")


def mujoco_realtime_factor(repeats: int) -> None:
    """MuJoCo plant, single slope 1 m/s, 1 s simulated: physics alone, plant, closed loop (median of repeats)."""
    import importlib.util
    if importlib.util.find_spec("mujoco") is None:
        print("MuJoCo real-time factor: skipped (pip install 'vtfic[mujoco]')")
        return
    from vtfic.experiments.mujoco import realtime_factors
    med = realtime_factors(1.0, max(3, repeats // 2))
    print("MuJoCo real-time factor (single slope 1 m/s, dt = T = 1 ms, median; goals: closed ≥ 5×, tendon ≥ 15× "
          "in closed loop)")
    cols = ("mujoco_step", "plant", "closed_loop_ic", "closed_loop_vtfic")
    print(f"  {'legs':8s}" + "".join(f"{c:>20s}" for c in cols))
    for legs in ("closed", "tendon"):
        print(f"  {legs:8s}" + "".join(f"{med[legs][c]:19.2f}×" for c in cols))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    controller_steps(args.repeats)
    predictor_vs_statsmodels(args.repeats)
    realtime_factor(args.repeats)
    mujoco_realtime_factor(args.repeats)


if __name__ == "__main__":
    main()
