"""``map-preview``: a built-in chain of the ``dob`` form whose legs read the terrain's motion from the
terrain map ahead of them, falling back to their own reactive estimate wherever the map is not valid.

A controller of the API (`vtfic.control.api`) at the ``"residual"`` level over its ``base`` preset (default
``recommended``): the stack and the chain are the base's, and the step adds to each leg's target F^di the
difference between the map's feed-forward and the chain's own, so that where the map is valid the leg's
F^dis is

    F^dis = K^d·(v̂ + τ·â) + B^d·â,   v̂ = v0·c'(s*),  â = v0²·c''(s*),   s* = v0·lead

(the ``'dob'`` form's, `vtfic.control.compiled._dob_force`, with its saturations), where c is the leg's
wheel-centre path from the map (`vtfic.control.terrain_map.TerrainPreview`) and c', c'' come from a
least-squares quadratic over the samples within ``window`` of s* (a zero-phase fit: the map is already in
the leg's future, so the smoothing costs no lag).  ``lead`` [s] is how far ahead the leg reads: the chain's
own lag (measurement, M^d/B^d and the actuator: about 8 ms with ``recommended``, docs/preview.md).

The chain's own F^dis comes from a twin of the base chain (`vtfic.control.api.BuiltinTargets`) that sees
the same checked observations, so it equals the wrapped chain's period by period.  A leg keeps its own
estimate when a sample of its window is not valid (unseen, stale or too uncertain: the map's gates), when
the fitted curvature is within ``significance`` standard errors of zero (propagated from the map's cells: on
flat ground and along straight slopes the map's noise is not fed forward), or when v0 is below
``min_speed``.  The ``preview_used`` diagnostic says which legs read the map in each period.
"""

from __future__ import annotations

import numpy as np

from ..validation import Params, field
from .api import BuiltinTargets, Observation, PlantFacts
from .map_read import fit


def fit_motion(offsets: np.ndarray, heights: np.ndarray, std: np.ndarray, centre, half_width: float):
    """(c', c'', σ of c', σ of c'') per leg (n,), or (m, n) for a ``centre`` of m rows, of a weighted
    least-squares quadratic in s about ``centre`` [m] (a number, one per leg, or (m, n)) over the samples of
    ``heights`` (n, K) [m] at ``offsets`` (K,) [m] within ``half_width`` [m] of it, each weighted by the map's
    own σ ``std`` (n, K) [m], the σs of the fit propagated from them; NaN where a sample of the window is
    missing or fewer than four lie in it (compiled: `vtfic.control.map_read.fit`)."""
    n = heights.shape[0]
    centres = np.asarray(centre, float)
    rows = np.ascontiguousarray(np.broadcast_to(centres, (centres.shape[0] if centres.ndim == 2 else 1, n)))
    out = np.empty((4, *rows.shape))
    fit(offsets, heights, std, rows, float(half_width), out)
    return tuple(v if centres.ndim == 2 else v[0] for v in out)


def _feed(params, constants, view, speed: float, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The map's F^dis [N] per leg read at ``centre`` (m, n) [m] ahead of each hub (m readings of every leg,
    fitted in one call; the 'dob' form with its saturations), and its σ [N] from the cells' noise (module
    docstring); both (m, n)."""
    k_d, b_d, tau, v_max, a_max = constants
    slope, curvature, slope_std, curvature_std = fit_motion(view.offsets, view.height, view.std, centre, params.window)
    # the curvature shrunk towards zero by `significance` of its σ: flat ground's noise feeds nothing
    shrunk = np.sign(curvature) * np.maximum(np.abs(curvature) - params.significance * curvature_std, 0.0)
    v = np.clip(speed * slope, -v_max, v_max)
    a = np.clip(speed * speed * shrunk, -a_max, a_max)
    noise = np.hypot(k_d * speed * slope_std, (b_d + k_d * tau) * speed * speed * curvature_std)
    return k_d * (v + tau * a) + b_d * a, noise


def check_map(params, state, view, chain, time: float) -> np.ndarray:
    """The legs' verdict on the map (0: trusted; 1: a leg's own terrain estimate under its hub disagrees with
    it; 2: the sensor is silent, its newest scan overdue; 3: the sensor repeats itself, a frozen driver; 4: its
    newest scan failed the map's innovation test), the filtered differences updated in ``state``.  The verdict
    is the robot's, for every leg: a sensor's fault is every track's, and a front leg meets the faulty ground
    before the legs behind it."""
    at = int(np.argmin(np.abs(view.offsets)))
    own = chain.controller.state.terrain_est[0]  # X̂^e under each foot: the twin chain's terrain observer
    difference = view.height[:, at] - own
    seen = np.isfinite(difference)
    first = seen & ~np.isfinite(state["offset"])
    state["offset"] = np.where(first, difference, state["offset"])
    state["difference"] = np.where(first, difference, state["difference"])
    # the fast difference against its slow mean: a plant's constant offset between the ground and what the
    # leg's observer calls terrain (MuJoCo's wheel and soft ground) is no fault, a change of it is
    state["difference"] = np.where(
        seen, state["difference"] + state["alpha"] * (difference - state["difference"]), state["difference"]
    )
    state["offset"] = np.where(
        seen, state["offset"] + state["alpha_slow"] * (difference - state["offset"]), state["offset"]
    )
    size = np.abs(state["difference"] - state["offset"])
    size = np.where(np.isfinite(size), size, 0.0)
    state["distrust"] = np.where(state["distrust"], size > 0.5 * params.consistency, size > params.consistency)
    verdict = 1.0 if state["distrust"].any() else 0.0
    if time - view.newest > state["overdue"]:
        verdict = 2.0
    if view.repeated:
        verdict = 3.0
    if view.rejected:
        verdict = 4.0
    # a verdict holds until the map has been trusted for `recovery_time`: a fault's ground stays in the map
    if verdict > 0:
        state["latched"], state["since"] = verdict, time
    elif state["latched"] > 0 and time - state["since"] < params.recovery_time:
        verdict = state["latched"]
    else:
        state["latched"] = 0.0
    return np.full(own.shape, verdict)


class MapReadParams(Params):
    """How a controller's legs read the terrain map, and check it against their own terrain estimates
    (`check_map`): the options shared by the controllers that read the map."""

    window: float | None = field(
        None,
        unit="m",
        gt=0,
        le=0.5,
        doc="half-width of the quadratic fit along the path; None: 25 mm on a point contact, 15 mm under a "
        "wheel (whose dilated path has no sharper feature than its rim)",
    )
    min_speed: float = field(0.05, unit="m/s", ge=0, le=10, doc="below this v0 every leg stays reactive")
    max_shift: float = field(
        0.005,
        unit="m",
        gt=0,
        le=1,
        doc="a leg reads the map only where the registration's σ (the odometry's believed σ × the travel since "
        "the ground was seen) is within this: a feed-forward misplaced by more than a fraction of the chain's "
        "own lag (v0 × 8 ms = 16 mm at 2 m/s) costs more than it gives",
    )
    max_force_std: float = field(
        25.0,
        unit="N",
        gt=0,
        le=1e5,
        doc="a leg reads the map only where the force the map's noise feeds (σ propagated from the cells "
        "through the fit) is within this; elsewhere it stays reactive",
    )

    consistency: float = field(
        0.008,
        unit="m",
        gt=0,
        le=1,
        doc="the map under a hub may differ from the leg's own terrain estimate by this much (filtered over "
        "consistency_time); beyond it the leg distrusts the map until the difference halves",
    )
    consistency_time: float = field(0.02, unit="s", gt=0, le=1, doc="the difference's low-pass time constant")
    consistency_memory: float = field(
        1.0, unit="s", gt=0, le=600, doc="the time constant of its slow mean, the plant's own offset"
    )
    recovery_time: float = field(
        0.5, unit="s", ge=0, le=60, doc="a fault's verdict holds until the map has been trusted this long"
    )


def read_window(params: MapReadParams, plant: PlantFacts) -> float:
    """The fit's half-width [m]: ``params.window``, else 15 mm under a wheel (MuJoCo), 25 mm on a point contact."""
    if params.window is not None:
        return params.window
    return 0.015 if plant.contact_radius > 0 else 0.025


def registration_std(state: dict, view, ahead: float) -> np.ndarray:
    """Each leg's registration σ [m] of the ground ``ahead`` [m] of its hub: the odometry's believed σ × the
    travel since that ground was seen (1 km where it never was)."""
    at = int(np.argmin(np.abs(view.offsets - ahead)))
    return state["odometry_std"] * np.nan_to_num(view.travel[:, at], nan=1e3, posinf=1e3)


def check_state(params, plant: PlantFacts) -> dict:
    """`check_map`'s state at the start of a run, with the odometry's believed σ (`registration_std`)."""
    return {
        "odometry_std": plant.preview.odometry_std if plant.preview is not None else 0.0,
        # a scan is overdue once older than the sensor's latency and three of its intervals
        "overdue": (1e-3 * plant.preview.latency_ms + 3.0 / plant.preview.rate_hz) if plant.preview else np.inf,
        "difference": np.zeros(plant.n_legs),  # the map less the leg's own estimate, filtered [m]
        "offset": np.full(plant.n_legs, np.nan),  # its slow mean [m] (consistency_memory)
        "alpha_slow": min(1.0, plant.period / params.consistency_memory),
        "distrust": np.zeros(plant.n_legs, dtype=bool),
        "alpha": min(1.0, plant.period / params.consistency_time),
        "latched": 0.0,  # the last fault's verdict, held for recovery_time [s] after it last held
        "since": -np.inf,
    }


class MapPreview:
    """``recommended``'s chain, each leg's feed-forward read from the terrain map where that is good enough
    (module docstring; docs/preview.md)."""

    level = "residual"
    reads_preview = True

    class Params(MapReadParams):
        """The map preview's own options; the chain's are the base preset's (``control.options``)."""

        base: str = field("recommended", doc="the built-in preset of the 'dob' form whose chain it extends")
        lead: float | None = field(
            None,
            unit="s",
            ge=0,
            le=0.1,
            doc="read the map v0·lead ahead of the hub; None: 4 ms on a point contact (the reduced plants), "
            "2 ms under a wheel (MuJoCo)",
        )
        significance: float = field(
            2.0,
            unit="",
            ge=0,
            le=100,
            doc="the map's curvature is shrunk towards zero by this many of its standard errors (soft "
            "thresholding: noise on flat ground is not fed forward)",
        )
        relative_std: float = field(
            0.5,
            unit="",
            ge=0,
            le=10,
            doc="and a σ up to this fraction of the map's F^dis itself (a kink's feed is large and its timing "
            "uncertain: a half-right kick beats a late one)",
        )

    @staticmethod
    def init(params, plant: PlantFacts, obs: Observation):
        """The base chain's twin, and the stack's dob constants."""
        stack = plant.stack_params
        assert stack is not None  # the wrapper always gives the resolved stack
        dob, imp = stack.fdfe.dob, stack.impedance
        wheel = plant.contact_radius > 0
        resolved = {
            "lead": params.lead if params.lead is not None else (0.002 if wheel else 0.004),
            "window": read_window(params, plant),
        }
        return {
            "params": params.model_copy(update=resolved),
            "chain": BuiltinTargets(params.base, plant),
            "constants": (imp.K_d, imp.B_d, dob.lead, dob.velocity_max, dob.acceleration_max),
            "sign": -1.0 if stack.fdfe.target_sign == "minus" else 1.0,
        } | check_state(params, plant)

    @staticmethod
    def step(params, state, obs: Observation):
        """Offsets on the base chain's F^di [N]: the map's F^dis in place of the chain's own, where valid."""
        params = state["params"]  # with the plant's lead and window (init)
        chain = state["chain"]
        chain.targets(obs)
        diag = chain.controller.diagnostics
        sign = state["sign"]
        own = (diag["F_df"] - obs.target_force) / sign  # the F^dis the chain applied
        n = own.shape[0]
        offsets = np.zeros(n)
        used = np.zeros(n)
        view = obs.preview
        speed = float(np.mean(obs.speed))
        fault = np.zeros(n)
        if view is not None:
            fault = check_map(params, state, view, chain, obs.time)
        if view is not None and speed >= params.min_speed:
            centre = speed * params.lead
            # the registration: the ground may lie σ_x = odometry_std·travel off; the feed's spread over ±σ_x
            sigma_x = registration_std(state, view, centre)
            feeds, noises = _feed(
                params, state["constants"], view, speed, centre + np.stack([np.zeros(n), sigma_x, -sigma_x])
            )
            mine, noise = feeds[0], noises[0]
            spread = 0.5 * np.abs(feeds[1] - feeds[2])
            # the cells' noise must be small outright; the timing's may grow with the feed (a kink's is large)
            timing = params.max_force_std + params.relative_std * np.abs(mine)
            ok = (noise <= params.max_force_std) & (spread <= timing) & (sigma_x <= params.max_shift)
            ok &= (diag["contact"] > 0.5) & (fault == 0)
            offsets = np.where(ok, sign * (mine - own), 0.0)
            used = ok.astype(float)
        return state, offsets, {"preview_used": used, "own_F_dis": own, "preview_fault": fault}
