"""One-step-ahead slope predictors for eq. (8), cheap enough for a 1 kHz loop.

The paper predicts θ_{t+1} with "ARIMA" and gives no order.  A statsmodels
refit per sample costs ~50 ms (``extend()`` ~3 ms), over a 1 ms budget, so the
loop uses an online estimator and statsmodels is the offline oracle
(:mod:`vtfic.analysis.arima_oracle`).  All predictors work elementwise on
arrays of any shape (batch axes first, legs last) and keep their state in a
plain dict of arrays, so a controller can snapshot and restore it.

``arima-rls``: AR(p) on the differenced series Δθ_t = θ_t − θ_{t−1}, fitted by
recursive least squares with forgetting λ — an online ARIMA(p,1,0) without
constant.  Forecast θ̂_{t+1} = θ_t + Σ_i w_i·Δθ_{t+1−i}.  Numerical guards
(reconstruction.md §2 (8), §3): P is kept symmetric, its trace is scaled back
to a cap (on a constant series P grows by 1/λ per step without bound), and a
coefficient estimate outside ±bound is rejected for that step.

``kalman``: constant-rate model [θ, r] (r per step), F = [[1,1],[0,1]], H = [1,0];
θ̂_{t+1} = θ + r.  ``hold``: θ̂ = θ_t.  ``linear``: θ̂ = 2θ_t − θ_{t−1}.
"""

from __future__ import annotations

import numpy as np

from .params import PredictorParams


def init_state(p: PredictorParams, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Fresh predictor state for leg arrays of ``shape``."""
    z = np.zeros(shape)
    state = {"last": z.copy(), "started": np.zeros(shape, dtype=bool)}
    if p.kind == "arima-rls":
        n = p.ar_order
        state["w"] = np.zeros(shape + (n,))
        state["lags"] = np.zeros(shape + (n,))   # [Δθ_t, Δθ_{t−1}, …]
        state["P"] = np.broadcast_to(np.eye(n) * p.initial_covariance, shape + (n, n)).copy()
    elif p.kind == "kalman":
        state["level"] = z.copy()
        state["rate"] = z.copy()
        state["P"] = np.broadcast_to(np.eye(2), shape + (2, 2)).copy()
    return state


def _rls_update(p: PredictorParams, state: dict, d: np.ndarray) -> None:
    """Fit Δθ_t ≈ w·lags_{t−1}, then shift d into the lags (in place on fresh arrays)."""
    phi = state["lags"]
    P = state["P"]
    w = state["w"]
    lam = p.forgetting
    p_phi = (P * phi[..., None, :]).sum(-1)                # P·φ
    denom = lam + (phi * p_phi).sum(-1)
    gain = p_phi / denom[..., None]
    err = d - (w * phi).sum(-1)
    w_new = w + gain * err[..., None]
    P_new = (P - gain[..., :, None] * p_phi[..., None, :]) / lam
    P_new = 0.5 * (P_new + np.swapaxes(P_new, -1, -2))
    trace = np.trace(P_new, axis1=-2, axis2=-1)
    scale = np.where(trace > p.covariance_trace_cap, p.covariance_trace_cap / np.maximum(trace, 1e-300), 1.0)
    P_new = P_new * scale[..., None, None]
    ok = np.all(np.isfinite(w_new), axis=-1) & np.all(np.abs(w_new) <= p.coefficient_bound, axis=-1)
    ok &= np.all(np.isfinite(P_new), axis=(-2, -1))
    state["w"] = np.where(ok[..., None], w_new, w)
    state["P"] = np.where(ok[..., None, None], P_new, P)
    lags = np.empty_like(phi)
    lags[..., 1:] = phi[..., :-1]
    lags[..., 0] = d
    state["lags"] = lags


def _kalman_update(p: PredictorParams, state: dict, theta: np.ndarray) -> None:
    lvl, rate, P = state["level"], state["rate"], state["P"]
    # predict with F = [[1, 1], [0, 1]]
    lvl_p = lvl + rate
    p00 = P[..., 0, 0] + 2 * P[..., 0, 1] + P[..., 1, 1] + p.kalman_q_level
    p01 = P[..., 0, 1] + P[..., 1, 1]
    p11 = P[..., 1, 1] + p.kalman_q_rate
    # correct with the measurement θ_t (H = [1, 0])
    s = p00 + p.kalman_r
    k0, k1 = p00 / s, p01 / s
    innov = theta - lvl_p
    started = state["started"]
    state["level"] = np.where(started, lvl_p + k0 * innov, theta)
    state["rate"] = np.where(started, rate + k1 * innov, 0.0)
    P_new = np.empty_like(P)
    P_new[..., 0, 0] = (1 - k0) * p00
    P_new[..., 0, 1] = P_new[..., 1, 0] = (1 - k0) * p01
    P_new[..., 1, 1] = p11 - k1 * p01
    state["P"] = np.where(started[..., None, None], P_new, P)


def update(p: PredictorParams, state: dict[str, np.ndarray], theta: np.ndarray) -> np.ndarray:
    """Take θ_t, update ``state`` (its arrays are replaced, never written in place), return θ̂_{t+1}."""
    started = state["started"]
    last = state["last"]
    d = np.where(started, theta - last, 0.0)
    if p.kind == "hold":
        pred = theta
    elif p.kind == "linear":
        pred = theta + d
    elif p.kind == "arima-rls":
        _rls_update(p, state, d)
        pred = theta + (state["w"] * state["lags"]).sum(-1)
    elif p.kind == "kalman":
        _kalman_update(p, state, theta)
        pred = state["level"] + state["rate"]
    else:  # pragma: no cover - guarded by the Literal type
        raise ValueError(f"predictor.kind = {p.kind!r}")
    state["last"] = theta
    state["started"] = np.ones_like(started)
    return pred
