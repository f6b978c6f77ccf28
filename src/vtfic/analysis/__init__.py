"""vtfic.analysis: the metrics of a run (docs/metrics.md), the stability of the in-contact force loop, and the
statsmodels ARIMA oracle of the online slope predictors."""
