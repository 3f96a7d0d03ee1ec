"""``wander study --calibrate``: fit the simulated person's and base's few
free parameters to Section V's figures on Table II's subjects, and check the
fit on subjects it did not see: each half fitted alone and judged on the
other (issue 31).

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
difference in units of 10 percentage points, and 1 more if the relation
misses issue 31's bar (E_A significant here, J_mean outside +-10 %). The search is coordinate-wise
over each parameter's plausible range (``PLAUSIBLE`` in
``wander.evaluation.calibration``), twice round.

Held out, each half is judged by the fit on the other (two-fold
cross-validation, ``folds``): one split is a test of six subjects, and the
two halves' own fits disagree (``docs/study/calibration.md``), so the
held-out figures are all twelve subjects', each from the fit that did not
see it. The study's values are the same search's fit on all twelve.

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

from wander.evaluation.calibration import BEFORE, PLAUSIBLE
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
# Where every search starts: fixed, not the configuration's defaults, so that
# a re-run does not depend on what the last run wrote there. (The first
# half's fit of commit 0b52f7b, the defaults until the fit on all twelve;
# every value on the search's grid of LEVELS values per range.)
SEARCH_START: dict[str, float] = {"sway_force_n": 0.0, "step_force_n": 0.0, "comfortable_push_n": 22.0,
                                  "lateral_push_ratio": 0.4, "roll_out": 0.0, "roller_ripple": 0.0,
                                  "odom_speed_noise_m_s": 5e-5 / 3}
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


# A relation the paper found not significant that misses the bar here (E_A
# against LT2 significant, J_mean against LT1 outside its band) counts as
# much as a significant one at twice its size: the difference alone let a
# fit on all twelve (whose test reaches p < 0.05 with a smaller, less
# consistent change than six subjects') take a change the paper did not find.
MISSED_NOT_SIGNIFICANT = 1.0


def relation_error(r: Relation) -> float:
    if r.paper_significant:
        if r.ratio <= 0:
            return 4.0 + (abs(r.simulated) / 10.0) ** 2
        return math.log2(r.ratio) ** 2
    return ((r.simulated - r.paper) / 10.0) ** 2 + (0.0 if r.holds()[0] else MISSED_NOT_SIGNIFICANT)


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
    objective, every candidate tried and the best values' trials (``measure``'s,
    so that nobody walks them again)."""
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
    return best, best_f, tried, cache[json.dumps(best, sort_keys=True)][1]


def folds(fitting, held_out) -> tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]:
    """Two-fold cross-validation: each half fitted, the other held out."""
    return (tuple(fitting), tuple(held_out)), (tuple(held_out), tuple(fitting))


def calibrate_study(out_dir: str = "study-calibration", workers: int = 2, levels: int = LEVELS,
                    rounds: int = ROUNDS, fitting=FITTING, held_out=HELD_OUT, rate_hz: float = RATE_HZ,
                    progress: bool = True) -> dict:
    """Fit on each half and measure the fit on the other (``folds``), then
    fit on both halves together (the study's values); writes
    calibration.json and calibration.md in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    everyone = tuple(fitting) + tuple(held_out)

    def say(what):
        def show(k, values, f):
            if progress:
                shown = ", ".join(f"{n} {v:g}" for n, v in values.items())
                print(f"[{time.perf_counter() - t0:6.0f} s] {what}, candidate {k}: {shown}: objective {f:.3f}",
                      file=sys.stderr, flush=True)
        return show

    done = []
    with worker_pool(workers) as pool:
        for k, (fit_on, hold) in enumerate(folds(fitting, held_out), 1):
            best, best_f, tried, _measured = search(pool, dict(SEARCH_START), fit_on, levels, rounds,
                                         say(f"fit {k} of 3 (on {_names(fit_on)})"), rate_hz)
            done.append({"fitting_subjects": list(fit_on), "held_out_subjects": list(hold), "fitted": best,
                         "objective": best_f, "candidates": tried, "held_out": measure(best, hold, pool, rate_hz)})
        best, best_f, tried, measured = search(pool, dict(SEARCH_START), everyone, levels, rounds,
                                               say("fit 3 of 3 (on all)"), rate_hz)
        values = {"all": measured, "before": measure(BEFORE, everyone, pool, rate_hz),
                  "held_out": {m: {c: done[0]["held_out"][m][c] + done[1]["held_out"][m][c] for c in CONDS}
                               for m in METRICS}}
    result = {"fitted": best, "objective": best_f, "plausible": {k: list(v) for k, v in PLAUSIBLE.items()},
              "subjects": list(everyone), "held_out_subjects": done[0]["held_out_subjects"] + done[1]["held_out_subjects"],
              "rate_hz": rate_hz, "candidates": tried, "folds": done, "values": values,
              "wall_s": time.perf_counter() - t0}
    (out / "calibration.json").write_text(json.dumps(result, indent=1))
    (out / "calibration.md").write_text("\n".join(report_lines(result)) + "\n")
    return result


def _names(subjects) -> str:
    return ", ".join(f"S{s}" for s in subjects)


def report_lines(result: dict) -> list[str]:
    everyone, held, before = (result["values"][k] for k in ("all", "held_out", "before"))
    one, two = result["folds"]
    n = len(result["subjects"])
    half = min(len(one["fitting_subjects"]), len(one["held_out_subjects"]))  # the smaller half
    lines = ["# The study's person and base, calibrated to Section V", "",
             f"Fitted on all {n} subjects: the study's and the live stack's values (objective "
             f"{result['objective']:.3f}, {len(result['candidates'])} candidates; 0 = every relation at the paper's "
             "value, 1 per relation at twice or half its size). Held out, two-fold: fit 1 on "
             f"{_names(one['fitting_subjects'])} (objective {one['objective']:.3f}) judged on "
             f"{_names(one['held_out_subjects'])}, and fit 2 the other way round (objective {two['objective']:.3f}); "
             f"the held-out column is all {n} subjects, each from the fit that did not see it. Evaluation trials "
             f"at {result['rate_hz']:g} Hz, PBO = each subject's Table II set.", "",
             "| parameter | fitted on all | fit 1 | fit 2 | plausible range | why that range |",
             "|---|---|---|---|---|---|"]
    for name, value in result["fitted"].items():
        lo, hi, why = result["plausible"][name]
        lines.append(f"| {name} | {value:g} | {one['fitted'][name]:g} | {two['fitted'][name]:g} | {lo:g} - {hi:g} | "
                     f"{why} |")
    lines += ["", "| relation | paper | all, fitted | held out (95 % interval over subject draws) | held out by fit 1 | "
              "held out by fit 2 | before issue 31 | holds held out | subjects for p < 0.05 at 80 % power |",
              "|---|---|---|---|---|---|---|---|---|"]
    for ra, rh, r1, r2, rb in zip(relations(everyone), relations(held), relations(one["held_out"]),
                                  relations(two["held_out"]), relations(before)):
        lo, hi = bootstrap_interval(held, rh.metric, rh.base)
        ok, why = rh.holds()
        need = subjects_needed(everyone, rh.metric, rh.base) if rh.paper_significant else None
        need_text = (str(need) if need else f"more than {SIZES[-1]}") if rh.paper_significant else "(n.s. in the paper)"
        sig = "p < 0.05" if rh.paper_significant else "n.s."
        lines.append(f"| {rh.name} | {rh.paper:+.2f} % ({sig}) | {ra.simulated:+.2f} % (p = {ra.p:.3f}) | "
                     f"{rh.simulated:+.2f} % [{lo:+.1f}, {hi:+.1f}] (p = {rh.p:.3f}) | "
                     f"{r1.simulated:+.2f} % (p = {r1.p:.3f}) | {r2.simulated:+.2f} % (p = {r2.p:.3f}) | "
                     f"{rb.simulated:+.2f} % | {'yes' if ok else 'no: ' + why} | {need_text} |")
    lines += ["", f"The power column resamples all {n} subjects' paired values at the values fitted on all: how "
              "many subjects a lab would need to see the simulated effect at p < 0.05 four times in five. Where "
              f"fit 1 and fit 2 differ, {half} subjects did not decide the value; a half's own column is {half} "
              f"subjects, whose paired test cannot give p below {2 / 2 ** half:.3f}.", ""]
    return lines
