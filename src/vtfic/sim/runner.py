"""One runner for every plant: ``simulate(plant, controller, duration, target)``.

Each control period k: the plant's measurement at t_k goes to the controller,
whose command is applied over (t_k, t_k + T].  Row k of the result holds the
measurement at t_k and what the controller computed from it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..control import VTFICController
from ..control.api import ControllerFailure
from ..plants.base import Plant, substeps
from ..trajectory import BODY_SIGNALS, SIGNALS, Result


def simulate(
    plant: Plant,
    controller: VTFICController,
    duration: float,
    target: Callable[[float], float] | None = None,
    progress: Callable[[float], None] | None = None,
    faults=None,
    observer=None,
) -> Result:
    """Run ``duration`` [s] of closed loop; ``target(t)`` gives F^d [N] (default: the params' F^d).

    ``faults`` (a `vtfic.sim.faults.FaultInjector`) sits between plant and controller.
    ``observer`` (a `vtfic.mcap_log.LiveLog`) may provide the trajectory's arrays (``allocate``),
    is shown them at the start (``start``) and is told each row's index once it is written (``period``).

    A controller of the API's own diagnostics (``diag.<name>`` in its ``diagnostics``) are logged in
    ``Result.diagnostics``.  A controller that fails (`vtfic.control.api.ControllerFailure`: it
    raised, or returned the wrong shape) stops the run: the result holds the periods before the failure
    and ``failure`` says what happened, so that the run directory records the stop.  A plant that ends the
    run early (``plant.ended``: the hardware, once a lost link's stop has been held) gives ``stopped``.
    """
    period = controller.params.period
    substeps(period, plant.dt)  # fails early on a period that is not a whole multiple
    n = period_count(duration, period)
    legs = len(plant.leg_names)
    # an observer may own the arrays (a live log shares them with its writer process)
    empty = getattr(observer, "allocate", None) or (lambda name, shape: np.empty(shape))
    log = {name: empty(name, (n, legs)) for name in SIGNALS}
    time = empty("time", (n,))
    meas = plant.reset()
    body_names = [b for b in BODY_SIGNALS if b in plant.signals()]
    body = {b: empty(b, (n,)) for b in body_names}
    failure = None
    try:
        controller.reset(meas)
    except ControllerFailure as exc:  # its init failed: nothing runs
        failure, n = failure_record(exc), 0
    if observer is not None:
        observer.start(time, log, body, tuple(plant.leg_names))
    f_d0 = controller.params.target_force
    extra: dict[str, np.ndarray] = {}
    stopped = None
    for k in range(n):
        t = meas.time
        f_d = f_d0 if target is None else target(t)
        if faults is not None:
            faults.apply_plant(t, plant)
            seen = faults.measure(meas)
        else:
            seen = meas
        try:
            cmd = controller.step(seen, f_d)
        except ControllerFailure as exc:
            failure, n = failure_record(exc), k
            break
        diag = controller.diagnostics
        if k == 0:
            extra = {name[len("diag.") :]: np.full((n, legs), np.nan) for name in diag if name.startswith("diag.")}
        for name, arr in extra.items():
            arr[k] = diag["diag." + name]
        time[k] = t
        log["F_e"][k] = meas.force
        log["F_d"][k] = f_d
        log["cmd_velocity"][k] = cmd.velocity
        log["cmd_position"][k] = cmd.position
        log["F_sensor"][k] = seen.force
        for name in ("F_df", "F_di", "F_dis", "theta", "theta_hat", "gamma", "contact", "mode", "rejected"):
            log[name][k] = diag[name]
        sig = plant.signals()
        log["terrain_height"][k] = sig["terrain_height"]
        log["foot_x"][k] = sig["foot_x"]
        log["foot_height"][k] = sig["foot_height"]
        for b in body_names:
            body[b][k] = sig[b]
        if observer is not None:
            observer.period(k)
        if progress is not None and k % 500 == 0:
            progress(k / n)
        if k < n - 1:
            meas = plant.step(cmd, period if faults is None else faults.period_for(t))
            stopped = getattr(plant, "ended", None)  # the hardware ended the run (a lost link's held stop)
            if stopped is not None:
                n = k + 1
                break
    plant.close()  # a plant's end-of-run checks and outputs (MuJoCo: warnings, video)
    counters = run_counters(controller, plant, 0 if faults is None else faults.injected)
    if failure is not None or stopped is not None:  # the rows written before the failure or the end
        time, log, body = time[:n], {k: v[:n] for k, v in log.items()}, {k: v[:n] for k, v in body.items()}
        extra = {k: v[:n] for k, v in extra.items()}
    return Result(
        time=time,
        leg_names=tuple(plant.leg_names),
        signals=log,
        counters=counters,
        body=body,
        diagnostics=extra,
        failure=failure,
        stopped=stopped,
    )


def period_count(duration: float, period: float) -> int:
    """The control periods of a run of ``duration`` [s], the rows of its trajectory: t = 0, T, …, duration."""
    return int(round(duration / period)) + 1


def failure_record(exc: ControllerFailure) -> dict:
    """A controller's failure as a run records it (``Result.failure``, the manifest's ``failure``)."""
    return {"controller": exc.controller, "period": exc.period, "time_s": exc.time, "message": str(exc)}


def run_counters(controller, plant, faults_injected: int) -> dict:
    """The counters of a finished run (the controller's, the plant's end stops, the faults injected)."""
    return {
        "non_finite_commands": controller.non_finite_commands,
        "rejected_samples": controller.rejected_samples,
        "stroke_hits": int(plant.stroke_hits),
        "mode_changes": controller.mode_changes,
        "guard_trips": controller.guard_trips,
        "guard_log": controller.guard_log,
        "monitor": controller.monitor,
        "faults_injected": faults_injected,
    }
