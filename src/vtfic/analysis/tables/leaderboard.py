"""The leaderboard's tables (`vtfic.leaderboard.run`), as ``results.json`` and ``leaderboard.json`` store
them (docs/leaderboard.md).

Results key → model: ``leaderboard`` → `Leaderboard`, which is also the whole of ``vtfic leaderboard``'s
own ``leaderboard.json``.  A terrain's cell is the sweep's row of one run as it is (`SweepRow`): metric
paths are the sweep's own language (docs/sweep.md).  RM's phase lists are in the order of
`vtfic.reference.PHASES` (flat1, upslope, downslope, flat2).
"""

from __future__ import annotations

from pydantic import Field

from . import Table

#: one run's row of a sweep's runs.csv: metric path (``summary.dev_f_mean_N``, ``dev_f.RM.upslope``, …) or
#: ``status`` → its value in the metric's unit (docs/metrics.md); None where the run gave none
SweepRow = dict[str, float | str | None]


class Terrain(Table):
    """One terrain of the leaderboard and every preset's run on it."""

    #: the terrain family's id (``single-slope``, ``iso8608``, ``random-3``, …)
    family: str
    #: a robustness terrain (changed ground, latency, noise): left out of the score and of the columns
    robustness: bool
    #: preset → its run's sweep row
    presets: dict[str, SweepRow]

    def metric(self, preset: str, path: str) -> float | None:
        """``preset``'s figure at metric path ``path`` on this terrain, in the metric's unit; None where the
        preset did not run here or the run gave no number."""
        value = self.presets.get(preset, {}).get(path)
        return value if isinstance(value, float | int) else None


class PresetRow(Table):
    """One preset's row of a plant's table: its score and the columns aggregated over the terrains (the
    robustness family's left out, but for ``robust_dev_f_mean_N`` and ``unsafe_runs``).  None: no terrain gave
    the figure."""

    #: geometric mean over the terrains of (dev_f_mean + 1 N) / (IC's + 1 N) [-]; IC scores 1
    score: float | None
    #: the six legs' mean force deviation over the run, averaged over the terrains [N]
    dev_f_mean_N: float | None
    #: the front legs' mean dev_f, averaged over the terrains [N]
    dev_f_front_N: float | None
    #: the hind legs' mean dev_f, averaged over the terrains [N]
    dev_f_hind_N: float | None
    #: RM's dev_f per phase on the single slope at 1 m/s [N]
    RM_1mps: list[float | None]
    #: RM's dev_f per phase on the single slope at 2 m/s [N]
    RM_2mps: list[float | None]
    #: roll deviation, averaged over the terrains [deg]
    dev_roll_deg: float | None
    #: pitch deviation, averaged over the terrains [deg]
    dev_pitch_deg: float | None
    #: the largest peak attitude max(|roll|, |pitch|) on any terrain [deg]
    peak_attitude_deg: float | None
    #: RMS of the body height's second difference (heave acceleration), averaged over the terrains [m/s²]
    rms_heave_acc: float | None
    #: the longest total time a leg's force was ≤ 0 (a wheel off the ground) on any terrain [s]
    liftoff_s: float | None
    #: the largest commanded stroke |X^c − X^c(0)| on any terrain [m]
    stroke_max_m: float | None
    #: time any leg's command was within 1 mm of a stroke end, summed over the terrains [s]
    stroke_end_s: float | None
    #: RMS commanded acceleration (the effort), averaged over the terrains [m/s²]
    rms_cmd_acc: float | None
    #: the work the actuators exchange with the ground, Σ∫|F^e·Ẋ^a| dt over the legs, averaged over the
    #: terrains [J]
    power_abs_J: float | None
    #: guard trips, summed over the terrains (count)
    guard_trips: int
    #: the six legs' mean dev_f on the robustness terrains, averaged [N]
    robust_dev_f_mean_N: float | None
    #: the same geometric mean as the score, against the plant's bound instead of IC, over the terrains where
    #: the bound ran (`BoundRow`): the ``oracle`` preset on the reduced plant, the stored MuJoCo bound on MuJoCo
    #: (the key keeps the name it had when the oracle was the only bound) [-]; None without a bound (and for
    #: the bound itself)
    oracle_gap: float | None
    #: the terrains (the robustness family's too) where the peak attitude exceeded the unsafe bound, each as
    #: "terrain peak°"
    unsafe_runs: list[str]


class Goal(Table):
    """One of issue 11's goals for the ``recommended`` preset on one plant."""

    #: what the goal asks, in words
    goal: str
    #: whether it is met; None where it could not be judged (no oracle on this plant)
    met: bool | None
    #: each miss, with its terrain and figures
    misses: list[str]


class Goals(Table):
    """Issue 11's goals for the ``recommended`` preset on one plant (`vtfic.leaderboard.goals`)."""

    #: below IC in every non-flat phase of every terrain
    beats_ic: Goal
    #: peak attitude within the margin of IC's
    attitude: Goal
    #: no guard trips, no mode changes
    quiet: Goal
    #: below the paper's printed VTFIC
    paper: Goal
    #: within the goal's factor of the plant's bound's dev_f (the key named when the oracle was the only bound)
    oracle: Goal

    def in_order(self) -> tuple[Goal, ...]:
        """The goals in the order the leaderboard lists them."""
        return (self.beats_ic, self.attitude, self.quiet, self.paper, self.oracle)


class BoundRow(Table):
    """A plant's bound: what the gap to the bound is measured against."""

    #: its key in the terrains' presets: ``oracle`` (the reduced plant) or ``mujoco-bound``
    reference: str
    #: what it is, in words
    source: str
    #: the (non-robustness) terrains where it ran, the gap's terrains
    terrains: list[str]
    #: terrains whose stored bound was found on a scenario since changed (left out; rerun it)
    stale: list[str]
    #: RM's dev_f per phase on the single slope at 1 m/s [N]; None where the bound did not run
    RM_1mps: list[float | None]
    #: RM's dev_f per phase on the single slope at 2 m/s [N]
    RM_2mps: list[float | None]


class PlantBoard(Table):
    """The leaderboard on one six-leg plant."""

    #: terrain label (``single slope 1 m/s``, ``muddy road``, …) → the terrain and its runs
    terrains: dict[str, Terrain]
    #: preset → its row
    table: dict[str, PresetRow]
    #: the presets in the leaderboard's order (`vtfic.leaderboard.ranking`)
    ranking: list[str]
    #: the best-scoring deployable preset with no unsafe run; None if there is none
    best: str | None
    #: the ``recommended`` preset's goals; None (no ``goals`` key written) where it did not run
    goals: Goals | None = Field(default=None, exclude_if=lambda v: v is None)
    #: the plant's bound (`BoundRow`); None in a leaderboard written before the bounds
    bound: BoundRow | None = Field(default=None, exclude_if=lambda v: v is None)


class PaperRow(Table):
    """The paper's printed VTFIC row."""

    #: RM's dev_f per phase on the single slope at 1 m/s (Table 2) [N]
    RM_1mps: list[float]
    #: RM's dev_f per phase on the single slope at 2 m/s (Table 2) [N]
    RM_2mps: list[float]
    #: the six legs' mean dev_f on the multi-slope course (Table 4) [N]
    multi_slope_dev_f_N: float


class Leaderboard(Table):
    """``leaderboard``: every preset on the leaderboard's terrains, per six-leg plant (also ``leaderboard.json``)."""

    #: the fast set of terrains
    fast: bool
    #: the presets (and named controllers) asked for, in order
    presets: list[str]
    #: six-leg plant (``hexapod``, ``mujoco``) → its leaderboard
    plants: dict[str, PlantBoard]
    #: a run whose peak roll or pitch exceeds this is unsafe [deg]
    unsafe_deg: float
    #: how the score is computed, in words
    score: str
    #: the paper's printed VTFIC row
    paper: PaperRow
    #: the leaderboard's wall time [s]
    wall_s: float
