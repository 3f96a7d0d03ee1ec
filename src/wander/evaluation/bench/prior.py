"""``wander bench prior``: does the population prior reach the same gap in
fewer comparisons?

Simulated subjects with the body masses of the paper's Table II, each with
the hidden comfort model of ``comfort.py``. The trial measurements come from
a static proxy of walking at a steady 0.4 m/s with 1 m/s^2 starts (effort =
eta D v + M a / 2; jerk falling with the time constant M / (eta D)), so the
cost is cheap to evaluate; the answers carry the model's noise. For each
subject, the others' optima (argmin on a grid) are the stored profiles;
the subject is tuned with and without the prior from them (leave-one-out).
"""

from __future__ import annotations

import numpy as np

from wander.params import ETA, H_MAX
from wander.params import MD_BOX as BOX
from wander.evaluation.subject.comfort import ComfortModel
from wander.evaluation.table2 import TABLE_II
from wander.optimizer.preference_optimizer import PreferenceOptimizer
from wander.optimizer.profiles import fit_prior

V, A = 0.4, 1.0


def static_cost(model: ComfortModel, m, d):
    effort = ETA * d * V + 0.5 * m * A
    jerk = 4.0 * A * ETA * d / m
    return model.cost(effort, jerk, m, d)


def bench_prior(seeds: int = 5, budget: int = H_MAX + 1, target_gap: float = 0.05) -> dict:
    mm, dd = np.meshgrid(np.linspace(*BOX[0], 181), np.linspace(*BOX[1], 321))
    subjects = {}
    for sid, (_h, mass, _m, _d) in TABLE_II.items():
        model = ComfortModel(mass, seed=sid)
        costs = static_cost(model, mm, dd)
        k = int(np.argmin(costs))
        subjects[sid] = (mass, model, (mm.flat[k], dd.flat[k]), float(costs.min()), float(np.median(costs)))
    curves = {"prior": [], "no_prior": []}
    for sid, (mass, model, _opt, f_min, f_med) in subjects.items():
        others = [subjects[o] for o in subjects if o != sid]
        prior = fit_prior([o[0] for o in others], [o[2][0] for o in others], [o[2][1] for o in others], mass, BOX)
        for seed in range(seeds):
            for mode in curves:
                rng_model = ComfortModel(mass, seed=sid)  # same hidden preference, fresh answer noise
                rng_model.rng = np.random.default_rng(1000 * sid + seed)
                opt = PreferenceOptimizer(BOX, max_evals=budget, seed=seed)
                if mode == "prior":
                    opt.design[0] = opt.to_unit(prior)
                opt.ask()
                gaps = [(static_cost(model, *opt.best) - f_min) / (f_med - f_min)]
                while opt.remaining:
                    b = opt.ask()
                    opt.tell(rng_model.compare(static_cost(model, *b), static_cost(model, *opt.best)))
                    gaps.append((static_cost(model, *opt.best) - f_min) / (f_med - f_min))
                curves[mode].append(gaps)
    out = {"subjects": len(subjects), "seeds": seeds, "budget": budget, "target_gap": target_gap}
    for mode, runs in curves.items():
        arr = np.array(runs)
        reach = [next((k for k, g in enumerate(r) if g <= target_gap), budget) for r in runs]
        out[mode] = {
            "median_gap_by_comparison": [round(float(v), 4) for v in np.median(arr, axis=0)],
            "comparisons_to_target_median": float(np.median(reach)),
            "comparisons_to_target_mean": round(float(np.mean(reach)), 2),
            "reached_target": round(float(np.mean([r <= budget - 1 for r in reach])), 3),
        }
    return out
