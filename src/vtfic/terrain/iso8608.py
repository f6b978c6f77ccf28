"""ISO 8608 random road profiles.

Displacement PSD (one-sided, spatial frequency n [cycles/m]):
``G_d(n) = G_d(n0)·(n/n0)^(−w)``, n0 = 0.1 cycles/m, w = 2, with the class
geometric means G_d(n0) = 16, 64, 256, 1024, 4096 ×10⁻⁶ m³ for classes A–E.

Synthesis: on an x grid of spacing dx, Fourier amplitudes sqrt(G_d(n)·Δn/2)
with random phases (seeded generator), inverse FFT; frequencies outside
[n_min, n_max] are zero.  Several tracks are made with the same PSD and a
lateral correlation ρ_jk = exp(−|y_j − y_k|/L_c) by mixing independent
profiles with the Cholesky factor of the correlation matrix.
"""

from __future__ import annotations

import numpy as np

N0 = 0.1  # [cycles/m]
CLASS_GD0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}  # [m³]


def target_psd(road_class: str, n: np.ndarray, waviness: float = 2.0) -> np.ndarray:
    """G_d(n) [m³] of an ISO 8608 class."""
    return CLASS_GD0[road_class] * (np.asarray(n, float) / N0) ** (-waviness)


def profile(
    road_class: str,
    length: float,
    dx: float,
    rng: np.random.Generator,
    n_min: float = 0.02,
    n_max: float = 5.0,
    waviness: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(x, z) of one random profile [m] with the class's PSD on [n_min, n_max]."""
    if road_class not in CLASS_GD0:
        raise ValueError(f"ISO 8608 class = {road_class!r}: must be one of {', '.join(CLASS_GD0)}")
    m = int(np.ceil(length / dx)) + 1
    m += m % 2
    n = np.fft.rfftfreq(m, dx)
    dn = n[1] - n[0]
    amp = np.zeros(n.shape)
    band = (n >= n_min) & (n <= n_max)
    amp[band] = np.sqrt(target_psd(road_class, n[band], waviness) * dn / 2.0)
    spec = amp * np.exp(1j * rng.uniform(0, 2 * np.pi, n.shape)) * m
    z = np.fft.irfft(spec, m)
    return np.arange(m) * dx, z


def correlated_tracks(
    road_class: str,
    ys: list[float],
    length: float,
    dx: float,
    rng: np.random.Generator,
    correlation_length: float = 1.0,
    **kw,
) -> tuple[np.ndarray, dict[float, np.ndarray]]:
    """Profiles for each lateral position in ``ys``, same PSD, correlated laterally."""
    ys = sorted(set(float(y) for y in ys))
    base = [profile(road_class, length, dx, rng, **kw) for _ in ys]
    x = base[0][0]
    raw = np.array([b[1] for b in base])
    corr = np.exp(-np.abs(np.subtract.outer(ys, ys)) / correlation_length)
    chol = np.linalg.cholesky(corr)
    mixed = chol @ raw
    return x, {y: mixed[i] for i, y in enumerate(ys)}


def welch_psd(z: np.ndarray, dx: float, segment: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD estimate [m³] (Hann-windowed, 50 % overlap) — used to validate profiles."""
    from scipy.signal import welch

    n, p = welch(z, fs=1.0 / dx, nperseg=min(segment, len(z)), detrend="constant")
    return n, p
