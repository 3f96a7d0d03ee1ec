"""``wander study --calibrate``: fit the simulated person's and base's few
free parameters to Section V's figures on one half of Table II's subjects,
and report the other half (issue 31).

Each candidate is judged by the evaluation trials alone (LT1, LT2 and the
subject's Table II set on the evaluation path, with the subject's body
mass): the study's tuning recovers Table II's set (0.03 of the box on
average), so its PBO condition is that set here, and a candidate costs
seconds, not the study's minutes.

The objective adds one term per relation of Section V (PBO against LT1 and
LT2 on E_L, E_A and J_mean; ``relation_error``): for a change the paper found
significant, the squared log2 of the simulated over the paper's change (1 at
twice or half the size; 4 plus that if the directions differ); for the two it
found not significant (J_mean against LT1, E_A against LT2), the squared
difference in units of 10 percentage points. The search is coordinate-wise
over each parameter's plausible range (``PLAUSIBLE`` in
``wander.evaluation.calibration``), twice round.

The pure parts (relations and objective here, intervals and power in
``wander.evaluation.planning``) take per-subject metric values;
``calibrate_study`` runs the trials in worker processes.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wander.evaluation.calibration import BEFORE, CALIBRATED, PLAUSIBLE
from wander.evaluation.planning import SIZES, bootstrap_interval, subjects_needed
from wander.evaluation.study import StudyConfig
from wander.evaluation.report import (CONDS, METRICS, PAPER_CHANGE, PAPER_SIGNIFICANT, percent_change, relation_holds,
                                      wilcoxon_pairs)
from wander.evaluation.table2 import TABLE_II
from wander.evaluation.workers import settled, worker_pool
from wander.params import CONDITIONS

BASES = ("LT1", "LT2")
# The two halves, alternating in order of body weight (the person's dynamics
# scale with it), so that each spans Table II's 42-98 kg: the 1st, 3rd, ...
# lightest fit, the 2nd, 4th, ... are held out. (Odd and even subject
# numbers put five of the six lightest in one half.)
BY_WEIGHT = tuple(sorted(TABLE_II, key=lambda s: (TABLE_II[s][1], s)))
FITTING = BY_WEIGHT[0::2]
HELD_OUT = BY_WEIGHT[1::2]
RATE_HZ = StudyConfig().rate_hz  # the study's own step
LEVELS = 4  # values tried per parameter and round
ROUNDS = 2


def trial_metrics(subject: int, condition: str, values: dict[str, float], rate_hz: float = RATE_HZ) -> dict:
    """E_L, E_A, J_mean of one evaluation trial of ``condition`` (LT1, LT2 or
    PBO = the subject's Table II set), its person and base set to ``values``."""
    from wander.config import load_config
    from wander.evaluation.closed_loop import ClosedLoop
    from wander.evaluation.study import _loop_config, path_metrics, trial_seed

    _h, mass, m_pbo, d_pbo = TABLE_II[subject]
    m, d = (m_pbo, d_pbo) if condition == "PBO" else CONDITIONS[condition]
    cfg = _loop_config(load_config(env={}), mass, "evaluation", rate_hz, trial_seed(subject, condition),
                       calibrated=True, physics=values)
    loop = ClosedLoop(cfg)
    loop.set_params(m, d)
    return path_metrics(loop)  # a standstill fault in the trial raises there, never silently


def _job(args):
    subject, condition, values, rate_hz = args
    settled()
    return subject, condition, trial_metrics(subject, condition, values, rate_hz)


def measure(values: dict[str, float], subjects, pool, rate_hz: float = RATE_HZ) -> dict:
    """{metric: {condition: [value per subject]}} for these subjects."""
    jobs = [(s, c, values, rate_hz) for s in subjects for c in CONDS]
    got = {(s, c): r for s, c, r in pool.map(_job, jobs)}
    return {m: {c: [got[(s, c)][m] for s in subjects] for c in CONDS} for m in METRICS}


# --- the pure part: relations and objective -----------------------------

@dataclass(frozen=True)
class Relation:
    metric: str
    base: str
    paper: float
    paper_significant: bool
    simulated: float
    p: float

    @property
    def name(self) -> str:
        return f"{self.metric} PBO vs {self.base}"

    @property
    def ratio(self) -> float:
        return self.simulated / self.paper

    def holds(self) -> tuple[bool, str]:
        """Issue 31's bar for this relation (``report.relation_holds``), and why not."""
        return relation_holds(self.metric, BASES.index(self.base), self.simulated, self.p)


def relations(values: dict) -> list[Relation]:
    """Each relation as the study's report computes it (``percent_change``,
    ``wilcoxon_pairs``; no test possible counts as p = 1)."""
    out = []
    for m in METRICS:
        changes = percent_change(values[m])
        tests = {w["pair"]: w["p"] for w in wilcoxon_pairs(values[m])}
        for k, base in enumerate(BASES):
            p = tests[f"{base}-PBO"]
            out.append(Relation(m, base, PAPER_CHANGE[m][k], PAPER_SIGNIFICANT[m][k], changes[k],
                                1.0 if p is None else p))
    return out


def relation_error(r: Relation) -> float:
    if r.paper_significant:
        if r.ratio <= 0:
            return 4.0 + (abs(r.simulated) / 10.0) ** 2
        return math.log2(r.ratio) ** 2
    return ((r.simulated - r.paper) / 10.0) ** 2


def objective(values: dict) -> float:
    return float(sum(relation_error(r) for r in relations(values)))


# --- the search ---------------------------------------------------------

def _levels(name: str, levels: int) -> list[float]:
    lo, hi, _why = PLAUSIBLE[name]
    return [float(v) for v in np.linspace(lo, hi, levels)]


def search(pool, start: dict[str, float], subjects=FITTING, levels: int = LEVELS, rounds: int = ROUNDS,
           progress=None, rate_hz: float = RATE_HZ) -> tuple[dict, float, list[dict]]:
    """Coordinate search: each parameter over its plausible range in turn,
    the others held, ``rounds`` times round. Returns the best values, their
    objective and every candidate tried."""
    cache: dict[str, tuple[float, dict]] = {}
    tried: list[dict] = []

    def judge(values: dict) -> float:
        key = json.dumps(values, sort_keys=True)
        if key not in cache:
            got = measure(values, subjects, pool, rate_hz)
            cache[key] = (objective(got), got)
            tried.append({"values": dict(values), "objective": cache[key][0]})
            if progress:
                progress(len(tried), values, cache[key][0])
        return cache[key][0]

    best = dict(start)
    best_f = judge(best)
    for _ in range(rounds):
        for name in PLAUSIBLE:
            for v in _levels(name, levels):
                cand = dict(best, **{name: v})
                f = judge(cand)
                if f < best_f:
                    best, best_f = cand, f
    return best, best_f, tried


def calibrate_study(out_dir: str = "study-calibration", workers: int = 2, levels: int = LEVELS,
                    rounds: int = ROUNDS, fitting=FITTING, held_out=HELD_OUT, rate_hz: float = RATE_HZ,
                    progress: bool = True) -> dict:
    """Fit on ``fitting``, report ``held_out``; writes calibration.json and
    calibration.md in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    def say(k, values, f):
        if progress:
            shown = ", ".join(f"{n} {v:g}" for n, v in values.items())
            print(f"[{time.perf_counter() - t0:6.0f} s] candidate {k}: {shown}: objective {f:.3f}", file=sys.stderr,
                  flush=True)

    with worker_pool(workers) as pool:
        best, best_f, tried = search(pool, dict(CALIBRATED), fitting, levels, rounds, say, rate_hz)
        halves = {"fitting": measure(best, fitting, pool, rate_hz), "held_out": measure(best, held_out, pool, rate_hz),
                  "held_out_before": measure(BEFORE, held_out, pool, rate_hz)}
    result = {"fitted": best, "objective": best_f, "plausible": {k: list(v) for k, v in PLAUSIBLE.items()},
              "fitting_subjects": list(fitting), "held_out_subjects": list(held_out), "rate_hz": rate_hz,
              "candidates": tried, "values": halves, "wall_s": time.perf_counter() - t0}
    (out / "calibration.json").write_text(json.dumps(result, indent=1))
    (out / "calibration.md").write_text("\n".join(report_lines(result)) + "\n")
    return result


def report_lines(result: dict) -> list[str]:
    fit, held, before = (result["values"][k] for k in ("fitting", "held_out", "held_out_before"))
    both = {m: {c: fit[m][c] + held[m][c] for c in fit[m]} for m in METRICS}
    lines = ["# The study's person and base, calibrated to Section V", "",
             f"Fitted on subjects {', '.join(f'S{s}' for s in result['fitting_subjects'])}; held out: "
             f"{', '.join(f'S{s}' for s in result['held_out_subjects'])}. Evaluation trials at "
             f"{result['rate_hz']:g} Hz, PBO = each subject's Table II set. "
             f"{len(result['candidates'])} candidates, objective {result['objective']:.3f} "
             "(0 = every relation at the paper's value; 1 per relation at twice or half its size).", "",
             "| parameter | fitted | plausible range | why that range |", "|---|---|---|---|"]
    for name, value in result["fitted"].items():
        lo, hi, why = result["plausible"][name]
        lines.append(f"| {name} | {value:g} | {lo:g} - {hi:g} | {why} |")
    lines += ["", "| relation | paper | fitting half | held-out half (95 % interval over subject draws) | "
              "held-out, before | holds on the held-out half | subjects for p < 0.05 at 80 % power |",
              "|---|---|---|---|---|---|---|"]
    for rf, rh, rb in zip(relations(fit), relations(held), relations(before)):
        lo, hi = bootstrap_interval(held, rh.metric, rh.base)
        ok, why = rh.holds()
        need = subjects_needed(both, rh.metric, rh.base) if rh.paper_significant else None
        need_text = (str(need) if need else f"more than {SIZES[-1]}") if rh.paper_significant else "(n.s. in the paper)"
        sig = "p < 0.05" if rh.paper_significant else "n.s."
        lines.append(f"| {rh.name} | {rh.paper:+.2f} % ({sig}) | {rf.simulated:+.2f} % (p = {rf.p:.3f}) | "
                     f"{rh.simulated:+.2f} % [{lo:+.1f}, {hi:+.1f}] (p = {rh.p:.3f}) | {rb.simulated:+.2f} % | "
                     f"{'yes' if ok else 'no: ' + why} | {need_text} |")
    lines += ["", "The power column resamples all twelve subjects' paired values at the fitted parameters: how many "
              "subjects a lab would need to see the simulated effect at p < 0.05 four times in five.", ""]
    return lines
