"""The six-leg experiments' tables (`vtfic.experiments.hexapod`): the single slope (Tables 2 and 3), the
muddy road (Figs. 13–14) and the multi-slope course (Table 4), on the reduced hexapod or on MuJoCo.

Results key → model: ``hexapod_single_slope`` and ``mujoco_single_slope`` → `SingleSlope`,
``hexapod_muddy_road`` and ``mujoco_muddy_road`` → `MuddyRoad`, ``hexapod_multi_slope`` and
``mujoco_multi_slope`` → `MultiSlope`.

Each run is summarised by one `RunSummary` (the fields every six-leg table shares); a table's row adds
the figures its experiment judges.  Mappings are keyed by data alone: a speed [m/s] (a float), a preset, a leg
(``LF`` … ``RH``), a phase (``flat1``, ``upslope``, ``downslope``, ``flat2`` on the slopes, ``flat`` on the
muddy road, ``all`` for the whole run) or a case label.
"""

from __future__ import annotations

from . import CaseTable, Table

#: phase → value; ``None`` where the phase's window holds no sample (an empty window)
Phases = dict[str, float | None]


class RunSummary(Table):
    """One run's figures on a six-leg plant (`vtfic.analysis.metrics.compute`'s, for the legs kept).
    Every measured figure may be ``None``: the metrics write a non-finite value (a run that diverged) as null.

    * ``dev_roll_deg``, ``dev_pitch_deg``: phase → RMS of the body's roll, pitch against 0 [deg], eq. (24);
    * ``max_abs_roll_deg``, ``max_abs_pitch_deg``: the largest |roll|, |pitch| over the run [deg];
    * ``non_finite_commands``: non-finite commands caught by the output guard (count);
    * ``max_abs_cmd_velocity``: the largest |Ẋ^c| commanded [m/s];
    * ``dev_f``: leg → phase → RMS of F^e − F^d [N], eq. (23);
    * ``suspension_s``: leg → phase → time with the foot off the ground (F^e = 0) [s];
    * ``max_pos_err_m``: leg → the largest |X^a − (X^e − F^d/k^e)| [m];
    * ``target_swing_N``: leg → max − min of the variable target F^df [N];
    * ``mode_changes``: how many mode changes the supervisor logged (count; 0 in a fault-free run);
    * ``guard_trips``: commands the output guard changed (count, all kinds);
    * ``commands_beyond_limits``: commands beyond the velocity limit or the stroke (count).
    """

    dev_roll_deg: Phases
    dev_pitch_deg: Phases
    max_abs_roll_deg: float | None
    max_abs_pitch_deg: float | None
    non_finite_commands: int
    max_abs_cmd_velocity: float | None
    dev_f: dict[str, Phases]
    suspension_s: dict[str, dict[str, float | None]]
    max_pos_err_m: dict[str, float | None]
    target_swing_N: dict[str, float | None]
    mode_changes: int
    guard_trips: int
    commands_beyond_limits: int


class AttitudeRatios(Table):
    """A preset's whole-run attitude deviation over IC's (dimensionless): ``roll``, ``pitch``; ``None`` where
    IC's deviation is below 1e-9 deg (no attitude to compare, e.g. the pitch on the single slope)."""

    roll: float | None
    pitch: float | None


class SingleSlopeRow(RunSummary):
    """One preset at one speed on the single slope: the `RunSummary` (all six legs) and

    * ``ratio_to_ic``: phase (``flat1`` … ``flat2``) → RM's dev_f over IC's at the same speed (dimensionless);
      ``None`` where IC's is below 1e-6 N (a quiet phase);
    * ``attitude_ratio_to_ic``: the attitude deviations over IC's (`AttitudeRatios`).
    """

    ratio_to_ic: Phases
    attitude_ratio_to_ic: AttitudeRatios


class SingleSlope(Table):
    """The six-leg single slope (Tables 2 and 3, Figs. 17–19); results key ``hexapod_single_slope``
    (``mujoco_single_slope`` on MuJoCo).

    * ``speeds``: the speeds run [m/s];
    * ``presets``: the presets run, in the report's order;
    * ``table``: speed [m/s] → preset → `SingleSlopeRow` (attitude control on);
    * ``no_attitude``: preset → `RunSummary` at 1 m/s with attitude control off;
    * ``paper_table2``: speed [m/s] → ``ic``/``vtfic`` → phase → the paper's dev_f of RM [N] (Table 2).
    """

    speeds: list[float]
    presets: list[str]
    table: dict[float, dict[str, SingleSlopeRow]]
    no_attitude: dict[str, RunSummary]
    paper_table2: dict[float, dict[str, dict[str, float]]]


class MuddyRow(RunSummary):
    """One controller on the muddy road: the `RunSummary` (all six legs) and

    * ``max_target_swing_N``: the largest target swing (max − min of F^df) over the legs [N];
    * ``mean_dev_f_N``: the mean over the six legs of the whole run's dev_f [N].
    """

    max_target_swing_N: float | None
    mean_dev_f_N: float | None


class MuddyRoad(CaseTable):
    """The muddy road at 1 m/s (Figs. 13–14); results key ``hexapod_muddy_road`` (``mujoco_muddy_road``).

    * ``cases``: case label (``vtfic, trigger on``, ``vtfic, trigger off``, ``ic``; the preset before the
      comma) → `MuddyRow`.

    In ``results.json`` the cases are the table itself (``{"ic": {...}, ...}``, no ``cases`` key): reading
    nests them, writing unnests them.
    """

    cases: dict[str, MuddyRow]


class MultiSlopeRatios(Table):
    """A preset's figures on the multi-slope course over IC's (dimensionless), each ``None`` where IC's is
    below 1e-9: ``mean_dev_f_N``, ``peak_attitude_deg``, ``max_pos_err_bump_legs_m`` (the
    `MultiSlopeRow` fields of those names) and ``dev_roll_deg``, ``dev_pitch_deg`` (whole run)."""

    mean_dev_f_N: float | None
    peak_attitude_deg: float | None
    max_pos_err_bump_legs_m: float | None
    dev_roll_deg: float | None
    dev_pitch_deg: float | None


class MultiSlopeRow(RunSummary):
    """One preset on the multi-slope course: the `RunSummary` (all six legs) and

    * ``mean_dev_f_N``: the mean over the six legs of the whole run's dev_f [N];
    * ``max_pos_err_bump_legs_m``: the largest foot error of the bump legs RM, RF, LM [m];
    * ``max_abs_force_error_N``: the largest |F^e − F^d| over legs and samples [N];
    * ``max_suspension_s``: the longest whole-run suspension over the legs [s];
    * ``peak_attitude_deg``: the larger of max |roll| and max |pitch| [deg];
    * ``ratio_to_ic``: those figures over IC's (`MultiSlopeRatios`).
    """

    mean_dev_f_N: float | None
    max_pos_err_bump_legs_m: float | None
    max_abs_force_error_N: float | None
    max_suspension_s: float | None
    peak_attitude_deg: float | None
    ratio_to_ic: MultiSlopeRatios


class PaperTable4Row(Table):
    """One controller's row of the paper's Table 4: ``dev_roll_deg``, ``dev_pitch_deg`` [deg], ``dev_f_N``
    [N], ``peak_attitude_deg`` [deg], ``max_pos_err_m`` [m]."""

    dev_roll_deg: float
    dev_pitch_deg: float
    dev_f_N: float
    peak_attitude_deg: float
    max_pos_err_m: float


class MultiSlope(Table):
    """The multi-slope course at 1 m/s, F^d = 650 N (Table 4, Figs. 21–23); results key
    ``hexapod_multi_slope`` (``mujoco_multi_slope``).

    * ``table``: preset → `MultiSlopeRow`;
    * ``paper_table4``: ``ic``/``vtfic`` → the paper's row (`PaperTable4Row`).
    """

    table: dict[str, MultiSlopeRow]
    paper_table4: dict[str, PaperTable4Row]
