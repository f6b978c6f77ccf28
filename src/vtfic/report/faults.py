"""The reliability sections of the reproduction report (Markdown): the faults experiment and the body
monitor's redundancy experiment.  Never runs a simulation."""

from __future__ import annotations

from ..analysis.metrics import largest
from ..analysis.tables.faults import FaultRow, Faults, MonitorFaultRow, Redundancy
from ..interfaces import MODE_NAMES
from .markdown import cell_text as _f
from .markdown import table as _table


def _ms(seconds: float | None) -> str:
    """A time [s] as a cell in whole ms ("—" for None)."""
    return _f(None if seconds is None else 1e3 * seconds, ".0f")


def faults_section(res: Faults, false_modes: dict[str, int]) -> str:
    """The reliability section (Markdown) of the faults experiment: the summary figures (with ``false_modes``,
    the fault-free runs' mode changes per preset), a row per fault case (latency and recovery [ms], worst mode,
    non-finite and out-of-limit commands, guard trips, roll [deg], dev_f [N]), the packet-loss and jitter sweeps,
    and links to the fault timelines."""
    t, sf, sd, cr, kt = res.totals, res.sensor_failed, res.sensor_dead, res.config_rejection, res.kill_test
    worst_other = max((v for v in sf.other_legs_dev_ratio.values() if v is not None), default=None)
    lines = [
        "## Reliability: faults, degraded modes, results that are never lost",
        "",
        "Six-leg robot, single slope, 1 m/s, `vtfic`; each fault lasts 0.3 s and starts in the phase named "
        "(leg faults on RM). Latency: first rejected sample or mode change of the faulty leg after onset "
        "(— : never detected); recovery: back to `vtfic` after the fault ends. The supervisor's rules are in "
        "docs/faults.md.",
        "",
        "| figure | value |",
        "|---|---|",
        f"| non-finite commands, all {t.cases} fault cases | {t.non_finite_commands} |",
        f"| commands beyond the velocity or stroke limit, all fault cases | {t.commands_beyond_limits} |",
        f"| runs that completed | {'all' if t.all_completed else 'not all'} |",
        "| false mode changes in the fault-free runs (per preset) | "
        + ", ".join(f"{k} {v}" for k, v in false_modes.items())
        + " |",
        f"| RM force sensor failed from 0.3 s: run completes, max attitude | {sf.max_abs_attitude_deg:.2f}° "
        f"({'within' if sf.max_abs_attitude_deg <= 5 else 'beyond'} ±5°) |",
        f"| … other legs' dev_f / fault-free (worst) | {_f(worst_other, '.2f')} "
        f"({'within' if worst_other is not None and worst_other <= 1.25 else 'beyond'} 1.25×) |",
        f"| RM force sensor dead (reads 0 N) from 0.3 s: worst mode, other legs' dev_f / fault-free "
        f"(worst) | {MODE_NAMES[sd.worst_mode]}, {_f(sd.other_legs_dev_ratio, '.2f')} "
        f"({'within' if (sd.other_legs_dev_ratio or 0) <= 1.25 else 'beyond'} 1.25×) |",
        f"| config rejection cases rejected with a message naming the key | {cr.rejected_with_key}/{cr.cases} |",
        f"| SIGKILL at random moments ({kt.trials} runs) | {kt.complete} complete and verified, "
        f"{kt.incomplete} marked incomplete, {kt.corrupt} corrupt |",
    ]
    lines += ["", "### Fault cases", ""]
    rows = []
    for name, r in res.cases.items():
        d = r if isinstance(r, FaultRow) else None  # the baseline has no fault to detect
        rows.append(
            [
                name,
                _ms(d.latency_s if d else None),
                d.named if d else "—",
                _ms(d.recovery_s if d else None),
                MODE_NAMES[d.max_mode if d else 0],
                r.non_finite_commands,
                r.commands_beyond_limits,
                r.guard_trips,
                _f(r.max_abs_roll_deg, ".2f"),
                r.dev_f_RM_N,
                _f(d.others_dev_ratio if d else None, ".2f"),
                _f(d.others_dev_ratio_after if d else None, ".2f"),
            ]
        )
    lines.append(
        _table(
            [
                "case",
                "latency [ms]",
                "named",
                "recovery [ms]",
                "worst mode",
                "non-finite cmds",
                "beyond limits",
                "guard trips",
                "max |roll| [deg]",
                "dev_f RM [N]",
                "other legs' dev_f × (worst)",
                "… after the fault's end",
            ],
            rows,
        )
    )
    lines += [
        "",
        "Named: what the first mode change blames (a leg, the IMU, or the whole robot); the body monitor "
        "(docs/redundancy.md) names biased, drifting and dead sensors the supervisor alone cannot see. "
        "Other legs' dev_f ×: the worst other leg's dev_f over the fault-free run's, over the whole run and "
        "from the fault's end on (the recovery's cost, against the same window without the fault).",
        "",
        "### Packet loss and control-period jitter",
        "",
    ]
    rows = []
    for preset, by_rate in res.sweeps.packet_loss.items():
        for rate, v in by_rate.items():
            rows.append([preset, f"loss {100 * rate:g} %", v.dev_f_RM_N, _f(v.dev_roll_deg, ".3f")])
    for preset, by_steps in res.sweeps.jitter.items():
        for j, v in by_steps.items():
            rows.append([preset, f"jitter ±{j} × 0.25 ms", v.dev_f_RM_N, _f(v.dev_roll_deg, ".3f")])
    lines.append(_table(["preset", "link", "dev_f RM [N]", "dev roll [deg]"], rows))
    lines.append("")
    for name in ("force-nan", "force-stuck", "force-dropout", "imu-nan"):
        lines.append(f"![{name} timeline](figures/faults_timeline_{name}.png)\n")
    return "\n".join(lines)


def redundancy_section(res: Redundancy) -> str:
    """The body monitor: noise levels, the fault cases (latency [ms], what was named, the worst mode, the other
    legs' dev_f ratio, peak attitude [deg]), the false-detection sweep (docs/redundancy.md)."""
    cal, fd = res.calibration, res.false_detections
    lines = [
        f"## Body monitor on the {res.plant} plant",
        "",
        "Six forces, the IMU and the body equations as one sensor (docs/redundancy.md). Fault cases on the "
        "single slope at 1 m/s with `vtfic`, each fault from 0.3 s to the end.",
        "",
        "Noise levels re-measured over the calibration runs: " + ", ".join(f"{k} {v:g}" for k, v in cal) + ".",
        "",
    ]
    rows = []
    for name, r in res.cases.items():
        if not isinstance(r, MonitorFaultRow):  # the baseline
            continue
        ratio = largest(r.other_legs_dev_ratio.values()) if r.other_legs_dev_ratio else None
        rows.append(
            [
                name,
                _ms(r.latency_s),
                r.named or "—",
                "yes" if r.isolated else "no",
                r.max_mode,
                _f(ratio, ".2f"),
                _f(r.peak_attitude_deg, ".2f"),
            ]
        )
    lines.append(
        _table(
            [
                "case",
                "detected after [ms]",
                "named",
                "right",
                "worst mode",
                "other legs' dev_f × (worst)",
                "peak attitude [deg]",
            ],
            rows,
        )
    )
    lines += [
        "",
        f"Fault-free sweep: {fd.runs} runs, {fd.detections} alarms "
        f"({len(fd.runs_with_detections)} runs; {fd.acted} changed a mode), {fd.envelope} envelope activations "
        f"({len(fd.runs_with_envelope)} runs), largest residual {fd.peak_residual:.2f} noise levels, "
        f"peak attitude {fd.peak_attitude_deg:.1f}°.",
        "",
    ]
    if fd.runs_with_detections or fd.runs_with_envelope:
        lines.append(
            "Runs with an alarm or an envelope activation: "
            + ", ".join(sorted(set(fd.runs_with_detections) | set(fd.runs_with_envelope))[:40])
            + "."
        )
    return "\n".join(lines)
