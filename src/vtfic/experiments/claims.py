"""The paper's claims C1–C11 as data: each a registered `Claim` whose rule judges the reproduction's
numbers and returns a `Verdict`.

A claim names its text, the paper's figure and the results key of the experiment that holds its evidence
(the report links the claim there); its rule, the function registered under it below, reads only that
experiment's results and returns what we measured, the verdict and why, so a verdict can be checked
against the numbers in ``results.json``.  Claims are judged on the six-leg plant with the project's default
repair ``vtfic`` (``vtfic-paper`` is the literal reading, which fails).  Verdicts: ``holds``, ``partly``,
``does not hold``.  ``results.json`` stores each verdict as `Verdict.to_dict`
(`Reproduction`'s ``claims``); the report reads them back as
`Verdict` objects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

from .. import reference as paper
from ..analysis.tables import Table
from ..analysis.tables.hexapod import MuddyRoad, MultiSlope, SingleSlope, SingleSlopeRow
from ..analysis.tables.reproduction import Reproduction
from ..analysis.tables.single_leg import FcacCase, FcacComparison, StabilityTable
from ..analysis.verdict import Verdict
from ..control.params import ControllerParams

NON_FLAT = ("upslope", "downslope")
#: the control period [s] C9's sampled bound is read at: the default, the paper's (docs/equations.md §2 (22))
PERIOD_S = ControllerParams().period


#: what a rule returns: (ours, verdict, why)
Judgement = tuple[str, str, str]


@dataclass(frozen=True)
class Claim:
    """A claim of the paper: ``id`` (C1…), its text, the paper's figure, the results key of the experiment
    that holds its evidence, and the ``rule`` that judges that experiment's results."""

    id: str
    text: str
    paper: str
    evidence: str
    rule: Callable[[Any], Judgement]

    def evaluate(self, results: Reproduction) -> Verdict | None:
        """This claim judged on the reproduction's ``results`` (the table named by ``evidence``); None when
        its experiment did not run."""
        data: Table | None = getattr(results, self.evidence)
        if data is None:
            return None
        ours, verdict, why = self.rule(data)
        return Verdict(self.id, self.text, self.paper, ours, verdict, why, self.evidence)


#: every claim, C1 → C11, registered by `claim`
CLAIMS: dict[str, Claim] = {}


def claim(cid: str, text: str, paper_value: str, evidence: str):
    """Register the decorated rule as claim ``cid`` (its text, the paper's figure, its evidence's key)."""

    def register(rule: Callable[[Any], Judgement]) -> Callable[[Any], Judgement]:
        CLAIMS[cid] = Claim(cid, text, paper_value, evidence, rule)
        return rule

    return register


def verdicts(results: Reproduction) -> list[Verdict]:
    """Every claim whose experiment is in ``results``, judged, in the order C1 → C11."""
    out = [c.evaluate(results) for c in CLAIMS.values()]
    return sorted((v for v in out if v is not None), key=lambda v: int(v.id[1:]))


def _value(x: float | None) -> float:
    """A figure a rule compares: a missing one (a diverged run's, stored as null) is NaN, so that every
    comparison with it fails and the claim is not judged to hold on it."""
    return math.nan if x is None else x


def _grade(full: bool, part: bool) -> str:
    return "holds" if full else ("partly" if part else "does not hold")


# -- the single slope (six legs): C1–C6 ------------------------------------------------------------------------
def _rm(tab: dict[float, dict[str, SingleSlopeRow]], speed: float, preset: str) -> dict[str, float | None]:
    return tab[speed][preset].dev_f["RM"]


@claim(
    "C1",
    "dev_f per phase, RM, single slope (Table 2)",
    "1 m/s IC 34.7/166.3/553.1/181.3, VTFIC 25.6/71.2/104.2/66.3",
    "hexapod_single_slope",
)
def _table2(ss: SingleSlope) -> Judgement:
    """C1: at least 75 % of the Table 2 cells we have lie within 0.5–2× the paper's, and VTFIC < IC in every
    non-flat phase at every speed (partly: the second alone)."""
    tab = ss.table
    ratios = [
        cast(float, _rm(tab, v, k)[ph]) / d[k][i]
        for v, d in paper.TABLE2.items()
        if v in tab
        for k in ("ic", "vtfic")
        for i, ph in enumerate(paper.PHASES)
        if _rm(tab, v, k)[ph] is not None
    ]
    within = sum(0.5 <= r <= 2.0 for r in ratios) / len(ratios) if ratios else 0.0
    pairs = [(_rm(tab, v, "vtfic")[ph], _rm(tab, v, "ic")[ph]) for v in tab for ph in NON_FLAT]
    better = all(a is not None and b is not None and a < b for a, b in pairs)
    ic1: Any  # the 1 m/s rows, None without; vt1 is read only where ic1 is not None
    vt1: Any
    ic1, vt1 = (tab[1.0][k].dev_f["RM"] if 1.0 in tab else None for k in ("ic", "vtfic"))
    ours = (
        (
            "1 m/s IC "
            + "/".join(f"{ic1[p] or 0:.1f}" for p in paper.PHASES)
            + ", VTFIC "
            + "/".join(f"{vt1[p] or 0:.1f}" for p in paper.PHASES)
        )
        if ic1
        else "—"
    )
    return (
        ours,
        _grade(within > 0.75 and better, better),
        (
            f"{100 * within:.0f} % of our Table 2 cells lie within 0.5–2× the paper's; VTFIC < IC in every non-flat "
            f"phase: {'yes' if better else 'no'}; flat road 1 is quiet in our model (the paper's 25–43 N are not "
            "explained by the method)"
        ),
    )


def _ratios(tab: dict[float, dict[str, SingleSlopeRow]]) -> dict[tuple[float, str], float | None]:
    return {(v, ph): tab[v]["vtfic"].ratio_to_ic[ph] for v in tab for ph in paper.PHASES}


@claim("C2", "VTFIC/IC < 0.8 in every phase and speed", "< 0.8 everywhere", "hexapod_single_slope")
def _ratio_below(ss: SingleSlope) -> Judgement:
    """C2: every VTFIC/IC ratio defined and below 0.8 (partly: in every non-flat phase)."""
    rat = _ratios(ss.table)
    defined = {k: r for k, r in rat.items() if r is not None}
    disturbed = [r for (v, ph), r in defined.items() if ph != "flat1"]
    flat1 = [r for (v, ph), r in defined.items() if ph == "flat1"]
    # rat[(v, ph)]: not None where compared (checked just before)
    nonflat_ok = all(rat[(v, ph)] is not None and cast(float, rat[(v, ph)]) < 0.8 for (v, ph) in rat if ph in NON_FLAT)
    all_ok = all(r < 0.8 for r in defined.values()) and len(defined) == len(rat)
    ours = (
        (
            f"worst ratio {max(disturbed):.2f} over upslope, downslope, flat2; flat road 1 "
            + (f"up to {max(flat1):.2f}" if flat1 else "undefined (IC 0 N)")
        )
        if disturbed
        else "—"
    )
    why = (
        "flat road 1 has no disturbance: IC's dev_f ≈ 0 (ratio undefined) or both controllers act alike "
        "there (ratio ≈ 1)"
        if not all_ok and nonflat_ok
        else "ratios ≥ 0.8: " + ", ".join(f"{v} {ph} {r:.2f}" for (v, ph), r in defined.items() if r >= 0.8)
    )
    return ours, _grade(all_ok, nonflat_ok), why


@claim("C3", "largest gain on the downslope at 1 m/s", "VTFIC/IC = 18.8 %", "hexapod_single_slope")
def _largest_gain(ss: SingleSlope) -> Judgement:
    """C3: the smallest VTFIC/IC ratio over phases and speeds is the downslope's at 1 m/s (partly: the
    smallest at 1 m/s over the non-flat phases)."""
    rat = _ratios(ss.table)
    defined = {k: r for k, r in rat.items() if r is not None}
    # key=defined.get: called on defined's own keys alone, never None (mypy sees get's Optional overload)
    best = min(defined, key=defined.get) if defined else None  # type: ignore[arg-type]
    down1 = rat.get((1.0, "downslope"))
    at_1 = [rat[(1.0, p)] for p in NON_FLAT if rat.get((1.0, p)) is not None]
    ours = (
        f"downslope 1 m/s {100 * down1:.1f} %; best {best[1]} {best[0]} m/s {100 * defined[best]:.1f} %"
        if down1 is not None and best
        else "—"
    )
    # at_1: the defined ratios alone (filtered above)
    return (
        ours,
        _grade(best == (1.0, "downslope"), down1 is not None and down1 == min(cast(list[float], at_1))),
        "smallest VTFIC/IC ratio over phases and speeds",
    )


@claim(
    "C4",
    "IC: foot suspended on the downslope, worse with speed; no tracking after the slope at 2 m/s",
    "qualitative",
    "hexapod_single_slope",
)
def _suspension(ss: SingleSlope) -> Judgement:
    """C4: IC's downslope suspension grows with speed and is non-zero, and at the highest speed IC's flat
    road 2 deviation is over twice VTFIC's (partly: any suspension at the highest speed)."""
    tab = ss.table
    speeds = list(tab)
    susp = [_value(tab[v]["ic"].suspension_s["RM"]["downslope"]) for v in speeds]
    grows = all(b >= a for a, b in zip(susp, susp[1:])) and susp[-1] > 0
    fl2 = (_value(_rm(tab, speeds[-1], "ic")["flat2"]), _value(_rm(tab, speeds[-1], "vtfic")["flat2"]))
    ours = (
        "IC downslope suspension "
        + "/".join(f"{s:.3f}" for s in susp)
        + f" s; flat2 at {speeds[-1]} m/s IC {fl2[0]:.0f} N vs VTFIC {fl2[1]:.0f} N"
    )
    return (
        ours,
        _grade(grows and fl2[0] > 2 * fl2[1], susp[-1] > 0),
        "suspension (F^e = 0) per speed, and flat road 2 deviation at the highest speed",
    )


@claim(
    "C5",
    "attitude on the single slope (Fig. 19, Table 3)",
    "IC beyond ±5°, VTFIC within ±1.82°; dev_α IC ≥ 1.7°, VTFIC < 0.7°",
    "hexapod_single_slope",
)
def _attitude(ss: SingleSlope) -> Judgement:
    """C5: IC's peak attitude beyond 5° and VTFIC's within 1.82° (partly: VTFIC's peak below IC's)."""
    rows = ss.table.values()

    def peak(k):
        return max(max(_value(row[k].max_abs_roll_deg), _value(row[k].max_abs_pitch_deg)) for row in rows)

    def dev(k):
        return max(max(_value(row[k].dev_roll_deg["all"]), _value(row[k].dev_pitch_deg["all"])) for row in rows)

    ic_peak, vt_peak = peak("ic"), peak("vtfic")
    ours = f"peak IC {ic_peak:.2f}°, VTFIC {vt_peak:.2f}°; dev_α IC ≤ {dev('ic'):.2f}°, VTFIC ≤ {dev('vtfic'):.2f}°"
    why = (
        f"IC {'exceeds' if ic_peak > 5 else 'stays inside'} ±5° and VTFIC "
        f"{'stays inside' if vt_peak < 1.82 else 'exceeds'} ±1.82°; VTFIC's peak is "
        f"{'below' if vt_peak < ic_peak else 'above'} IC's (the attitude PI levels both; FDFE's net "
        "target impulse rolls the body)"
    )
    return ours, _grade(ic_peak > 5.0 and vt_peak < 1.82, vt_peak < ic_peak), why


@claim(
    "C6",
    "foot position tracks the slope under VTFIC, not under IC, worse with speed",
    "qualitative",
    "hexapod_single_slope",
)
def _position(ss: SingleSlope) -> Judgement:
    """C6: VTFIC's largest foot error below IC's at every speed, and IC's growing with speed (partly: the
    first alone)."""
    ic_err = [_value(row["ic"].max_pos_err_m["RM"]) for row in ss.table.values()]
    vt_err = [_value(row["vtfic"].max_pos_err_m["RM"]) for row in ss.table.values()]
    ok = all(b < a for a, b in zip(ic_err, vt_err))
    grows = all(b >= a for a, b in zip(ic_err, ic_err[1:]))
    ours = (
        "max foot error IC "
        + "/".join(f"{e * 1e3:.0f}" for e in ic_err)
        + " mm, VTFIC "
        + "/".join(f"{e * 1e3:.0f}" for e in vt_err)
        + " mm"
    )
    return ours, _grade(ok and grows, ok), "max |X^a − (X^e − F^d/k^e)| of RM per speed"


# -- the muddy road: C7 --------------------------------------------------------------------------------------------
@claim(
    "C7",
    "event trigger removes the target-force swings on a muddy road",
    "±500 N without, small with",
    "hexapod_muddy_road",
)
def _trigger(mud: MuddyRoad) -> Judgement:
    """C7: without the trigger the target swings at least twice as much as with it, and at least the
    paper's Fig. 14 swing (partly: 10 % more)."""
    on = _value(mud.cases["vtfic, trigger on"].max_target_swing_N)
    off = _value(mud.cases["vtfic, trigger off"].max_target_swing_N)
    verdict = _grade(off >= 2 * on and off >= paper.FIG14_SWING_N, off > 1.1 * on)
    why = (
        "swing removed"
        if verdict == "holds"
        else "the trigger passes any |F^dis| ≥ ΔF_max, and stones make both |F^e − F^d| and F^dis exceed it, so "
        "it cannot filter them"
    )
    return f"swing (max − min of F^df, worst leg) without {off:.0f} N, with {on:.0f} N", verdict, why


# -- FCAC's settling: C8 -------------------------------------------------------------------------------------------
def _fastest(cases: dict[str, FcacCase]) -> str | None:
    settled = {k: v.settling_s for k, v in cases.items() if v.settling_s is not None and k != "none"}
    # key=settled.get: called on settled's own keys alone, never None (mypy sees get's Optional overload)
    return min(settled, key=settled.get) if settled else None  # type: ignore[arg-type]


@claim("C8", "FCAC: m = 3 fastest, no overshoot (Figs. 10–11)", "1.3 s for m = 3 vs 6.3 s without", "fcac")
def _fcac(fc: FcacComparison) -> Judgement:
    """C8: the cubic feed settles fastest both at the paper's K and with K tuned per order, with under 1 %
    overshoot (partly: fastest at the paper's K)."""
    pk, tk = fc.paper_K, fc.tuned_K
    fp, ft = _fastest(pk), _fastest(tk)
    cubic = pk["cubic (m=3)"]
    tuned = f"fastest {ft} {tk[ft].settling_s:.3f} s" if ft else "none settles"
    none = pk["none"].settling_s
    ours = (
        f"paper K: m = 3 {cubic.settling_s:.3f} s ({cubic.overshoot_pct:.1f} % overshoot), none "
        + (f"{none:.3f} s" if none is not None else "does not settle")
        + f"; tuned K: {tuned}"
    )
    return (
        ours,
        _grade(fp == ft == "cubic (m=3)" and (cubic.overshoot_pct or 0.0) < 1, fp == "cubic (m=3)"),
        (
            "with K tuned per order another feed-forward is faster; ≈ 9 % overshoot from the terrain's creep mode; "
            "settling 10–50× shorter than printed (the paper's plant held something slower)"
        ),
    )


# -- the stability analysis: C9 ------------------------------------------------------------------------------------
@claim("C9", "global asymptotic stability of the FCAC loop by Lyapunov (19)–(22)", "proof", "stability")
def _stability(st: StabilityTable) -> Judgement:
    """C9: holds if the Popov criterion holds on every contact model and no sampling bound limits the gain
    at the paper's period; partly if Popov holds but sampling bounds K (global in continuous time, not at
    T = 1 ms), with the paper's K under every bound; does not hold if Popov fails or the paper's K is
    beyond a bound.  The Lyapunov argument itself (22) is invalid, V̇ being indefinite
    (`vtfic.analysis.stability`); the verdict judges the conclusion."""
    popov = all(m.holds for m in st.popov.values())
    bounds = {
        r.model: r.K_max
        for r in st.sampled
        if r.discretisation == "euler" and r.period_s == PERIOD_S and r.K_max is not None
    }
    bounded = [k for k in bounds.values() if math.isfinite(k)]
    under = all(paper.PAPER_K < k for k in bounded)
    ours = f"Popov holds: {popov}; sampled K_max({st.error_N:.0f} N, {PERIOD_S * 1e3:g} ms) = " + (
        ", ".join(f"{m} {k:.2e}" for m, k in bounds.items()) or "—"
    )
    verdict = "does not hold" if not (popov and under) else ("partly" if bounded else "holds")
    why = (
        "the proof is invalid (V̇ indefinite), the conclusion holds in continuous time (Popov), and sampling "
        f"bounds K (the paper's {paper.PAPER_K:g} sits under K_max at {PERIOD_S * 1e3:g} ms)"
        if verdict == "partly"
        else "Popov fails on a contact model, or the paper's K is beyond the sampled bound"
        if verdict == "does not hold"
        else "Popov holds and no sampling bound limits K"
    )
    return ours, verdict, why


# -- the multi-slope course: C10, C11 ------------------------------------------------------------------------------
@claim(
    "C10",
    "multi-slope: foot Z error and force error",
    "pos err IC 0.02 m vs VTFIC 0.0038 m; IC > 1000 N with > 0.2 s suspensions, VTFIC within 650 ± 200 N",
    "hexapod_multi_slope",
)
def _multi_errors(ms: MultiSlope) -> Judgement:
    """C10: VTFIC's bump-leg position error at most 0.3 of IC's, and IC's force error over 1000 N where
    VTFIC's stays under 200 N (partly: VTFIC better on both)."""
    ic, vt = ms.table["ic"], ms.table["vtfic"]
    pos_ic, pos_vt = _value(ic.max_pos_err_bump_legs_m), _value(vt.max_pos_err_bump_legs_m)
    force_ic, force_vt = _value(ic.max_abs_force_error_N), _value(vt.max_abs_force_error_N)
    pos_ok = pos_vt <= 0.3 * pos_ic
    force_ok = force_ic > 1000 and force_vt < 200
    better = pos_vt < pos_ic and force_vt < force_ic
    ours = (
        f"pos err IC {pos_ic:.4f} m vs VTFIC {pos_vt:.4f} m; "
        f"max |F^e − F^d| IC {force_ic:.0f} N (susp. {_value(ic.max_suspension_s):.2f} s) "
        f"vs VTFIC {force_vt:.0f} N"
    )
    why = (
        "as printed"
        if pos_ok and force_ok
        else "VTFIC is better on both; the absolute numbers differ (reduced model, guessed bump heights)"
        if better
        else "worse"
    )
    return ours, _grade(pos_ok and force_ok, better), why


@claim(
    "C11",
    "multi-slope deviations (Table 4)",
    "roll 2.55→0.92°, pitch 1.65→0.45°, force 333.1→122.6 N (36.8 %), peak 7.67→2.2° (28.7 %)",
    "hexapod_multi_slope",
)
def _multi_table(ms: MultiSlope) -> Judgement:
    """C11: every VTFIC/IC ratio of Table 4 below 0.5 (partly: below 1)."""
    ic, vt = ms.table["ic"], ms.table["vtfic"]
    r = vt.ratio_to_ic
    vals = [_value(x) for x in (r.dev_roll_deg, r.dev_pitch_deg, r.mean_dev_f_N, r.peak_attitude_deg)]
    ours = (
        f"roll {ic.dev_roll_deg['all']:.2f}→{vt.dev_roll_deg['all']:.2f}°, pitch "
        f"{ic.dev_pitch_deg['all']:.2f}→{vt.dev_pitch_deg['all']:.2f}°, force "
        f"{ic.mean_dev_f_N:.1f}→{vt.mean_dev_f_N:.1f} N ({100 * vals[2]:.1f} %), peak "
        f"{ic.peak_attitude_deg:.2f}→{vt.peak_attitude_deg:.2f}° ({100 * vals[3]:.1f} %)"
    )
    holds = all(x < 0.5 for x in vals)
    why = "every VTFIC/IC ratio below 0.5" if holds else "VTFIC/IC ratios " + ", ".join(f"{x:.2f}" for x in vals)
    return ours, _grade(holds, all(x < 1 for x in vals)), why
