"""Force convergence acceleration controller (FCAC), eq. (18).

The printed ``K·(F^df−F^e)^m·SIGN(F^df−F^e)^{m+1}`` equals ``K·sign(e)·|e|^m``
for integer m; the ``|e|^m`` form is defined for every real m ≥ 0 (m = 0 is a
relay).  ``e`` is saturated before the power: at K = 4.5e-5, m = 3 the feed is
152 N at e = 150 N but 9.7 kN at e = 600 N.
"""

from __future__ import annotations

from .params import FCACParams


def feed_slope(p: FCACParams, error: float) -> float:
    """dFeed/de [1] at the error e [N], the saturation applied."""
    e = abs(error) if p.error_saturation is None else min(abs(error), p.error_saturation)
    if p.form == "power":
        if p.m == 0:
            return 0.0  # a relay has zero slope away from e = 0
        if e == 0 and p.m < 1:
            return float("inf")
        return p.K * p.m * e ** (p.m - 1)
    if p.form == "log":
        return p.K / (1.0 + e)
    return p.K


def frozen_gain(p: FCACParams, error: float) -> float:
    """d(F^e − F^di)/dF^e = 1 + dFeed/de at the error e (the loop gain the sampling sees)."""
    return 1.0 + feed_slope(p, error)
