"""The single-leg experiments' tables (`vtfic.experiments.single_leg`) and the stability analysis
(`vtfic.analysis.stability.analysis_table`), as ``results.json`` stores them.

Results key → model: ``literal_failure`` → `LiteralFailure`, ``slope_table`` → `SlopeTable`,
``fcac`` → `FcacComparison`, ``stability`` → `StabilityTable`.  Every figure is of leg RM, the
single leg.  Phases are ``flat1``, ``upslope``, ``downslope``, ``flat2`` (`vtfic.reference.PHASES`),
with ``all`` beside them where a metric has it.
"""

from __future__ import annotations

from . import CaseTable, Table


class LegMetrics(Table):
    """RM's figures of one single-leg run on the single slope (`vtfic.analysis.metrics`)."""

    #: phase (and ``all``) → deviation of F^e from F^d [N] (eq. 23); None for an empty window
    dev_f: dict[str, float | None]
    #: phase (and ``all``) → time with the foot off the ground (F^e = 0) [s]
    suspension_s: dict[str, float]
    #: the largest foot position error |X^a − (X^e − F^d/k^e)| [m]; None if not finite
    max_pos_err_m: float | None
    #: the largest |commanded foot velocity| [m/s]; None if not finite
    max_abs_cmd_velocity: float | None


class LiteralFailure(CaseTable):
    """``literal_failure``: the paper-literal FDFE beside IC at 1 m/s on P1."""

    #: controller label (``ic``, ``vtfic-paper``, ``foot-path + printed form``, ``foot-path + relative
    #: impact``) → RM's figures.  In ``results.json`` the cases are the table itself (no ``cases`` key):
    #: reading nests them, writing unnests them.
    cases: dict[str, LegMetrics]


class SlopeCell(LegMetrics):
    """One preset at one speed and contact model of the single-leg slope table."""

    #: commands that were NaN or infinite (0 in a sound run)
    non_finite_commands: int
    #: phase → dev_f / IC's dev_f in the same phase [-]; None where either is missing or IC's is below 1e-6 N
    ratio_to_ic: dict[str, float | None]


class SlopeTable(Table):
    """``slope_table`` (claims C1–C3 on one leg): every preset × speed × contact model on the single slope."""

    #: the speeds v0 run [m/s], in order
    speeds: list[float]
    #: the presets run, in order
    presets: list[str]
    #: contact model (``P1``, ``P2``) → speed v0 [m/s] → preset → its cell
    table: dict[str, dict[float, dict[str, SlopeCell]]]
    #: the paper's Table 2: speed v0 [m/s] → ``ic`` or ``vtfic`` → phase → dev_f [N]
    paper_table2: dict[float, dict[str, dict[str, float]]]


class FcacCase(Table):
    """One feed-forward's step response (target 600 N from zero) at one FCAC gain."""

    #: the FCAC gain K [N^(1−m)] for the power form, [N] for the log form; None without FCAC, or where no K
    #: settled
    K: float | None
    #: time to enter the 10 % band for good [s]; None if it never settles
    settling_s: float | None
    #: overshoot in % of the step [%]; None where no K settled
    overshoot_pct: float | None
    #: F^e oscillates in the last second (a limit cycle, not settling)
    chatter: bool


class FcacComparison(Table):
    """``fcac`` (claim C8): settling of each feed-forward at the paper's K and at K tuned per case."""

    #: feed-forward case → its response at the paper's K (log: K = 1)
    paper_K: dict[str, FcacCase]
    #: feed-forward case → its response at the K that settles fastest without chatter
    tuned_K: dict[str, FcacCase]
    #: the length of each run [s]
    duration_s: float
    #: more local extrema of F^e than this in the last second is chatter
    chatter_extrema: int
    #: the paper's Fig. 10: feed-forward form → settling time [s]
    paper_fig10_s: dict[str, float]
    #: the paper's Fig. 11: power order m → settling time [s] (integer orders, stored as "0", "2", …)
    paper_fig11_s: dict[int, float]


class PopovCheck(Table):
    """The Popov criterion for the FCAC nonlinearity in the sector [0, ∞) on one contact model."""

    #: A is Hurwitz and Re[(1 + jωq)·G(jω)] ≥ 0 for all ω at some q ≥ 0
    holds: bool
    #: the linear loop's A is Hurwitz
    hurwitz: bool
    #: the multiplier q [s] that was found (or the best tried, where the criterion fails)
    q: float
    #: min over ω of Re[(1 + jωq)·G(jω)] at that q [-] (G: F^e − F^df per unit of φ, N/N)
    min_real: float
    #: the circle criterion (q = 0) holds
    circle_holds: bool


class SampledLoop(Table):
    """The sampled loop on one contact model, discretisation and control period."""

    #: contact model, ``P1`` or ``P2``
    model: str
    #: the impedance's discretisation, ``euler`` or ``zoh``
    discretisation: str
    #: control period T [s]
    period_s: float
    #: frozen loop gain g [-] → spectral radius [-] (< 1: stable)
    rho: dict[float, float]
    #: the largest frozen gain g ≥ 1 that stays stable [-] (0: unstable at g = 1; inf: no bound found)
    g_max: float
    #: the largest FCAC gain K at |e| = ``error_N`` [N^(1−m)] (0: unstable at K = 0; inf: unbounded)
    K_max: float


class StabilityTable(Table):
    """``stability`` (claim C9): what ``vtfic stability`` prints, for both contact models."""

    #: contact model → continuous poles at g = 1 [1/s], sorted by real part; a complex pole as its text
    continuous: dict[str, list[float | str]]
    #: contact model → the Popov and circle checks
    popov: dict[str, PopovCheck]
    #: per contact model, discretisation and period, in that order
    sampled: list[SampledLoop]
    #: the FCAC error |e| that K_max is computed at [N]
    error_N: float
    #: the FCAC power m that K_max is computed for [-]
    power: float
