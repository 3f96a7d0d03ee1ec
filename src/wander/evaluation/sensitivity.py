"""Which part of the simulated person and path decides the relations of
Section V between LT1, LT2 and Table II's sets: each factor varied alone
about the study's calibration (``wander.evaluation.calibration``), E_L and
J_mean on the evaluation path for LT1, LT2 and Table II's mean set
(M = 75.4 kg, D = 59.2 N s/m, the average subject's choice), walked by a
70 kg person; ``--subjects`` adds subjects' own sets (with their body mass).

    python -m wander.evaluation.sensitivity --out docs/figures

writes ``sensitivity.json`` and ``fig_sensitivity.png``. Slow (a few
minutes): run it niced.
"""

from __future__ import annotations

import argparse
import json
from wander.evaluation.workers import worker_pool
from pathlib import Path

import numpy as np

from wander.config import load_config
from wander.evaluation.closed_loop import ClosedLoop
from wander.evaluation.table2 import TABLE_II
from wander.params import CONDITIONS
from wander.sensor_bridge.paths import WalkingPath

RATE_HZ = 250.0
# The evaluation path before issue 18: 2 m in 5 s, 1 m in 4 s, one minimum-jerk profile each.
OLD_PATH = {"name": "evaluation-old", "loop": False, "intro": [{"pause": 3.0}], "segments": [
    {"move": [2.0, 0, 0], "duration": 5.0}, {"pause": 1.0}, {"move": [-2.0, 0, 0], "duration": 5.0}, {"pause": 1.0},
    {"move": [0, 1.0, 0], "duration": 4.0}, {"pause": 1.0}, {"move": [0, -1.0, 0], "duration": 4.0}, {"pause": 1.0},
    {"figure8": {"length": 3.0, "width": 1.2}, "duration": 20.0, "heading": "tangent"}, {"pause": 1.0}]}

# (factor, value label, settings): each varies one thing about the calibration.
FACTORS: list[tuple[str, str, dict]] = [
    ("gait oscillation [x 1 mm / 2 mm]", "0", {"gait": 0.0}),
    ("gait oscillation [x 1 mm / 2 mm]", "1", {}),
    ("gait oscillation [x 1 mm / 2 mm]", "2", {"gait": 2.0}),
    ("sensor noise [x 1 kHz spec]", "0", {"noise": 0.0}),
    ("sensor noise [x 1 kHz spec]", "0.5", {}),
    ("sensor noise [x 1 kHz spec]", "1", {"noise": 1.0}),
    ("coupling K, B [x default]", "1", {}),
    ("coupling K, B [x default]", "2", {"coupling": 2.0}),
    ("force dead band [N]", "1", {}),
    ("force dead band [N]", "3", {"deadband": 3.0}),
    ("evaluation path", "old", {"path": "old"}),
    ("evaluation path", "new", {}),
]


def trial_metrics(m: float, d: float, body_mass: float, settings: dict, subject: int = 1) -> dict:
    """E_L, E_A, J_mean of one evaluation trial with (m, d) (true bias removed)."""
    from wander.evaluation.calibration import calibrate
    from wander.evaluation.study import _loop_config, path_metrics

    base = load_config(env={})
    cfg = _loop_config(base, body_mass, "evaluation", RATE_HZ, subject, calibrated=False)
    calibrate(cfg, RATE_HZ, gait_scale=settings.get("gait", 1.0), noise_scale=settings.get("noise"))
    if "coupling" in settings:
        p, k = cfg.sensor_bridge.person, settings["coupling"]
        p.coupling_stiffness_n_per_m *= k
        p.coupling_damping_ns_per_m *= k
    if "deadband" in settings:
        cfg.admittance.force_deadband_n = settings["deadband"]
    path = WalkingPath(OLD_PATH) if settings.get("path") == "old" else None
    loop = ClosedLoop(cfg, path)
    loop.set_params(m, d)
    return path_metrics(loop)


def _job(args):
    key, m, d, mass, settings, subject = args
    return key, trial_metrics(m, d, mass, settings, subject)


DEFAULT_SUBJECTS: tuple[int, ...] = ()
TABLE_II_MEAN = (float(np.mean([v[2] for v in TABLE_II.values()])), float(np.mean([v[3] for v in TABLE_II.values()])))


def sweep(workers: int = 2, subjects=DEFAULT_SUBJECTS) -> list[dict]:
    jobs = []
    unique = {json.dumps(settings, sort_keys=True): settings for _f, _l, settings in FACTORS}  # the calibration once
    for sk, settings in unique.items():
        for cond, (m, d) in CONDITIONS.items():
            jobs.append(((sk, cond), m, d, 70.0, settings, 1))
        jobs.append(((sk, "Table II mean"), *TABLE_II_MEAN, 70.0, settings, 1))
        for subject in subjects:
            _h, mass, m, d = TABLE_II[subject]
            jobs.append(((sk, f"S{subject}"), m, d, float(mass), settings, subject))
    out: dict = {}
    with worker_pool(workers) as pool:
        for key, r in pool.map(_job, jobs):
            out[key] = r
    rows = []
    for factor, label, settings in FACTORS:
        fi = json.dumps(settings, sort_keys=True)
        row = {"factor": factor, "value": label, "settings": settings}
        for metric in ("E_L", "E_A", "J_mean"):
            row[metric] = {"LT1": out[(fi, "LT1")][metric], "LT2": out[(fi, "LT2")][metric],
                           "Table II": out[(fi, "Table II mean")][metric],
                           "per subject": {f"S{s}": out[(fi, f"S{s}")][metric] for s in subjects}}
        rows.append(row)
    return rows


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    factors = list(dict.fromkeys(r["factor"] for r in rows))
    fig, axes = plt.subplots(2, len(factors), figsize=(3.2 * len(factors), 6), dpi=110, squeeze=False)
    for col, factor in enumerate(factors):
        sub = [r for r in rows if r["factor"] == factor]
        x = np.arange(len(sub))
        for row_i, metric in enumerate(("E_L", "J_mean")):
            ax = axes[row_i, col]
            for cond, style in (("LT1", "s-"), ("LT2", "^-"), ("Table II", "o-")):  # Table II: its mean set
                ax.plot(x, [r[metric][cond] for r in sub], style, label=cond)
            ax.set_xticks(x, [r["value"] for r in sub])
            ax.set_xlabel(factor, fontsize=8)
            ax.set_ylabel("E_L [N]" if metric == "E_L" else "J_mean [m/s$^3$]")
            if row_i == 0 and col == 0:
                ax.legend(["LT1", "LT2", "Table II mean set"], fontsize=8)
    fig.suptitle("Sensitivity of E_L and J_mean to the simulated person and path "
                 "(one factor at a time about the study's calibration)")
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--subjects", type=int, nargs="+", default=list(DEFAULT_SUBJECTS))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep(args.workers, tuple(args.subjects))
    (out / "sensitivity.json").write_text(json.dumps(rows, indent=1))
    figure(rows, out / "fig_sensitivity.png")
    for r in rows:
        print(f"{r['factor']:<34} {r['value']:>4}  " + "  ".join(
            f"{m} " + " ".join(f"{c}={r[m][c]:.3f}" for c in ("LT1", "LT2", "Table II")) for m in ("E_L", "J_mean")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
