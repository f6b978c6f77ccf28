"""MuJoCo experiments: servo bandwidth, real-time factor, the cross-check against the reduced plant."""

from __future__ import annotations

import math
import time

import numpy as np

from ..control import Command

BANDWIDTH_FREQS = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0, 80.0, 120.0, 160.0, 200.0)   # [Hz]


def servo_response(legs: str = "tendon", servo: str = "pd", freqs=BANDWIDTH_FREQS, amplitude: float = 0.002,
                   servo_options: dict | None = None) -> dict:
    """Gain and phase of the measured foot height (FK of the sensed cylinder lengths) against a
    sinusoidal foot reference of ``amplitude`` [m], all six legs at once, robot standing on flat
    ground (the legs loaded by the ground's spring-damper), at each frequency [Hz].

    Returns {"freq_hz", "gain", "phase_deg", "bandwidth_hz"} with the −3 dB bandwidth
    interpolated (None if the gain stays above 1/√2).
    """
    from ..mujoco.params import MujocoParams
    from ..mujoco.plant import MujocoPlant
    from ..terrain.field import TrackTerrain
    params = MujocoParams(legs=legs, servo={"kind": servo, **(servo_options or {})})
    gains, phases = [], []
    for f in freqs:
        plant = MujocoPlant(TrackTerrain(), 0.0, params=params, bandwidth_hz=None)
        m = plant.reset()
        base = np.asarray(m.foot_height, float).copy()
        T = 1e-3
        cycles = max(3, int(math.ceil(0.3 * f)))
        n = int(round((cycles + 2) / f / T))
        t = np.arange(1, n + 1) * T
        ref = amplitude * np.sin(2 * math.pi * f * t)
        vel = np.diff(np.concatenate([[0.0], ref])) / T
        meas = np.empty(n)
        for k in range(n):
            m = plant.step(Command(np.full(6, vel[k]), base + ref[k], np.zeros(6)), T)
            meas[k] = float(np.mean(m.foot_height - base))
        keep = t >= 2.0 / f                       # skip two periods of transient
        s, c = np.sin(2 * math.pi * f * t[keep]), np.cos(2 * math.pi * f * t[keep])
        y = meas[keep] - meas[keep].mean()
        a, b = 2 * np.mean(y * s), 2 * np.mean(y * c)
        gains.append(math.hypot(a, b) / amplitude)
        phases.append(math.degrees(math.atan2(b, a)))
    bw = None
    for k in range(1, len(freqs)):
        if gains[k] < 1 / math.sqrt(2) <= gains[k - 1]:
            g0, g1 = gains[k - 1], gains[k]
            bw = freqs[k - 1] + (g0 - 1 / math.sqrt(2)) / (g0 - g1) * (freqs[k] - freqs[k - 1])
            break
    return {"freq_hz": list(freqs), "gain": gains, "phase_deg": phases, "bandwidth_hz": bw}
