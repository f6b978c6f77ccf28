"""Named controller presets, each a documented set of options over :class:`ControllerParams`.

``ic``           plain impedance control: FDFE and FCAC off.
``fcac``         IC plus the power feed-forward (18) only.
``ic-adaptive``  baseline (issue 11): IC with adaptive force tracking in the form of Jung, Hsia &
                 Bonitz (2004), Φ_F⁺ = Φ_F + η·(F^e − F^d) taken off the target (:mod:`.adaptive`).
``skyhook``      baseline (issue 11): IC with modal skyhook damping (Karnopp) on heave, pitch and roll,
                 the body wrench allocated to the six targets by least squares and tracked by per-leg
                 IC, beside the attitude controller's height and attitude PI (docs/controller.md).
``lqr-preview``  baseline (issue 11): ``recommended``'s leg chain, the body's force-level terms from a full-body
                 LQR with integral action (:mod:`.lqr`), and wheelbase preview: RH and LH take the terrain RF
                 and LF saw, delayed by l/v0 less a lead, differentiated by a zero-phase fit (:mod:`.preview`).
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

from typing import Any

from ..validation import ConfigError, merge, validated
from .params import ControllerParams

PRESET_OPTIONS: dict[str, dict[str, Any]] = {
    "ic": {},
    "fcac": {"fcac": {"enabled": True}},
    "ic-adaptive": {"adaptive": {"enabled": True}},
    "skyhook": {"attitude": {"moment_damping": 3000.0, "heave_damping": 3500.0}},
    "vtfic-paper": {
        "fdfe": {"enabled": True, "slope": {"source": "foot-path"}, "force_form": "printed",
                 "impact": {"v_hit": "paper", "gravity_feedthrough": True},
                 "trigger": {"window": None}},
        "fcac": {"enabled": True, "error_saturation": None},
    },
    "vtfic": {
        "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "relative-impact"},
        "fcac": {"enabled": True},
    },
    "vtfic-ff": {
        "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "ff"},
        "fcac": {"enabled": True, "error": "d"},
    },
    "dob": {
        "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "dob",
                 "trigger": {"enabled": False}},
        "fcac": {"enabled": True, "error": "d"},
    },
    "recommended": {   # tuned: examples/sweeps/tune-recommended.yaml on both robots (docs/controller.md)
        "impedance": {"M_d": 0.34},
        "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "dob",
                 "dob": {"omega": 360.0, "zeta": 0.6}, "trigger": {"enabled": False}},
        "fcac": {"enabled": True, "error": "d", "K": 9.0e-5},
    },
    "lqr-preview": {   # recommended's leg chain, the wheelbase preview and the body LQR (docs/controller.md)
        "impedance": {"M_d": 0.34},
        "fdfe": {"enabled": True, "slope": {"source": "terrain-observer"}, "force_form": "dob",
                 "dob": {"omega": 360.0, "zeta": 0.6}, "trigger": {"enabled": False}, "preview": {"enabled": True}},
        "fcac": {"enabled": True, "error": "d", "K": 9.0e-5},
        "attitude": {"lqr": {"enabled": True}},
    },
    "oracle": {
        "impedance": {"M_d": 0.34},   # recommended's: the bound has the best deployable chain's lag
        "fdfe": {"enabled": True, "slope": {"source": "oracle"}, "force_form": "ff", "predictor": {"kind": "linear"},
                 "trigger": {"enabled": False}},
        "fcac": {"enabled": True, "error": "d"},
    },
}

PRESET_SUMMARY = {
    "ic": "plain impedance control (constant target force)",
    "fcac": "IC + power feed-forward (18) only",
    "ic-adaptive": "baseline: adaptive force-tracking impedance control (Jung, Hsia & Bonitz 2004)",
    "skyhook": "baseline: IC with modal skyhook damping of heave, pitch and roll through the targets",
    "vtfic-paper": "the paper as printed, only made finite (foot-path slope: fails)",
    "vtfic": "repaired VTFIC: terrain-slope observer, relative impact, trigger, FCAC",
    "vtfic-ff": "VTFIC with the velocity-level feed-forward disturbance force",
    "dob": "baseline: disturbance observer — the terrain's motion through a Q filter, fed forward",
    "recommended": "the project's best deployable controller: dob, tuned (docs/controller.md)",
    "lqr-preview": "baseline: full-body LQR with integral action and wheelbase preview, on recommended's legs",
    "oracle": "not deployable: the true slope under the foot fed forward, a faster law (a bound, reduced plants)",
}


def preset(name: str, **overrides: Any) -> ControllerParams:
    """The :class:`ControllerParams` of a named preset, with nested ``overrides`` applied."""
    if name not in PRESET_OPTIONS:
        raise ConfigError(f"controller preset = {name!r}: must be one of {', '.join(PRESET_OPTIONS)}")
    return validated(ControllerParams, merge(merge(ControllerParams().model_dump(), PRESET_OPTIONS[name]),
                                             overrides))
