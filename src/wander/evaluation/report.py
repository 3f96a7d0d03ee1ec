"""Statistics and the report of a study (Section V): Wilcoxon signed-rank
tests between conditions, the Pearson correlation of body weight with the
PBO mass, percent changes, figures, and a Markdown report in which every
number names the recording it came from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

from wander.evaluation.planning import ALPHA
from wander.evaluation.signed_rank import signed_rank
from wander.evaluation.table2 import TABLE_II
from wander.params import H_MAX, LT1, LT2

METRICS = ("E_L", "E_A", "J_mean")
CONDS = ("LT1", "LT2", "PBO")
PAIRS = (("LT1", "LT2"), ("LT1", "PBO"), ("LT2", "PBO"))
# The paper's Section V figures: percent change of PBO against LT1 and LT2.
PAPER_CHANGE = {"E_L": (-17.61, -13.93), "E_A": (-13.26, 3.57), "J_mean": (-1.12, -5.95)}
PAPER_R, PAPER_P = 0.59, 0.0416
# Whether the paper found each PBO change significant (Wilcoxon, p < 0.05), against LT1 and LT2.
PAPER_SIGNIFICANT = {"E_L": (True, True), "E_A": (True, False), "J_mean": (False, True)}
# Section V's NASA-TLX: with PBO, "significantly decreased in terms of physical
# demand, effort, and frustration and increased in terms of performance". Our
# performance scale is 0 = perfect, 100 = failure (higher = more workload), so
# a better performance is a lower score: -1 for all four.
PAPER_TLX_DIRECTION = {"physical": -1, "effort": -1, "frustration": -1, "performance": -1}
TLX_SHORT = {"mental": "MD", "physical": "PD", "temporal": "TD", "performance": "P", "effort": "E",
             "frustration": "F"}
UNITS = {"E_L": "N", "E_A": "N m", "J_mean": "m/s$^3$"}
TLX_NAMES = ("mental", "physical", "temporal", "performance", "effort", "frustration")
# A trial that moved less than this, or recorded fewer wrench samples, is no
# trial of the protocol (the robot never moved, the recording was cut): it is
# listed and left out of the statistics.
MIN_TRIAL_DISTANCE_M = 0.2
MIN_TRIAL_SAMPLES = 100


def trial_problem(row: dict) -> str | None:
    """Why a trial's metrics cannot stand in the statistics, or None."""
    if row.get("samples", 0) < MIN_TRIAL_SAMPLES:
        return f"too few samples ({row.get('samples', 0)} < {MIN_TRIAL_SAMPLES})"
    if row.get("E_L") is None or row.get("distance_m", 0.0) < MIN_TRIAL_DISTANCE_M:
        return f"no motion ({row.get('distance_m', 0.0):.2f} m < {MIN_TRIAL_DISTANCE_M} m)"
    return None


def _mean(v) -> float:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.mean(v)) if len(v) else float("nan")


def wilcoxon_pairs(values: dict[str, list[float]]) -> list[dict]:
    out = []
    for a, b in PAIRS:
        x, y = np.asarray(values[a], dtype=float), np.asarray(values[b], dtype=float)
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 2 or np.allclose(x[ok], y[ok]):
            out.append({"pair": f"{a}-{b}", "statistic": None, "p": None, "significant": False})
            continue
        statistic, p = signed_rank(x[ok], y[ok])
        out.append({"pair": f"{a}-{b}", "statistic": statistic, "p": p, "significant": bool(p < ALPHA)})
    return out


def percent_change(values: dict[str, list[float]]) -> tuple[float, float]:
    """100 (PBO - base) / base against LT1 and LT2; NaN where a mean is
    missing or the baseline is (near) zero: no change is made up."""
    pbo = _mean(values["PBO"])
    out = []
    for c in ("LT1", "LT2"):
        base = _mean(values[c])
        ok = np.isfinite(pbo) and np.isfinite(base) and abs(base) > 1e-9
        out.append(float(100.0 * (pbo - base) / base) if ok else float("nan"))
    return tuple(out)


def analyse(study: dict) -> dict:
    subjects = study["subjects"]
    metric_values = {m: {c: [] for c in CONDS} for m in METRICS}
    tlx_values = {t: {c: [] for c in CONDS} for t in TLX_NAMES}
    for s in subjects:
        ev = s["evaluation"]
        for c in CONDS:
            for m in METRICS:
                row = ev["metrics"][c]
                v = None if row.get("excluded") else row[m]
                metric_values[m][c].append(np.nan if v is None else v)
            for t in TLX_NAMES:
                tlx_values[t][c].append(ev["tlx"][c][t])
    weights = [s["weight_kg"] for s in subjects]
    pbo_m = [s["tuning"]["best"][0] for s in subjects]
    if len(subjects) >= 3 and np.ptp(pbo_m) > 0:
        r, p = stats.pearsonr(weights, pbo_m)
    else:
        r, p = float("nan"), float("nan")
    return {
        "metrics": {m: {"values": metric_values[m], "wilcoxon": wilcoxon_pairs(metric_values[m]),
                        "change_vs_LT1_LT2": percent_change(metric_values[m])} for m in METRICS},
        "tlx": {t: {"values": tlx_values[t], "wilcoxon": wilcoxon_pairs(tlx_values[t])} for t in TLX_NAMES},
        "pearson_weight_pbo_mass": {"r": float(r), "p": float(p), "n": len(subjects)},
        "pbo_mean": [float(np.mean(pbo_m)), float(np.mean([s["tuning"]["best"][1] for s in subjects]))],
    }


def energy_plane(change_vs_lt1_lt2: tuple[float, float], pbo_mean: tuple[float, float]) -> tuple[float, float]:
    """How a metric's condition means move with D and M: the plane
    E = a + b D + c M through its means at LT1, LT2 and the mean PBO set
    (``pbo_mean`` = (M, D)), given PBO's percent change against LT1 and LT2.
    Returns (b, c) as percent of LT1's value per 10 N s/m and per 10 kg: a
    summary of three means, not a model of any subject."""
    pbo = 1.0 + change_vs_lt1_lt2[0] / 100.0
    lt2 = pbo / (1.0 + change_vs_lt1_lt2[1] / 100.0)
    sets = [(1.0, LT1.D, LT1.M), (1.0, LT2.D, LT2.M), (1.0, pbo_mean[1], pbo_mean[0])]
    _a, b, c = np.linalg.solve(np.array(sets), np.array([1.0, lt2, pbo]))
    return 1000.0 * float(b), 1000.0 * float(c)


def _simulated(study: dict) -> bool:
    return study["config"].get("kind") != "lab"


CHECK_TOLERANCE_LINE = 0.02


def _box_with_points(ax, data, positions, labels, colors=None) -> None:
    """Boxplots with every subject's value as a point (slightly spread, the same spread every run)."""
    kw = {"tick_labels": labels} if labels is not None else {"manage_ticks": False}
    bp = ax.boxplot(data, positions=positions, widths=0.7, patch_artist=True, showfliers=False, **kw)
    for k, patch in enumerate(bp["boxes"]):
        patch.set_facecolor(colors[k % len(colors)] if colors else "#dddddd")
    for x0, v in zip(positions, data):
        v = np.asarray(v, dtype=float)
        spread = np.linspace(-0.18, 0.18, len(v)) if len(v) > 1 else np.zeros(len(v))
        ax.plot(x0 + spread, v, "o", ms=3.5, color="k", alpha=0.7)


def _significance(ax, wilcoxon: list[dict], where: dict[str, float], top: float, span: float) -> None:
    """A bracket with * over each significant pair (p < ALPHA), stacked from
    ``top`` (the highest value under them) in steps of 7 % of ``span``."""
    lo, hi = ax.get_ylim()
    step = 0.07 * span
    level = top + 0.5 * step
    for w in wilcoxon:
        if not w["significant"]:
            continue
        a, b = w["pair"].split("-")
        x1, x2 = where[a], where[b]
        ax.plot([x1, x1, x2, x2], [level, level + 0.3 * step, level + 0.3 * step, level], c="k", lw=0.8)
        ax.text(0.5 * (x1 + x2), level + 0.3 * step, "*", ha="center", va="bottom")
        level += step
    ax.set_ylim(lo, max(hi, level + step))


def robustness_table(study: dict) -> list[dict]:
    """Recovery error (box units) per answer error rate, over subjects and repeats."""
    rows: dict[float, list[float]] = {}
    for s in study["subjects"]:
        for r in s.get("robustness", []):
            rows.setdefault(r["error_rate"], []).append(r["error_box"])
    return [{"error_rate": rate, "errors": v, "n": len(v), "mean": float(np.mean(v)), "median": float(np.median(v)),
             "max": float(np.max(v)), "within_5pct": float(np.mean(np.asarray(v) <= 0.05))}
            for rate, v in sorted(rows.items())]


def _figures(study: dict, result: dict, out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), dpi=110)
    for ax, m in zip(axes, METRICS):
        vals = [np.asarray(result["metrics"][m]["values"][c], dtype=float) for c in CONDS]
        finite = [v[np.isfinite(v)] for v in vals]
        _box_with_points(ax, finite, list(range(3)), CONDS)
        allv = np.concatenate(finite) if any(len(v) for v in finite) else np.zeros(1)
        _significance(ax, result["metrics"][m]["wilcoxon"], {c: i for i, c in enumerate(CONDS)},
                      float(allv.max()), float(np.ptp(allv)) or 1.0)
        ax.set_ylabel(f"{m} [{UNITS[m]}]")
        ax.set_xlabel("condition")
    fig.suptitle("Fig. 3 (simulated subjects): * Wilcoxon p < 0.05" if _simulated(study) else
                 f"Fig. 3 ({len(study['subjects'])} participants): * Wilcoxon p < 0.05")
    fig.tight_layout()
    figs["metrics"] = "fig_metrics.png"
    fig.savefig(out / figs["metrics"], metadata={"Software": None})
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(12, 4.2), dpi=110)
    colors = ("#8dd3c7", "#ffffb3", "#bebada")
    ax.set_ylim(0, 100)
    for i, t in enumerate(TLX_NAMES):
        pos = [i * 4 + j for j in range(3)]
        data = [np.asarray(result["tlx"][t]["values"][c], dtype=float) for c in CONDS]
        _box_with_points(ax, data, pos, None, colors)
        ax.set_ylim(0, max(100.0, ax.get_ylim()[1]))
        _significance(ax, result["tlx"][t]["wilcoxon"], {c: pos[j] for j, c in enumerate(CONDS)},
                      float(np.max(np.concatenate(data))), 100.0)
    ax.set_xticks([i * 4 + 1 for i in range(len(TLX_NAMES))], [TLX_SHORT[t] for t in TLX_NAMES])
    ax.set_xlabel("NASA-TLX subscale")
    ax.set_ylabel("rating (0-100, higher = more workload)")
    from matplotlib.patches import Patch

    ax.legend([Patch(facecolor=c) for c in colors], CONDS, loc="upper left", ncol=3)
    ax.set_title("Fig. 4 (NASA-TLX): * Wilcoxon p < 0.05")
    fig.tight_layout()
    figs["tlx"] = "fig_tlx.png"
    fig.savefig(out / figs["tlx"], metadata={"Software": None})
    plt.close(fig)

    rob = robustness_table(study)
    if rob:
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=110)
        rates = [r["error_rate"] for r in rob]
        per = {r["error_rate"]: r["errors"] for r in rob}
        ax.boxplot([per[r] for r in rates], positions=[100 * r for r in rates], widths=4, manage_ticks=False)
        ax.plot([100 * r for r in rates], [row["median"] for row in rob], "o-", label="median")
        ax.axhline(CHECK_TOLERANCE_LINE, ls=":", c="grey", label="2 % of the box")
        ax.set_xticks([100 * r for r in rates], [f"{100 * r:.0f}" for r in rates])
        ax.set_xlabel("wrong answers on close calls [%]")
        ax.set_ylabel("recovery error [box units]")
        ax.set_title(f"PBO ({H_MAX} answers) against Table II's sets")
        ax.legend()
        fig.tight_layout()
        figs["robustness"] = "fig_robustness.png"
        fig.savefig(out / figs["robustness"], metadata={"Software": None})
        plt.close(fig)

    from wander.recorder.reading import load

    first = study["subjects"][0]
    rec = load(_within(first["evaluation"]["recording"], out))
    fig, ax = plt.subplots(figsize=(6, 5), dpi=110)
    o = rec["odom"]
    ax.plot(o[:, 1], o[:, 2], lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{_name(first)}: the robot's path")
    fig.tight_layout()
    figs["trajectory"] = "fig_trajectory.png"
    fig.savefig(out / figs["trajectory"], metadata={"Software": None})
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5, 4), dpi=110)
    w = [s["weight_kg"] for s in study["subjects"]]
    ax.plot(w, [s["tuning"]["best"][0] for s in study["subjects"]], "o", label="PBO M")
    if all(np.isfinite(s["paper_pbo"][0]) for s in study["subjects"]):
        ax.plot(w, [s["paper_pbo"][0] for s in study["subjects"]], "x", label="paper Table II")
    ax.set_xlabel("body weight [kg]")
    ax.set_ylabel("PBO mass M [kg]")
    ax.legend()
    fig.tight_layout()
    figs["weight_mass"] = "fig_weight_mass.png"
    fig.savefig(out / figs["weight_mass"], metadata={"Software": None})
    plt.close(fig)
    return figs


def _within(path: str, out: Path) -> Path:
    """A path of study.json: relative ones are relative to the study's folder."""
    p = Path(path)
    return p if p.is_absolute() else Path(out) / p


def _rel(path: str, out: Path) -> str:
    if not Path(path).is_absolute():
        return str(path)  # study.json's own: relative to the study's folder already
    try:
        return str(Path(path).resolve().relative_to(out.resolve()))
    except ValueError:
        return str(path)


def _name(s: dict) -> str:
    return s.get("name") or f"S{s['subject']:02d}"


def _p(v) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.4f}"


def replay_lines(study: dict, figs: dict) -> list[str]:
    """Table II replayed: the check of each hidden optimum, the recovery by PBO, and the robustness sweep."""
    subjects = [s for s in study["subjects"] if "replay_check" in s]
    if not subjects:
        return []
    lines = ["## Table II replayed: the hidden optimum, and what PBO recovered", "",
             "Replay check: the argmin of each subject's total cost (measured effort and jerk from a grid of "
             "simulated trials, plus the personal term) over the box, on a grid of 0.5 % of each range; it must lie "
             "within 2 % of the box (normalized distance) of Table II's set. Recovery error: the distance of PBO's "
             "result after the answers from Table II's set, in box units (M / 90 kg, D / 160 N s/m).", "",
             "| subject | Table II M [kg] | Table II D [N s/m] | argmin M | argmin D | check error [box] | check | "
             "PBO M [kg] | PBO D [N s/m] | recovery error [box] | wrong / close calls |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in subjects:
        c = s["replay_check"]
        m, d = s["tuning"]["best"]
        a = s.get("answers", {})
        lines.append(f"| {_name(s)} | {c['target'][0]:.2f} | {c['target'][1]:.2f} | {c['argmin'][0]:.2f} | "
                     f"{c['argmin'][1]:.2f} | {c['error_box']:.4f} | {'ok' if c['ok'] else 'MISSED'} | {m:.2f} | {d:.2f} | "
                     f"{s['recovery_error_box']:.3f} | {a.get('wrong', 0)} / {a.get('close_calls', 0)} |")
    errs = np.array([s["recovery_error_box"] for s in subjects])
    ok = sum(s["replay_check"]["ok"] for s in subjects)
    lines += ["", f"Replay check: {ok} of {len(subjects)} within 2 % of the box. Recovery error: mean {errs.mean():.3f}, "
              f"median {np.median(errs):.3f}, max {errs.max():.3f} box units; {int(np.sum(errs <= 0.05))} of "
              f"{len(errs)} within 5 %, {int(np.sum(errs <= 0.10))} within 10 %.", ""]
    rob = robustness_table(study)
    if rob:
        reps = study["config"].get("robustness_repeats", 1)
        lines += ["### Robustness: recovery error against wrong answers on close calls", "",
                  f"PBO with {study['config']['comparisons']} answers against each subject's replayed preference, "
                  f"the measured terms read off the grid of trials (no closed loop), {reps} seeds per subject "
                  "and rate.", "",
                  "| wrong answers on close calls | runs | mean [box] | median [box] | max [box] | within 5 % |",
                  "|---|---|---|---|---|---|"]
        for r in rob:
            lines.append(f"| {100 * r['error_rate']:.0f} % | {r['n']} | {r['mean']:.3f} | {r['median']:.3f} | "
                         f"{r['max']:.3f} | {100 * r['within_5pct']:.0f} % |")
        lines += ["", f"![robustness]({figs['robustness']})", ""]
    return lines


def _direction(v: float) -> int:
    return 0 if not np.isfinite(v) else int(np.sign(v))


def side_by_side_lines(result: dict, simulated: bool) -> list[str]:
    """Every number of Section V: the paper's, this study's, and whether the direction agrees."""
    here = "simulation" if simulated else "this study"
    lines = ["## Side by side with the paper (Section V)", "",
             f"| quantity | paper | {here} | direction |", "|---|---|---|---|"]

    def agree(a: float, b: float) -> str:
        return "-" if not np.isfinite(b) else "agrees" if _direction(a) == _direction(b) else "opposite"

    for m in METRICS:
        changes = result["metrics"][m]["change_vs_LT1_LT2"]
        wil = {w["pair"]: w for w in result["metrics"][m]["wilcoxon"]}
        for k, base in enumerate(("LT1", "LT2")):
            w = wil[f"{base}-PBO"]
            paper_sig = "p < 0.05" if PAPER_SIGNIFICANT[m][k] else "n.s."
            sim_sig = "-" if w["p"] is None else f"p = {w['p']:.4f}" + (" *" if w["significant"] else " n.s.")
            sig_agree = "" if w["p"] is None else \
                ("; significance agrees" if w["significant"] == PAPER_SIGNIFICANT[m][k] else "; significance differs")
            lines.append(f"| {m}: PBO vs {base} | {PAPER_CHANGE[m][k]:+.2f} % ({paper_sig}) | "
                         f"{changes[k]:+.2f} % ({sim_sig}) | {agree(PAPER_CHANGE[m][k], changes[k])}{sig_agree} |")
    pr = result["pearson_weight_pbo_mass"]
    lines.append(f"| r (weight, PBO M) | {PAPER_R:.2f} (p = {PAPER_P}) | {pr['r']:.3f} (p = {pr['p']:.4f}) | "
                 f"{agree(PAPER_R, pr['r'])}{'; significance agrees' if pr['p'] < ALPHA else '; not significant here'} |")
    for t in TLX_NAMES:
        vals = result["tlx"][t]["values"]
        pbo = _mean(vals["PBO"])
        wil = {w["pair"]: w for w in result["tlx"][t]["wilcoxon"]}
        for base in ("LT1", "LT2"):
            diff = pbo - _mean(vals[base])
            w = wil[f"{base}-PBO"]
            sig = "-" if w["p"] is None else f"p = {w['p']:.4f}" + (" *" if w["significant"] else " n.s.")
            want = PAPER_TLX_DIRECTION.get(t)
            paper = "not reported" if want is None else "lower with PBO (p < 0.05)"
            verdict = "-" if want is None else ("agrees" if _direction(diff) == want else "opposite")
            lines.append(f"| NASA-TLX {t}: PBO - {base} | {paper} | {diff:+.1f} points ({sig}) | {verdict} |")
    lines += ["", "NASA-TLX performance is scored here 0 = perfect, 100 = failure, so the paper's better "
              "performance with PBO is a lower score.", ""]
    return lines


# Issue 31's bar for a simulated relation: a change the paper found
# significant in its direction and within a factor of two of its size;
# J_mean of PBO within +-10 % of LT1's (the paper: about equal, n.s.); E_A
# against LT2 not significant (as in the paper).
SIZE_FACTOR = 2.0
JERK_VS_LT1_BAND = 10.0


def relation_holds(metric: str, k: int, simulated: float, p: float | None) -> tuple[bool, str]:
    """Whether the simulated PBO change against LT1 (k = 0) or LT2 (k = 1)
    meets the bar above, and why not."""
    paper = PAPER_CHANGE[metric][k]
    if not np.isfinite(simulated):
        return False, "no value"
    if PAPER_SIGNIFICANT[metric][k]:
        ratio = simulated / paper
        if ratio <= 0:
            return False, f"opposite direction (paper {paper:+.2f} %, here {simulated:+.2f} %)"
        if not 1.0 / SIZE_FACTOR <= ratio <= SIZE_FACTOR:
            return False, f"{ratio:.2f} times the paper's size (paper {paper:+.2f} %, here {simulated:+.2f} %)"
        return True, ""
    if metric == "J_mean":  # "about equal": a band, whatever the test says of it
        if abs(simulated) > JERK_VS_LT1_BAND:
            return False, f"{simulated:+.2f} %, outside +-{JERK_VS_LT1_BAND:g} % (paper {paper:+.2f} %, n.s.)"
        return True, ""
    if p is not None and p < ALPHA:
        return False, f"significant here (p = {p:.4f}), not in the paper ({paper:+.2f} %, n.s.)"
    return True, ""


# Why a relation may still miss the bar, for the report's list.
WHY_MISSED = {
    "E_L": "E_L per metre at a steady pace is the damping along the motion (eta D v, eq. 4), and starts, stops "
           "and turns add the virtual mass's M a; the calibrated walker slows against a push above the "
           "comfortable one (sideways sooner than ahead), which flattens the damping's cost, and may let a heavy, "
           "lightly damped set roll into its stops (roll_out) rather than brake it, which is what makes a heavier "
           "set cheaper. Subjects whose Table II damping is above LT2's (S1, S2, S8) still spend about as much as "
           "with LT2. {plane}",
    "E_A": "E_A is the twist per radian turned, almost all of it on the figure-8; the paper's own discussion "
           "puts its spread on the subjects' differing ways of turning, which a path the same for everyone "
           "does not have.",
    "J_mean": "J_mean has sources of opposite trend (the sensor's noise / M, LT1 the jerkiest; start and stop "
              "ringing with low D; the gait filtered by D + i w M, high M the smoothest) and one every condition "
              "shares (the odometry's measured speed, differentiated twice): the calibration trades them against "
              "the energies.",
}


def _plane_text(metric: str, result: dict) -> str:
    """The paper's and the simulation's condition means as planes in D and M
    (``energy_plane``); "" where the means give no plane (a missing mean, or
    a mean PBO set on the line through LT1 and LT2)."""
    mean_m, mean_d = (float(np.mean([v[k] for v in TABLE_II.values()])) for k in (2, 3))
    try:
        pb, pc = energy_plane(PAPER_CHANGE[metric], (mean_m, mean_d))
        here = ""
        change, pbo_mean = result["metrics"][metric]["change_vs_LT1_LT2"], result.get("pbo_mean")
        if pbo_mean is not None and np.all(np.isfinite(change)):
            sb, sc = energy_plane(change, pbo_mean)
            here = f", this simulation's by {sb:+.1f} % and {sc:+.1f} %"
    except np.linalg.LinAlgError:
        return ""
    return (f"A plane through the three conditions' means (LT1, LT2 and the subjects' mean PBO set; an "
            f"interpolation of three means, not a measurement at each set) has the paper's {metric} change by "
            f"{pb:+.1f} % of LT1's per 10 N s/m of damping and {pc:+.1f} % per 10 kg of mass{here}. In the "
            "paper's means, effort per metre is lower for the heavier sets and barely depends on damping; in "
            "this person model damping and mass both cost force (eq. 4's eta D v, and M a in starts, stops "
            "and turns): the comfortable push flattens the damping's slope, and only the roll into a stop "
            "(roll_out) makes a heavier set cost less. What the paper's effort follows may be the set each person chose (its claim); "
            "this person model spends no effort that depends on a preference.")


def model_limits_lines(result: dict) -> list[str]:
    """For a simulated study: where the simulation misses issue 31's bar on
    Section V's relations, and why, so a reader of the report does not take
    a size or a direction for a finding about people."""
    gaps, why = [], []
    for m in METRICS:
        wil = {w["pair"]: w for w in result["metrics"][m]["wilcoxon"]}
        for k, base in enumerate(("LT1", "LT2")):
            sim = result["metrics"][m]["change_vs_LT1_LT2"][k]
            ok, reason = relation_holds(m, k, sim, wil[f"{base}-PBO"]["p"])
            if not ok:
                gaps.append(f"- {m} PBO vs {base}: {reason}")
                text = WHY_MISSED[m].format(plane=_plane_text(m, result)) if m == "E_L" else WHY_MISSED[m]
                if text not in why:
                    why.append(text)
    lines = ["## What the model does not reproduce, and why", ""]
    lines += gaps or [f"- nothing: every change Section V found significant is in its direction and within "
                      f"{SIZE_FACTOR:g} times its size, J_mean of PBO within +-{JERK_VS_LT1_BAND:g} % of LT1's, "
                      "and E_A against LT2 not significant"]
    lines += [""] + why + ([""] if why else [])
    lines += ["The person and base are the live stack's, their free parameters fitted to Section V on Table II's "
              "twelve subjects; the same search on either half, judged on the other, is the held-out check "
              "(`wander study --calibrate`, docs/study/calibration.md, with the intervals and the subjects a study "
              "would need).", ""]
    return lines


def planning_lines(result: dict, simulated: bool) -> list[str]:
    """How far to trust each change, and what a study needs to see it: its
    95 % interval over subject draws (these subjects resampled) and the
    subjects a paired Wilcoxon test needs for p < 0.05 four times in five at
    this effect and spread (``wander.evaluation.planning``)."""
    from wander.evaluation import planning

    values = {m: result["metrics"][m]["values"] for m in METRICS}
    lines = ["## How far to trust it, and the subjects a study needs", "",
             "| relation | paper | here | 95 % interval over subject draws | subjects for p < 0.05 at 80 % power |",
             "|---|---|---|---|---|"]
    for m in METRICS:
        ok = np.all([np.isfinite(values[m][c]).all() for c in CONDS])
        for k, base in enumerate(("LT1", "LT2")):
            sim = result["metrics"][m]["change_vs_LT1_LT2"][k]
            if not ok:
                lines.append(f"| {m} PBO vs {base} | {PAPER_CHANGE[m][k]:+.2f} % | {sim:+.2f} % | - | - |")
                continue
            lo, hi = planning.bootstrap_interval(values, m, base)
            need = planning.subjects_needed(values, m, base)
            need_text = str(need) if need else f"more than {planning.SIZES[-1]}"
            lines.append(f"| {m} PBO vs {base} | {PAPER_CHANGE[m][k]:+.2f} % "
                         f"({'p < 0.05' if PAPER_SIGNIFICANT[m][k] else 'n.s.'}) | {sim:+.2f} % | "
                         f"[{lo:+.1f}, {hi:+.1f}] % | {need_text} |")
    lines += ["", ("Simulated subjects: the interval is over draws of these twelve, not of people; "
                   "docs/study/calibration.md has the held-out figures." if simulated else
                   "The interval and the power resample these participants."), ""]
    return lines


def console_summary(study: dict) -> list[str]:
    """What ``wander study`` prints: the replay check, the recovery per subject, the side-by-side table."""
    return replay_lines(study, {"robustness": "fig_robustness.png"}) + side_by_side_lines(analyse(study), True)


def write_report(study: dict, out: Path) -> Path:
    out = Path(out)
    result = analyse(study)
    figs = _figures(study, result, out)
    simulated = _simulated(study)
    if simulated:
        cfg = study["config"]
        prefs = cfg.get("preferences", "model")
        about = [f"{len(study['subjects'])} simulated subjects, seed {cfg['seed']}, {cfg['comparisons']} comparisons "
                 f"each; preferences: "
                 + ("Table II replayed (each subject's hidden optimum at its Table II set; "
                    f"{100 * cfg.get('error_rate', 0):.0f} % of close calls answered wrongly)" if prefs == "table2" else
                    "the invented comfort model (M_pref from body mass, D_pref uniform)") + ". "
                 "The run time is on the console and in study.json, not here: the same seed gives this same report."]
    else:
        cfg = study["config"]
        about = [f"{len(study['subjects'])} participants, run {', '.join(cfg['dates'])}; protocol files:", ""]
        about += [f"- `{f}`" for f in cfg["files"]]
    excluded = [(s, c, s["evaluation"]["metrics"][c]["excluded"]) for s in study["subjects"] for c in CONDS
                if s["evaluation"]["metrics"][c].get("excluded")]
    if excluded:
        about += ["", "Left out of the statistics (listed, not used):", ""]
        about += [f"- {_name(s)} {c}: {why} (`{_rel(s['evaluation']['metrics'][c].get('file', '-'), out)}`)"
                  for s, c, why in excluded]
    lines = ["# Simulated study report" if simulated else "# Study report", "",
             ("> A simulation validates the pipeline (controller, tuning, recording, metrics, statistics), "
              "not the paper's findings about people: the subjects here are models." if simulated else
              "> Computed from the lab's protocol files and the recordings they name."), "",
             *about, "",
             "## Personalised parameters (cf. Table II)", "",
             "| subject | height [cm] | weight [kg] | PBO M [kg] | PBO D [N s/m] | paper M | paper D | order | recording |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in study["subjects"]:
        m, d = s["tuning"]["best"]
        rec = _rel(s["evaluation"]["recording"], out)
        lines.append(f"| {_name(s)} | {s['height_cm']} | {s['weight_kg']} | {m:.2f} | {d:.2f} | "
                     f"{_p(s['paper_pbo'][0])} | {_p(s['paper_pbo'][1])} | {'-'.join(s['evaluation']['order'])} | "
                     f"`{rec}` |")
    pr = result["pearson_weight_pbo_mass"]
    lines += ["", f"Pearson correlation of body weight with the PBO mass: r = {pr['r']:.3f}, p = {pr['p']:.4f} "
              f"(n = {pr['n']}); paper: r = {PAPER_R}, p = {PAPER_P}.", ""]
    lines += replay_lines(study, figs)
    lines += side_by_side_lines(result, simulated)
    if simulated:
        lines += model_limits_lines(result)
    lines += planning_lines(result, simulated)
    lines += ["",
              "## Metrics per subject and condition", "",
              "Each row's numbers come from the named recording, `wander metrics FILE --by-condition`.", "",
              "| subject | condition | E_L [N] | E_A [N m] | J_mean [m/s^3] | recording | note |",
              "|---|---|---|---|---|---|---|"]
    for s in study["subjects"]:
        for c in CONDS:
            r = s["evaluation"]["metrics"][c]
            rec = _rel(r.get("file", s["evaluation"]["recording"]), out)
            note = f"left out: {r['excluded']}" if r.get("excluded") else ""
            lines.append(f"| {_name(s)} | {c} | {_p(r['E_L'])} | {_p(r['E_A'])} | {_p(r['J_mean'])} | `{rec}` | {note} |")
    lines += ["", "## Statistics (Wilcoxon signed-rank, alpha = 0.05)", "",
              "| metric | pair | W | p | significant |", "|---|---|---|---|---|"]
    for m in METRICS:
        for w in result["metrics"][m]["wilcoxon"]:
            lines.append(f"| {m} | {w['pair']} | {_p(w['statistic'])} | {_p(w['p'])} | {'*' if w['significant'] else ''} |")
    lines += ["", "## PBO against the literature sets, compared with the paper", "",
              f"| metric | PBO vs LT1 ({'sim' if simulated else 'here'}) | PBO vs LT1 (paper) | "
              f"PBO vs LT2 ({'sim' if simulated else 'here'}) | PBO vs LT2 (paper) |",
              "|---|---|---|---|---|"]
    for m in METRICS:
        s1, s2 = result["metrics"][m]["change_vs_LT1_LT2"]
        p1, p2 = PAPER_CHANGE[m]
        agree = lambda a, b: ("-" if not np.isfinite(a) else  # noqa: E731
                              "same direction" if np.sign(a) == np.sign(b) else "opposite")
        pct = lambda v: f"{v:+.2f} %" if np.isfinite(v) else "-"  # noqa: E731
        lines.append(f"| {m} | {pct(s1)} | {p1:+.2f} % ({agree(s1, p1)}) | {pct(s2)} | {p2:+.2f} % ({agree(s2, p2)}) |")
    lines += ["", "## NASA-TLX (Wilcoxon signed-rank)", "", "| subscale | pair | p | significant |", "|---|---|---|---|"]
    for t in TLX_NAMES:
        for w in result["tlx"][t]["wilcoxon"]:
            lines.append(f"| {t} | {w['pair']} | {_p(w['p'])} | {'*' if w['significant'] else ''} |")
    lines += ["", "## Figures", "", f"![Fig. 3: metrics]({figs['metrics']})", "", f"![Fig. 4: NASA-TLX]({figs['tlx']})", "",
              f"![trajectory]({figs['trajectory']})", "", f"![weight and mass]({figs['weight_mass']})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
