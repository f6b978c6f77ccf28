"""The paper's printed numbers, for side-by-side tables (never used to tune anything)."""

PHASES = ("flat1", "upslope", "downslope", "flat2")

#: Table 2: dev_f [N] of leg RM on the single slope, per phase.
TABLE2 = {
    1.0: {"ic": (34.7, 166.3, 553.1, 181.3), "vtfic": (25.6, 71.2, 104.2, 66.3)},
    2.0: {"ic": (43.1, 375.1, 673.1, 512.7), "vtfic": (25.8, 91.7, 151.9, 108.7)},
}

#: Fig. 10: settling time [s] to the 10 % band, target 600 N from 0.
FIG10_SETTLING = {"linear": 2.3, "log": 5.0, "quadratic": 5.4, "none": 6.3}
#: Fig. 11: settling time [s] by power order m.
FIG11_SETTLING = {0: 6.3, 2: 2.3, 3: 1.3, 4: 3.4}

PAPER_K = 4.5e-5
