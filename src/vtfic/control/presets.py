"""Named controller presets, each a documented set of options over `ControllerParams` (a
`Preset`: data, which may extend another preset, its ``base``).

``ic``           plain impedance control: FDFE and FCAC off.
``fcac``         IC plus the power feed-forward (18) only.
``ic-adaptive``  baseline (issue 11): IC with adaptive force tracking in the form of Jung, Hsia &
                 Bonitz (2004), Φ_F⁺ = Φ_F + η·(F^e − F^d) taken off the target (docs/controller.md).
``skyhook``      baseline (issue 11): IC with modal skyhook damping (Karnopp) on heave, pitch and roll,
                 the body wrench allocated to the six targets by least squares and tracked by per-leg
                 IC, beside the attitude controller's height and attitude PI (docs/controller.md).
``lqr-preview``  baseline (issue 11): ``recommended``'s leg chain, the body's force-level terms from a full-body
                 LQR with integral action (`.lqr`), and wheelbase preview: RH and LH take the terrain RF
                 and LF saw, delayed by l/v0 less a lead, differentiated by a zero-phase fit (`.preview`).
``vtfic-paper``  the paper as printed, only made finite: slope of the foot's own
                 path (7), v_hit0 = v0/sinθ (guarded), the m^e·g·cosθ feed-through
                 of (10), the printed force form (15)/(17) with K^d·Ẋ^a, an
                 instantaneous trigger (window = one period), FCAC on F^df − F^e
                 without error saturation.  Positive velocity feedback: it fails.
``vtfic``        the project's default repair, closest to the paper that works:
                 terrain-slope observer, v_hit0 from the normal approach speed
                 (relative-impact form), ΔF_max trigger on a 20 ms past window,
                 FCAC with |e| saturated at 500 N.
``vtfic-ff``     terrain-slope observer with the velocity-level feed-forward form
                 F^dis = K^d·v̂_z + B^d·â_z, FCAC acting on F^d − F^e.
``dob``          baseline (issue 11): the terrain observer's X̂^e through a second-order Q
                 filter whose states give v̂ and â, F^dis = K^d·v̂ + B^d·â, always on (no
                 trigger), FCAC acting on F^d − F^e (docs/controller.md, "dob").
``recommended``  the project's best deployable controller on the six-leg robots: ``dob``'s feed-forward
                 with a faster chain, M^d = 0.34 kg·s (M^d/B^d = 0.7 ms), a Q filter at 360 rad/s, ζ = 0.6,
                 and FCAC's K = 9·10⁻⁵; tuned with ``vtfic tune`` on the paper's scenarios on both robots
                 (examples/sweeps/tune-recommended.yaml; docs/controller.md).  Stable on P2 contact; on
                 the single leg's P1 contact its FCAC gain exceeds K_max (``vtfic stability``).
``oracle``       not deployable: the true slope under the foot (``slope.source = 'oracle'``) in the
                 ``ff`` form with the ``linear`` predictor, so â is the exact change of the terrain's
                 velocity one period ahead, with ``recommended``'s M^d = 0.34 kg·s: exact knowledge of the
                 terrain at the foot through the best deployable chain.  A bound on the reduced plants,
                 where the foot is a point; on MuJoCo it is given the wheel centre's path and is still no
                 bound: the ``ff`` form does not model the leg's response there (docs/controller.md).
                 It has no preview of the terrain ahead.

With FDFE, FCAC and the adaptive tracking switched off (and the default impedance: ``oracle`` and
``recommended`` shorten M^d), every preset reduces to ``ic`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..validation import ConfigError, merge, validated
from .params import ControllerParams


@dataclass(frozen=True)
class Preset:
    """A named set of options over `ControllerParams`: data, not code.  ``base``: the preset whose
    options these extend (merged under them), so a preset built on another never copies its options."""

    summary: str
    options: dict[str, Any] = field(default_factory=dict)
    base: str | None = None


PRESETS: dict[str, Preset] = {
    "ic": Preset("plain impedance control (constant target force)"),
    "fcac": Preset("IC + power feed-forward (18) only", {"fcac": {"enabled": True}}),
    "ic-adaptive": Preset(
        "baseline: adaptive force-tracking impedance control (Jung, Hsia & Bonitz 2004)",
        {"adaptive": {"enabled": True}},
    ),
    "skyhook": Preset(
        "baseline: IC with modal skyhook damping of heave, pitch and roll through the targets",
        {"attitude": {"moment_damping": 3000.0, "heave_damping": 3500.0}},
    ),
    "vtfic-paper": Preset(
        "the paper as printed, only made finite (foot-path slope: fails)",
        {
            "fdfe": {
                "enabled": True,
                "slope": {"source": "foot-path"},
                "force_form": "printed",
                "impact": {"v_hit": "paper", "gravity_feedthrough": True},
                "trigger": {"window": None},
            },
            "fcac": {"enabled": True, "error_saturation": None},
        },
    ),
    "vtfic": Preset(
        "repaired VTFIC: terrain-slope observer, relative impact, trigger, FCAC",
        {
            "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "relative-impact"},
            "fcac": {"enabled": True},
        },
    ),
    "vtfic-ff": Preset(
        "VTFIC with the velocity-level feed-forward disturbance force",
        {
            "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "ff"},
            "fcac": {"enabled": True, "error": "d"},
        },
    ),
    "dob": Preset(
        "baseline: disturbance observer — the terrain's motion through a Q filter, fed forward",
        {
            "fdfe": {
                "enabled": True,
                "slope": {"source": "terrain-observer"},
                "force_form": "dob",
                "trigger": {"enabled": False},
            },
            "fcac": {"enabled": True, "error": "d"},
        },
    ),
    # tuned: examples/sweeps/tune-recommended.yaml on both robots (docs/controller.md)
    "recommended": Preset(
        "the project's best deployable controller: dob, tuned (docs/controller.md)",
        {
            "impedance": {"M_d": 0.34},
            "fdfe": {"dob": {"omega": 360.0, "zeta": 0.6}},
            "fcac": {"K": 9.0e-5},
        },
        base="dob",
    ),
    "lqr-preview": Preset(
        "baseline: full-body LQR with integral action and wheelbase preview, on recommended's legs",
        {"fdfe": {"preview": {"enabled": True}}, "attitude": {"lqr": {"enabled": True}}},
        base="recommended",
    ),
    "oracle": Preset(
        "not deployable: the true slope under the foot fed forward, a faster law (a bound, reduced plants)",
        {
            "impedance": {"M_d": 0.34},  # recommended's: the bound has the best deployable chain's lag
            "fdfe": {
                "enabled": True,
                "slope": {"source": "oracle"},
                "force_form": "ff",
                "predictor": {"kind": "linear"},
                "trigger": {"enabled": False},
            },
            "fcac": {"enabled": True, "error": "d"},
        },
    ),
}


def _options(name: str) -> dict[str, Any]:
    """A preset's own options over its base's, resolved down the chain of bases."""
    p = PRESETS[name]
    return merge(_options(p.base), p.options) if p.base else dict(p.options)


#: every preset's options, each resolved through its bases
PRESET_OPTIONS: dict[str, dict[str, Any]] = {name: _options(name) for name in PRESETS}
PRESET_SUMMARY: dict[str, str] = {name: p.summary for name, p in PRESETS.items()}


def preset(name: str, **overrides: Any) -> ControllerParams:
    """The `ControllerParams` of a named preset, with nested ``overrides`` applied."""
    if name not in PRESET_OPTIONS:
        raise ConfigError(f"controller preset = {name!r}: must be one of {', '.join(PRESET_OPTIONS)}")
    return validated(ControllerParams, merge(merge(ControllerParams().model_dump(), PRESET_OPTIONS[name]), overrides))
