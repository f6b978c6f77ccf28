"""vtfic.experiments: the named experiments (``vtfic experiment NAME``, ``vtfic reproduce``; each returns
``(results, figures)``), the config rejection catalogue and the verdicts on the paper's claims C1–C11."""
