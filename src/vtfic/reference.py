"""The paper's printed numbers, for side-by-side tables (never used to tune anything); a leaf module."""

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

#: Table 4 (multi-slope, experiment): dev roll/pitch [deg], mean force deviation of six legs [N].
TABLE4 = {
    "ic": {
        "dev_roll_deg": 2.55,
        "dev_pitch_deg": 1.65,
        "dev_f_N": 333.1,
        "peak_attitude_deg": 7.67,
        "max_pos_err_m": 0.02,
    },
    "vtfic": {
        "dev_roll_deg": 0.92,
        "dev_pitch_deg": 0.45,
        "dev_f_N": 122.6,
        "peak_attitude_deg": 2.2,
        "max_pos_err_m": 0.0038,
    },
}
#: §4.1 text on Table 3 (its body is lost): IC dev_α ≥ 1.7° (max 3.4°), VTFIC < 0.7°, best reduction 79.4 %;
#: Fig. 19: IC beyond ±5°, VTFIC within ±1.82°.
TABLE3_TEXT = {
    "ic_dev_min_deg": 1.7,
    "ic_dev_max_deg": 3.4,
    "vtfic_dev_max_deg": 0.7,
    "best_reduction": 0.794,
    "ic_peak_deg": 5.0,
    "vtfic_peak_deg": 1.82,
}
#: Fig. 14: target-force swing without the trigger.
FIG14_SWING_N = 500.0
