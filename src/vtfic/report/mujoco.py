"""The MuJoCo backend's own section of the reproduction report (Markdown): servo bandwidths, the cross-check
against the reduced robot, the leg models and the real-time factors.  Never runs a simulation."""

from __future__ import annotations

from pathlib import Path

from ..analysis.tables.mujoco import Clip, ClipError, MujocoBackend, ServoError
from .markdown import cell_text as _f
from .markdown import table as _table


def mujoco_backend_section(res: MujocoBackend) -> str:
    """Servo bandwidths, the cross-check against the reduced plant, real-time factors, the clip."""
    lines = [
        "## MuJoCo backend: servos, cross-check, speed",
        "",
        "The 3D robot of docs/mujoco.md (model counts in src/vtfic/mujoco/README.md). Foot height measured "
        "through the forward kinematics of the sensed cylinder lengths; the servo response is that of all six "
        "legs' feet to a 2 mm sinusoidal reference, robot standing on the soft ground.",
        "",
    ]
    rows = []
    for name, r in res.servo.items():
        if isinstance(r, ServoError):
            rows.append([name, "fails: " + r.error[:90], "—", "—"])
        else:
            k10 = r.freq_hz.index(10.0) if 10.0 in r.freq_hz else 0
            rows.append(
                [
                    name,
                    _f(r.bandwidth_hz, ".1f") if r.bandwidth_hz else f"> {r.freq_hz[-1]:g}",
                    _f(max(r.gain), ".2f"),
                    _f(r.phase_deg[k10], ".0f"),
                ]
            )
    lines.append(_table(["legs, servo", "−3 dB bandwidth [Hz]", "peak gain", "phase at 10 Hz [deg]"], rows))
    lines.append("\n![servo response](figures/mj_servo_response.png)\n")
    cc = res.cross_check
    inertia = ", ".join(f"{x:.1f}" for x in cc.composite_inertia_kgm2)
    lines += [
        "### Cross-check against the reduced plant (0.5 m/s)",
        "",
        f"The reduced hexapod runs with MuJoCo's composite inertia (roll, pitch, yaw: {inertia} kg·m²). "
        "Tolerances (tests/test_mujoco.py): static loads within 3 %, RM's dev_f on the up- and downslope "
        "within a factor 1.6, peak roll within a factor 2. Where they differ by design: MuJoCo's wheel is a "
        "wheel rolling over the profile (its hub path rounds corners), the legs have inertia, the "
        "measurement is one step (1 ms) old, and the wheels drive the robot (traction and slope reactions "
        "pitch it); the reduced plant's foot is a point moved at exactly v0.",
        "",
    ]
    rows = []
    for case, d in cc.cases.items():
        for plant, run in (("hexapod", d.hexapod), ("mujoco", d.mujoco)):
            rows.append(
                [case, plant, " / ".join(f"{x:.0f}" for x in run.static_load_N)]
                + [_f(run.dev_f_RM.get(p), ".1f") for p in ("upslope", "downslope", "flat2")]
                + [_f(run.max_abs_roll_deg, ".2f"), _f(run.max_abs_pitch_deg, ".2f")]
            )
    lines.append(
        _table(
            [
                "case",
                "plant",
                "static loads (last 0.3 s) [N]",
                "dev_f RM upslope",
                "dev_f RM downslope",
                "dev_f RM flat2",
                "max |roll| [deg]",
                "max |pitch| [deg]",
            ],
            rows,
        )
    )
    lm = res.leg_models
    # the loop-closure residual is the closed chain's alone (the tendon legs have none)
    closure = {legs: r.loop_closure_m if legs == "closed" else None for legs, r in lm.items()}
    lines += [
        "",
        "### Closed-chain against tendon legs (single slope, VTFIC, 1 m/s)",
        "",
        "Loop-closure residual: distance between each rod's end and its ball on the plate, sampled every "
        "10 ms (the tendon legs have none).",
        "",
    ]
    lines.append(
        _table(
            [
                "legs",
                "dev_f RM upslope",
                "dev_f RM downslope",
                "dev_f RM flat2",
                "max |roll| [deg]",
                "max |pitch| [deg]",
                "closure mean [mm]",
                "closure max [mm]",
            ],
            [
                [
                    legs,
                    _f(r.dev_f_RM["upslope"], ".1f"),
                    _f(r.dev_f_RM["downslope"], ".1f"),
                    _f(r.dev_f_RM["flat2"], ".1f"),
                    _f(r.max_abs_roll_deg, ".2f"),
                    _f(r.max_abs_pitch_deg, ".2f"),
                    _f(1e3 * c.mean_m, ".3f") if (c := closure[legs]) is not None else "—",
                    _f(1e3 * c.max_m, ".3f") if c is not None else "—",
                ]
                for legs, r in lm.items()
            ],
        )
    )
    rtf = res.realtime_factor
    lines += [
        "",
        "### Real-time factor (simulated time / wall time, control period 1 ms)",
        "",
        "Goals: ≥ 5× for the closed-chain legs, ≥ 15× for the tendon legs, with the controller in the loop "
        "(not met: docs/mujoco.md, Speed).  Median of 3 repeats (1 with --fast), leg models interleaved, "
        "in the main process with no other run going; the closed loop excludes the plant's 0.3 s settling.",
        "",
    ]
    lines.append(
        _table(
            [
                "legs",
                "MuJoCo step alone",
                "plant (zero command)",
                "closed loop, IC",
                "closed loop, VTFIC",
                "VTFIC, runner's loop",
            ],
            [
                [
                    legs,
                    *(f"{x:.2f}×" for x in (r.mujoco_step, r.plant, r.closed_loop_ic, r.closed_loop_vtfic)),
                    "—" if r.runner_loop_vtfic is None else f"{r.runner_loop_vtfic:.2f}×",
                ]
                for legs, r in rtf.items()
            ],
        )
    )
    clip = res.clip
    lines += [
        "",
        "### Clip",
        "",
        (
            f"[Single slope, VTFIC, 1 m/s, MuJoCo (MP4)](figures/{Path(clip.path).name}): contact-force arrows and "
            "one force bar per leg (LF, LM, LH, RH, RM, RF; full bar 1200 N, tick at 600 N)."
            if isinstance(clip, Clip)
            else f"Not rendered on this machine: {clip.error if isinstance(clip, ClipError) else 'no clip requested'}."
        ),
        "",
    ]
    return "\n".join(lines)
