"""Verdicts on the paper's claims C1–C11 (shared/spec/claims.md) from the reproduction's numbers.

Each rule is written out here, so a verdict can be checked against the numbers
in results.json.  Claims are judged on the six-leg plant with the project's
default repair ``vtfic`` (``vtfic-paper`` is the literal reading, which fails).
Verdicts: ``holds``, ``partly``, ``does not hold``.
"""

from __future__ import annotations

import numpy as np

from .. import reference as paper

NON_FLAT = ("upslope", "downslope")


#: the results key of the experiment that holds each claim's evidence (the report links the claim there)
EVIDENCE = {**{f"C{i}": "hexapod_single_slope" for i in range(1, 7)}, "C7": "hexapod_muddy_road",
            "C8": "fcac", "C9": "stability", "C10": "hexapod_multi_slope", "C11": "hexapod_multi_slope"}


def _row(cid, claim, paper_value, ours, verdict, why):
    return {"id": cid, "claim": claim, "paper": paper_value, "ours": ours, "verdict": verdict, "why": why,
            "evidence": EVIDENCE[cid]}


def evaluate(res: dict) -> list[dict]:
    """The verdicts from the reproduction's results ``res`` (results.json's keys): one row per claim whose
    experiment is in ``res`` (id, claim, paper, ours, verdict, why and the ``evidence`` results key), sorted
    C1 → C11.  The rules are the code below, one block per experiment."""
    out = []
    ss = res.get("hexapod_single_slope")
    if ss:
        tab = ss["table"]
        speeds = [s for s in tab]
        # C1: Table 2 numbers
        ratios = []
        for v, d in paper.TABLE2.items():
            if str(v) in tab:
                for k_ours, k_paper in (("ic", "ic"), ("vtfic", "vtfic")):
                    for i, ph in enumerate(paper.PHASES):
                        ours = tab[str(v)][k_ours]["dev_f"]["RM"][ph]
                        ratios.append(ours / d[k_paper][i] if ours is not None else np.nan)
        within = np.nanmean([(0.5 <= r <= 2.0) for r in ratios]) if ratios else 0.0
        better = all(tab[v]["vtfic"]["dev_f"]["RM"][ph] < tab[v]["ic"]["dev_f"]["RM"][ph]
                     for v in speeds for ph in NON_FLAT)
        ic1 = tab.get("1.0", {}).get("ic", {}).get("dev_f", {}).get("RM", {})
        vt1 = tab.get("1.0", {}).get("vtfic", {}).get("dev_f", {}).get("RM", {})
        ours = ("1 m/s IC " + "/".join(f"{ic1.get(p, 0):.1f}" for p in paper.PHASES) + ", VTFIC "
                + "/".join(f"{vt1.get(p, 0):.1f}" for p in paper.PHASES)) if ic1 else "—"
        verdict = "holds" if within > 0.75 and better else ("partly" if better else "does not hold")
        out.append(_row("C1", "dev_f per phase, RM, single slope (Table 2)",
                        "1 m/s IC 34.7/166.3/553.1/181.3, VTFIC 25.6/71.2/104.2/66.3", ours, verdict,
                        f"{100 * within:.0f} % of our Table 2 cells lie within 0.5–2× the paper's; VTFIC < IC in "
                        f"every non-flat phase: {'yes' if better else 'no'}; flat road 1 is quiet in our model "
                        "(the paper's 25–43 N are not explained by the method)"))
        # C2: ratio < 0.8 everywhere
        rat = {(v, ph): tab[v]["vtfic"]["ratio_to_ic"][ph] for v in speeds for ph in paper.PHASES}
        defined = {k: r for k, r in rat.items() if r is not None}
        disturbed = [r for (v, ph), r in defined.items() if ph != "flat1"]
        flat1 = [r for (v, ph), r in defined.items() if ph == "flat1"]
        nonflat_ok = all(rat[(v, ph)] is not None and rat[(v, ph)] < 0.8 for v in speeds for ph in NON_FLAT)
        all_ok = all(r < 0.8 for r in defined.values()) and len(defined) == len(rat)
        ours = (f"worst ratio {max(disturbed):.2f} over upslope, downslope, flat2; flat road 1 "
                + (f"up to {max(flat1):.2f}" if flat1 else "undefined (IC 0 N)")) if disturbed else "—"
        out.append(_row("C2", "VTFIC/IC < 0.8 in every phase and speed", "< 0.8 everywhere", ours,
                        "holds" if all_ok else ("partly" if nonflat_ok else "does not hold"),
                        "flat road 1 has no disturbance: IC's dev_f ≈ 0 (ratio undefined) or both controllers act "
                        "alike there (ratio ≈ 1)" if not all_ok and nonflat_ok
                        else "ratios ≥ 0.8: " + ", ".join(f"{v} {ph} {r:.2f}" for (v, ph), r in defined.items()
                                                          if r >= 0.8)))
        # C3: largest gain on the downslope at 1 m/s
        best = min(defined, key=defined.get) if defined else None
        down1 = rat.get(("1.0", "downslope"))
        verdict = "holds" if best == ("1.0", "downslope") else (
            "partly" if down1 is not None and down1 == min(rat[("1.0", p)] or 9 for p in NON_FLAT) else "does not hold")
        out.append(_row("C3", "largest gain on the downslope at 1 m/s", "VTFIC/IC = 18.8 %",
                        f"downslope 1 m/s {100 * down1:.1f} %; best {best[1]} {best[0]} m/s {100 * defined[best]:.1f} %"
                        if down1 is not None and best else "—", verdict,
                        "smallest VTFIC/IC ratio over phases and speeds"))
        # C4: IC suspended on the downslope, worse with speed; IC fails after the slope at 2 m/s
        susp = [tab[v]["ic"]["suspension_s"]["RM"]["downslope"] for v in speeds]
        grows = all(b >= a for a, b in zip(susp, susp[1:])) and susp[-1] > 0
        fl2 = (tab[speeds[-1]]["ic"]["dev_f"]["RM"]["flat2"], tab[speeds[-1]]["vtfic"]["dev_f"]["RM"]["flat2"])
        verdict = "holds" if grows and fl2[0] > 2 * fl2[1] else ("partly" if susp[-1] > 0 else "does not hold")
        out.append(_row("C4", "IC: foot suspended on the downslope, worse with speed; no tracking after the slope "
                        "at 2 m/s",
                        "qualitative", "IC downslope suspension " + "/".join(f"{s:.3f}" for s in susp)
                        + f" s; flat2 at {speeds[-1]} m/s IC {fl2[0]:.0f} N vs VTFIC {fl2[1]:.0f} N", verdict,
                        "suspension (F^e = 0) per speed, and flat road 2 deviation at the highest speed"))
        # C5: attitude
        ic_peak = max(max(tab[v]["ic"]["max_abs_roll_deg"], tab[v]["ic"]["max_abs_pitch_deg"]) for v in speeds)
        vt_peak = max(max(tab[v]["vtfic"]["max_abs_roll_deg"], tab[v]["vtfic"]["max_abs_pitch_deg"]) for v in speeds)
        ic_dev = max(max(tab[v]["ic"][f"dev_{a}_deg"]["all"] for a in ("roll", "pitch")) for v in speeds)
        vt_dev = max(max(tab[v]["vtfic"][f"dev_{a}_deg"]["all"] for a in ("roll", "pitch")) for v in speeds)
        verdict = "holds" if ic_peak > 5.0 and vt_peak < 1.82 else ("partly" if vt_peak < ic_peak else "does not hold")
        out.append(_row("C5", "attitude on the single slope (Fig. 19, Table 3)",
                        "IC beyond ±5°, VTFIC within ±1.82°; dev_α IC ≥ 1.7°, VTFIC < 0.7°",
                        f"peak IC {ic_peak:.2f}°, VTFIC {vt_peak:.2f}°; "
                        f"dev_α IC ≤ {ic_dev:.2f}°, VTFIC ≤ {vt_dev:.2f}°",
                        verdict, f"IC {'exceeds' if ic_peak > 5 else 'stays inside'} ±5° and VTFIC "
                        f"{'stays inside' if vt_peak < 1.82 else 'exceeds'} ±1.82°; VTFIC's peak is "
                        f"{'below' if vt_peak < ic_peak else 'above'} IC's (the attitude PI levels both; FDFE's net "
                        "target impulse rolls the body)"))
        # C6: position tracking
        ic_err = [tab[v]["ic"]["max_pos_err_m"]["RM"] for v in speeds]
        vt_err = [tab[v]["vtfic"]["max_pos_err_m"]["RM"] for v in speeds]
        ok = all(b < a for a, b in zip(ic_err, vt_err))
        grows = all(b >= a for a, b in zip(ic_err, ic_err[1:]))
        out.append(_row("C6", "foot position tracks the slope under VTFIC, not under IC, worse with speed",
                        "qualitative", "max foot error IC " + "/".join(f"{e * 1e3:.0f}" for e in ic_err)
                        + " mm, VTFIC " + "/".join(f"{e * 1e3:.0f}" for e in vt_err) + " mm",
                        "holds" if ok and grows else ("partly" if ok else "does not hold"),
                        "max |X^a − (X^e − F^d/k^e)| of RM per speed"))
    mud = res.get("hexapod_muddy_road")
    if mud:
        on, off = mud["vtfic, trigger on"]["max_target_swing_N"], mud["vtfic, trigger off"]["max_target_swing_N"]
        verdict = "holds" if off >= 2 * on and off >= paper.FIG14_SWING_N else (
            "partly" if off > 1.1 * on else "does not hold")
        out.append(_row("C7", "event trigger removes the target-force swings on a muddy road",
                        "±500 N without, small with",
                        f"swing (max − min of F^df, worst leg) without {off:.0f} N, with {on:.0f} N", verdict,
                        "the trigger passes any |F^dis| ≥ ΔF_max, and stones make both |F^e − F^d| and F^dis "
                        "exceed it, so it cannot filter them" if verdict != "holds" else "swing removed"))
    fc = res.get("fcac")
    if fc:
        pk, tk = fc["paper_K"], fc["tuned_K"]
        def fastest(d):
            vals = {k: v["settling_s"] for k, v in d.items() if v["settling_s"] is not None and k != "none"}
            return min(vals, key=vals.get) if vals else None
        fp, ft = fastest(pk), fastest(tk)
        cubic = pk["cubic (m=3)"]
        verdict = "holds" if fp == ft == "cubic (m=3)" and cubic["overshoot_pct"] < 1 else (
            "partly" if fp == "cubic (m=3)" else "does not hold")
        out.append(_row("C8", "FCAC: m = 3 fastest, no overshoot (Figs. 10–11)", "1.3 s for m = 3 vs 6.3 s without",
                        f"paper K: m = 3 {cubic['settling_s']:.3f} s ({cubic['overshoot_pct']:.1f} % overshoot), none "
                        f"{pk['none']['settling_s']:.3f} s; tuned K: fastest {ft} {tk[ft]['settling_s']:.3f} s",
                        verdict,
                        "with K tuned per order another feed-forward is faster; ≈ 9 % overshoot from the terrain's "
                        "creep mode; settling 10–50× shorter than printed (the paper's plant held something slower)"))
    st = res.get("stability")
    if st:
        p1 = [r for r in st["sampled"]
              if r["model"] == "P1" and r["discretisation"] == "euler" and r["period_s"] == 1e-3]
        out.append(_row("C9", "global asymptotic stability of the FCAC loop by Lyapunov (19)–(22)", "proof",
                        f"Popov holds: {st['popov']['P1']['holds']}; sampled K_max(600 N, 1 ms) = {p1[0]['K_max']:.2e}"
                        if p1 else "—", "partly",
                        "the proof is invalid (V̇ indefinite), the conclusion holds in continuous time (Popov), and "
                        "sampling bounds K (the paper's 4.5e-5 sits just under K_max at 1 ms)"))
    ms = res.get("hexapod_multi_slope")
    if ms:
        ic, vt = ms["table"]["ic"], ms["table"]["vtfic"]
        pos_ok = vt["max_pos_err_bump_legs_m"] <= 0.3 * ic["max_pos_err_bump_legs_m"]
        force_ok = ic["max_abs_force_error_N"] > 1000 and vt["max_abs_force_error_N"] < 200
        better = (vt["max_pos_err_bump_legs_m"] < ic["max_pos_err_bump_legs_m"]
                  and vt["max_abs_force_error_N"] < ic["max_abs_force_error_N"])
        out.append(_row("C10", "multi-slope: foot Z error and force error", "pos err IC 0.02 m vs VTFIC 0.0038 m; "
                        "IC > 1000 N with > 0.2 s suspensions, VTFIC within 650 ± 200 N",
                        f"pos err IC {ic['max_pos_err_bump_legs_m']:.4f} m "
                        f"vs VTFIC {vt['max_pos_err_bump_legs_m']:.4f} m; "
                        f"max |F^e − F^d| IC {ic['max_abs_force_error_N']:.0f} N "
                        f"(susp. {ic['max_suspension_s']:.2f} s) "
                        f"vs VTFIC {vt['max_abs_force_error_N']:.0f} N",
                        "holds" if pos_ok and force_ok else ("partly" if better else "does not hold"),
                        "VTFIC is better on both; the absolute numbers differ (reduced model, guessed bump heights)"
                        if not (pos_ok and force_ok) and better else "as printed" if pos_ok and force_ok else "worse"))
        r = vt["ratio_to_ic"]
        vals = [r["dev_roll_deg"], r["dev_pitch_deg"], r["mean_dev_f_N"], r["peak_attitude_deg"]]
        out.append(_row("C11", "multi-slope deviations (Table 4)", "roll 2.55→0.92°, pitch 1.65→0.45°, force "
                        "333.1→122.6 N (36.8 %), peak 7.67→2.2° (28.7 %)",
                        f"roll {ic['dev_roll_deg']['all']:.2f}→{vt['dev_roll_deg']['all']:.2f}°, pitch "
                        f"{ic['dev_pitch_deg']['all']:.2f}→{vt['dev_pitch_deg']['all']:.2f}°, force "
                        f"{ic['mean_dev_f_N']:.1f}→{vt['mean_dev_f_N']:.1f} N ({100 * r['mean_dev_f_N']:.1f} %), peak "
                        f"{ic['peak_attitude_deg']:.2f}→{vt['peak_attitude_deg']:.2f}° "
                        f"({100 * r['peak_attitude_deg']:.1f} %)",
                        "holds" if all(x < 0.5 for x in vals)
                        else ("partly" if all(x < 1 for x in vals) else "does not hold"),
                        "every VTFIC/IC ratio below 0.5" if all(x < 0.5 for x in vals) else
                        "VTFIC/IC ratios " + ", ".join(f"{x:.2f}" for x in vals)))
    order = {f"C{i}": i for i in range(1, 12)}
    return sorted(out, key=lambda r: order[r["id"]])
