"""statsmodels ARIMA as the offline oracle for the online slope predictors (tests, benchmark).

Too slow for the 1 kHz loop (a refit costs tens of ms, ``extend()`` milliseconds),
which is why the controller predicts online (`vtfic.control.compiled._predict`).
"""

from __future__ import annotations

import warnings

import numpy as np


def fit(series: np.ndarray, order=(2, 1, 0)):
    """Fit ARIMA(order) without trend; returns the statsmodels results object."""
    from statsmodels.tsa.arima.model import ARIMA

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ARIMA(np.asarray(series, float), order=order, trend="n").fit()


def one_step_forecasts(series: np.ndarray, order=(2, 1, 0), start: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-step-ahead forecasts of series[start:] from a fit on the whole series, and the AR coefficients.

    Element i is the forecast of ``series[start + i]`` made with data up to ``start + i − 1``.
    """
    res = fit(series, order)
    n = len(series)
    start = n // 2 if start is None else start
    pred = res.predict(start=start, end=n - 1)
    ar = np.asarray(res.arparams)
    return np.asarray(pred), ar
