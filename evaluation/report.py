"""Statistics and the report of a study (Section V): Wilcoxon signed-rank
tests between conditions, the Pearson correlation of body weight with the
PBO mass, percent changes, figures, and a Markdown report in which every
number names the recording it came from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

METRICS = ("E_L", "E_A", "J_mean")
CONDS = ("LT1", "LT2", "PBO")
PAIRS = (("LT1", "LT2"), ("LT1", "PBO"), ("LT2", "PBO"))
ALPHA = 0.05
# The paper's Section V figures: percent change of PBO against LT1 and LT2.
PAPER_CHANGE = {"E_L": (-17.61, -13.93), "E_A": (-13.26, 3.57), "J_mean": (-1.12, -5.95)}
PAPER_R, PAPER_P = 0.59, 0.0416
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
        res = stats.wilcoxon(x[ok], y[ok])
        out.append({"pair": f"{a}-{b}", "statistic": float(res.statistic), "p": float(res.pvalue),
                    "significant": bool(res.pvalue < ALPHA)})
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
    }


def _simulated(study: dict) -> bool:
    return study["config"].get("kind") != "lab"


def _figures(study: dict, result: dict, out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), dpi=110)
    units = {"E_L": "N", "E_A": "N m", "J_mean": "m/s^3"}
    for ax, m in zip(axes, METRICS):
        vals = [np.asarray(result["metrics"][m]["values"][c], dtype=float) for c in CONDS]
        ax.boxplot([v[np.isfinite(v)] for v in vals], tick_labels=CONDS)
        ax.set_title(f"{m} [{units[m]}]")
    fig.suptitle("Metrics per condition (simulated subjects)" if _simulated(study) else
                 f"Metrics per condition ({len(study['subjects'])} participants)")
    fig.tight_layout()
    figs["metrics"] = "fig_metrics.png"
    fig.savefig(out / figs["metrics"])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(12, 4), dpi=110)
    pos, labels = [], []
    data = []
    for i, t in enumerate(TLX_NAMES):
        for j, c in enumerate(CONDS):
            data.append(result["tlx"][t]["values"][c])
            pos.append(i * 4 + j)
        labels.append((i * 4 + 1, t))
    bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True)
    for k, patch in enumerate(bp["boxes"]):
        patch.set_facecolor(("#8dd3c7", "#ffffb3", "#bebada")[k % 3])
    ax.set_xticks([p for p, _ in labels], [n for _, n in labels])
    ax.set_ylabel("NASA-TLX (0-100)")
    ax.legend([bp["boxes"][k] for k in range(3)], CONDS, loc="upper right")
    fig.tight_layout()
    figs["tlx"] = "fig_tlx.png"
    fig.savefig(out / figs["tlx"])
    plt.close(fig)

    from wander.recorder.reading import load

    first = study["subjects"][0]
    rec = load(Path(first["evaluation"]["recording"]))
    fig, ax = plt.subplots(figsize=(6, 5), dpi=110)
    o = rec["odom"]
    ax.plot(o[:, 1], o[:, 2], lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{_name(first)}: the robot's path")
    fig.tight_layout()
    figs["trajectory"] = "fig_trajectory.png"
    fig.savefig(out / figs["trajectory"])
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
    fig.savefig(out / figs["weight_mass"])
    plt.close(fig)
    return figs


def _rel(path: str, out: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(out.resolve()))
    except ValueError:
        return str(path)


def _name(s: dict) -> str:
    return s.get("name") or f"S{s['subject']:02d}"


def _p(v) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.4f}"


def write_report(study: dict, out: Path) -> Path:
    out = Path(out)
    result = analyse(study)
    figs = _figures(study, result, out)
    simulated = _simulated(study)
    if simulated:
        about = [f"{len(study['subjects'])} simulated subjects, seed {study['config']['seed']}, "
                 f"{study['config']['comparisons']} comparisons each; wall time {study['wall_s']:.1f} s."]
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
              f"(n = {pr['n']}); paper: r = {PAPER_R}, p = {PAPER_P}.", "",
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
    lines += ["", "## Figures", "", f"![metrics]({figs['metrics']})", "", f"![NASA-TLX]({figs['tlx']})", "",
              f"![trajectory]({figs['trajectory']})", "", f"![weight and mass]({figs['weight_mass']})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
