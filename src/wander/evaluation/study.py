"""``wander study``: the paper's protocol (Section IV-A) on simulated subjects,
in-process and faster than real time, with the same controller, person and
base cores the services run.

Per subject (Table II's heights and weights), with a hidden preference:

* ``table2`` (the default): Table II replayed (``subject/replay.py``). A grid
  of simulated trials over the box measures the subject's effort and jerk;
  the preference adds a personal term whose optimum, with the measured
  terms, lies at the subject's Table II (M, D); the check prints where the
  total's argmin lies. The study then measures whether PBO recovers it
  (the recovery error, in box units), and how that degrades with the share
  of close calls answered wrongly (the robustness sweep, on the measured
  grid: no closed loop, so it is fast).
* ``model``: the invented comfort model of ``subject/comfort.py`` (M_pref
  from body mass, D_pref uniform): it shows the pipeline runs, no more.

The person, sensor and base are the live stack's, their free parameters
fitted to Section V on Table II's subjects and checked half against half
(``wander study --calibrate``, ``wander.evaluation.calibration``); the sensor's noise is
averaged to the study's rate. Each evaluation trial is its own walk (the
person varies from trial to trial) and lasts until the person has walked the
whole path, however much they slowed.

1. Tuning: the person walks the ``tuning`` path continuously while sets A
   (the best) and B (the candidate) are switched on the fly, each tried for
   ``trial_s`` after ``settle_s``; the subject answers from the trial's
   measured effort and jerk; H_max comparisons (wander.params.H_MAX).
2. Evaluation: LT1 (M = 10, D = 120), LT2 (M = 33, D = 72.6) and the
   subject's PBO result, in a counterbalanced order (the six orders of three
   conditions, cycled over subjects), each a trial on the ``evaluation`` path
   (linear, lateral and figure-8 segments), recorded to one MCAP file per
   subject with condition marks. The metrics come from that file.
3. A NASA-TLX per condition, filled from the same comfort terms.

Deterministic for a seed.
"""

from __future__ import annotations

import json
import math
import sys
import time
from wander.evaluation.workers import settled, worker_pool
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from wander.params import CONDITIONS, H_MAX, MD_BOX, ORDERS
from wander.evaluation.closed_loop import EPOCH, ClosedLoop
from wander.config import WanderConfig, load_config
from wander.config.base_bridge import Ros2Config
from wander.bus.contract import Keys
from wander.evaluation.calibration import calibrate
from wander.evaluation.subject.comfort import E_REF, J_REF, ComfortModel, trial_measurements
from wander.evaluation.subject.replay import MeasuredSurface, ReplayPreference, box_distance
from wander.evaluation.table2 import TABLE_II
from wander.config.optimizer import TUNING_LAP_S
from wander.optimizer.preference_optimizer import PreferenceOptimizer
from wander.sensor_bridge.person import MIN_PACE
from wander.recorder.mcap_log import McapLog
from wander.evaluation.recordings import file_metrics


BASE_COMMAND_HZ = float(Ros2Config.model_fields["rate_hz"].default)


@dataclass
class StudyConfig:
    out_dir: str = "study"
    subjects: tuple[int, ...] = tuple(TABLE_II)
    seed: int = 0
    comparisons: int = H_MAX
    trial_s: float = TUNING_LAP_S  # one lap of the tuning walk
    settle_s: float = 0.5
    # The closed loop's step: the rate the robot's base takes commands at (the
    # ROS 2 driver's, 100 Hz), so the simulated base takes a new command as
    # often as the robot's; the sensor is averaged to it (calibration.py).
    rate_hz: float = BASE_COMMAND_HZ
    evaluation_path: str = "evaluation"
    tuning_path: str = "tuning"
    workers: int = 2
    preferences: str = "table2"  # "table2" (Table II replayed) or "model" (invented)
    error_rate: float = 0.1  # table2: share of close calls answered wrongly
    grid: int = 4  # table2: simulated trials per axis of the box for the measured surface
    robustness_rates: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3)
    # table2: PBO runs per subject and rate for the robustness sweep (0: none).
    # Each is H_max GLISp asks (seconds of CPU), so the sweep is opt-in.
    robustness_repeats: int = 0
    calibrated: bool = True  # the person and sensor of wander.evaluation.calibration


PREFERENCES = ("table2", "model")


def trial_seed(subject: int, condition: str) -> int:
    """Each evaluation trial its own walk (the person varies from trial to trial)."""
    return subject * 10 + 1 + ("LT1", "LT2", "PBO").index(condition)


def _loop_config(base: WanderConfig, mass: float, path: str, rate_hz: float, seed: int,
                 calibrated: bool = True, physics: dict[str, float] | None = None) -> WanderConfig:
    cfg = base.model_copy(deep=True)
    cfg.sensor_bridge.rate_hz = rate_hz
    cfg.sensor_bridge.person.mass_kg = mass
    cfg.sensor_bridge.person.path = path
    cfg.sensor_bridge.person.seed = seed
    cfg.base_bridge.model.seed = seed
    cfg.admittance.tare_samples = int(rate_hz)  # one second of the opening pause
    if calibrated:
        calibrate(cfg, rate_hz, physics=physics)
    return cfg


def _run(loop: ClosedLoop, seconds: float, sink=None) -> tuple[np.ndarray, np.ndarray]:
    """Advance; returns the tared planar forces and (t, ax, ay) odometry samples."""
    readings, accs = [], []
    for _ in range(int(round(seconds / loop.dt))):
        readings.append(loop.step())
        if loop.odom_due:
            ax, ay, _ = loop.base.acc3
            accs.append((loop.t, ax, ay))
            if sink is not None:
                sink(loop.last_wrench, loop.odometry())
        elif sink is not None:
            sink(loop.last_wrench, None)
    if loop.faults:
        # The base bridge's monitor stopped the simulated robot: the trial
        # measured a braked base, not the person's walk. Never silently.
        f = loop.faults[0]
        raise RuntimeError(f"the simulated trial was stopped by the standstill monitor at t = {f.at:.2f} s: "
                           f"{f.fault.value}: {f.detail}")
    forces = np.array(readings).reshape(-1, 6)[:, :2] - loop.sensor.bias[:2]
    return forces, np.array(accs).reshape(-1, 3)


# A slowed person's trial (a tuning lap, an evaluation path) is walked on in
# these steps until it is done, at most as long as the slowest pace takes.
TRIAL_STEP_S = 0.25
PATH_STEP_S = 0.5


def _walk_for(loop: ClosedLoop, path_s: float, step_s: float, limit_s: float, sink=None) -> list:
    """Run ``path_s``, then on in ``step_s`` until the person has walked
    ``path_s`` of the path's time from here, or ``limit_s`` have passed:
    the same as ``_run`` for ``path_s`` at the path's pace. The parts run."""
    start_t, end = loop.t, loop.person.path_time + path_s
    parts = [_run(loop, path_s, sink)]
    while loop.person.path_time < end - 1e-9 and loop.t - start_t < limit_s:
        parts.append(_run(loop, step_s, sink))
    return parts


def _joined(parts: list) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([f for f, _a in parts]), np.concatenate([a for _f, a in parts])


def walk_path(loop: ClosedLoop, sink=None, after_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Walk the loop's whole path, however slow the person's pace, and
    ``after_s`` more; the same as ``_run`` for the path's duration when the
    pace is the path's. At most as long as the slowest pace takes."""
    duration = loop.path.duration
    parts = _walk_for(loop, duration, PATH_STEP_S, duration / MIN_PACE + 10.0, sink)
    return _joined(parts + [_run(loop, after_s, sink)])


def path_metrics(loop: ClosedLoop) -> dict:
    """E_L, E_A, J_mean of the loop's whole path walked (``walk_path``), from
    its wrench (true bias removed) and odometry samples."""
    from wander.evaluation import metrics

    bias = loop.sensor.bias
    wrench, odom = [], []

    def sink(w, od):
        wrench.append((w.stamp - loop.epoch, w.force.x - bias[0], w.force.y - bias[1], w.torque.z - bias[5]))
        if od is not None:
            odom.append((od.stamp - loop.epoch, od.x, od.y, od.yaw, od.ax, od.ay))

    walk_path(loop, sink)
    w, o = np.array(wrench), np.array(odom)
    r = metrics.compute(w[:, 0], w[:, 1:3], w[:, 3], o[:, 0], o[:, 1:4], o[:, 4:6])
    return {"E_L": r.E_L, "E_A": r.E_A, "J_mean": r.J_mean}


class TrialWalk:
    """The tuning walk: the person walks the tuning path continuously while
    sets are switched on the fly; each trial is measured after settling."""

    def __init__(self, subject: int, cfg: StudyConfig, base: WanderConfig, mass: float | None = None,
                 lap: bool = True):
        """Table II's subject, or (``mass``) a person of that mass whose seed
        is ``subject``. ``lap``: a trial is one lap of the path's time, however
        slowly the person walks it (the study's); False: ``trial_s`` of the
        clock, the window the live subject of ``make run`` measures, which
        covers less than a lap of a slowed walk and a different part of it
        each time."""
        mass = TABLE_II[subject][1] if mass is None else mass
        self.cfg = cfg
        self.lap = lap
        self.loop = ClosedLoop(_loop_config(base, mass, cfg.tuning_path, cfg.rate_hz, subject, cfg.calibrated))
        _run(self.loop, self.loop.path.intro_duration)

    def trial(self, point) -> tuple[float, float]:
        """(effort, jerk) of a trial of ``point`` = (M, D), after ``settle_s``:
        with ``lap``, ``trial_s`` of the path's time, one lap of the tuning
        walk, however slowly the person walks it, so that A and B are judged
        on the same walk; without, ``trial_s`` of the clock."""
        self.loop.set_params(*point)
        _run(self.loop, self.cfg.settle_s)
        if self.lap:
            f, a = _joined(_walk_for(self.loop, self.cfg.trial_s, TRIAL_STEP_S, self.cfg.trial_s / MIN_PACE))
        else:
            f, a = _run(self.loop, self.cfg.trial_s)
        return trial_measurements(f, a[:, 0], a[:, 1:])


def grid_points(n: int) -> list[tuple[float, float]]:
    return [(float(m), float(d)) for m in np.linspace(*MD_BOX[0], n) for d in np.linspace(*MD_BOX[1], n)]


def measure_surface(subject: int, cfg: StudyConfig, base: WanderConfig) -> MeasuredSurface:
    """Effort and jerk of a subject's trials on a grid x grid of the box,
    walked as the tuning walks (one continuous walk, sets switched)."""
    walk = TrialWalk(subject, cfg, base)
    values = np.array([walk.trial(p) for p in grid_points(cfg.grid)]).reshape(cfg.grid, cfg.grid, 2)
    return MeasuredSurface(np.linspace(*MD_BOX[0], cfg.grid), np.linspace(*MD_BOX[1], cfg.grid),
                           values[..., 0], values[..., 1])


def hidden_preference(subject: int, cfg: StudyConfig, surface: MeasuredSurface | None,
                      error_rate: float | None = None, seed: int | None = None):
    seed = cfg.seed * 1000 + subject if seed is None else seed
    if cfg.preferences == "model":
        _h, mass, *_ = TABLE_II[subject]
        return ComfortModel(mass, seed=seed)
    _h, _w, m, d = TABLE_II[subject]
    return ReplayPreference((m, d), surface, cfg.error_rate if error_rate is None else error_rate, seed=seed)


def tune(subject: int, cfg: StudyConfig, base: WanderConfig, model, mass: float | None = None,
         lap: bool = True) -> dict:
    walk = TrialWalk(subject, cfg, base, mass=mass, lap=lap)
    opt = PreferenceOptimizer(MD_BOX, max_evals=cfg.comparisons + 1, seed=cfg.seed * 1000 + subject)
    opt.ask()
    log = []

    def trial(point) -> float:
        return model.cost(*walk.trial(point), *point)

    while opt.remaining:
        b = opt.ask()
        a = opt.best
        cost_a, cost_b = trial(a), trial(b)
        pi = model.compare(cost_b, cost_a)
        opt.tell(pi)
        log.append({"a": a.tolist(), "b": b.tolist(), "cost_a": cost_a, "cost_b": cost_b, "pi": pi})
    return {"best": opt.best.tolist(), "comparisons": log, "m_pref": model.m_pref, "d_pref": model.d_pref}


def tune_on_surface(model: ReplayPreference, comparisons: int, seed: int) -> list[float]:
    """PBO against the replayed preference with the measured terms read off
    the grid of trials (no closed loop): the robustness sweep's tuning."""
    opt = PreferenceOptimizer(MD_BOX, max_evals=comparisons + 1, seed=seed)
    opt.ask()
    while opt.remaining:
        b = opt.ask()
        a = opt.best
        opt.tell(model.compare(float(model.surface_cost(*b)), float(model.surface_cost(*a))))
    return opt.best.tolist()


def robustness(subject: int, cfg: StudyConfig, surface: MeasuredSurface) -> list[dict]:
    out = []
    for rate in cfg.robustness_rates:
        for rep in range(cfg.robustness_repeats):
            seed = (cfg.seed * 1000 + subject) * 100 + rep
            model = hidden_preference(subject, cfg, surface, error_rate=rate, seed=seed)
            best = tune_on_surface(model, cfg.comparisons, seed)
            out.append({"error_rate": rate, "repeat": rep, "best": best,
                        "error_box": box_distance(best, model.target), "wrong": model.wrong_answers,
                        "close_calls": model.close_calls})
    return out


def tlx(model: ComfortModel, effort: float, jerk: float, lag_m: float, m: float, d: float,
        rng: np.random.Generator) -> dict[str, int]:
    """NASA-TLX subscales (0-100, higher = more workload; performance: higher = worse)."""
    def score(x, ref):
        return 100.0 * x / (x + ref)

    personal = ((m - model.m_pref) / 30.0) ** 2 + ((d - model.d_pref) / 60.0) ** 2
    raw = {
        "mental": score(jerk, J_REF) * 0.6 + score(personal, 0.5) * 0.4,
        "physical": score(effort, E_REF),
        "temporal": score(lag_m, 0.15),
        "performance": score(lag_m, 0.25),
        "effort": 0.5 * score(effort, E_REF) + 0.5 * score(personal, 0.5),
        "frustration": score(personal + jerk / J_REF, 1.0),
    }
    return {k: int(np.clip(round(v + rng.normal(0.0, 4.0)), 0, 100)) for k, v in raw.items()}


def evaluate(subject: int, pbo: list[float], cfg: StudyConfig, base: WanderConfig, folder: Path, model) -> dict:
    h, mass, *_ = TABLE_II[subject]
    rng = np.random.default_rng(cfg.seed * 7919 + subject)
    order = ORDERS[(subject - 1) % len(ORDERS)]
    keys = Keys(base.robot_id)
    wrench_key, odom_key = keys.wrench, keys.odom  # read once: a key is built at each read
    log = McapLog(folder, f"subject-{subject:02d}-evaluation", keys.prefix,
                  {"robot_id": base.robot_id, "subject": f"S{subject:02d}", "height_cm": h, "weight_kg": mass,
                   "order": ",".join(order), "pbo": json.dumps(pbo), "simulated": "true"})
    offset = 0.0
    out = {"order": list(order), "tlx": {}, "params": {}}
    for cond in order:
        m, d = pbo if cond == "PBO" else CONDITIONS[cond]
        shift = offset  # conditions follow each other on one time line in the file
        loop = ClosedLoop(_loop_config(base, mass, cfg.evaluation_path, cfg.rate_hz, trial_seed(subject, cond),
                                       cfg.calibrated),
                          epoch=EPOCH + shift)
        loop.set_params(m, d)
        lags = []

        def sink(w, odom, loop=loop, lags=lags):
            at = int(w.stamp * 1e9)
            log.write(wrench_key, w.to_bytes(), at, at)
            if odom is not None:
                at = int(odom.stamp * 1e9)
                log.write(odom_key, odom.to_bytes(), at, at)
                (px, py, _), (bx, by, _) = loop.path.pose3(loop.t), loop.base.pose3
                lags.append(math.hypot(px - bx, py - by))

        # events logged on the simulated clock: the same seed writes the same file
        start = EPOCH + shift + 0.0005
        log.event("condition_start", {"condition": cond, "M": m, "D": d}, start, int(start * 1e9))
        f, a = walk_path(loop, sink)
        stop = EPOCH + loop.t + shift
        log.event("condition_stop", {"condition": cond}, stop, int(stop * 1e9))
        offset += loop.t + 5.0
        effort, jerk = trial_measurements(f, a[:, 0], a[:, 1:])
        out["tlx"][cond] = tlx(model, effort, jerk, float(np.mean(lags)), m, d, rng)
        out["params"][cond] = [m, d]
    log.close()
    out["recording"] = str(log.files[0])
    out["metrics"] = {r["condition"]: r for r in file_metrics(log.files[0], by_condition=True)}
    return out


def tune_subject(args) -> dict:
    """A subject's tuning: the measured grid (table2), the hidden preference's
    check, PBO's answers and result; what ``evaluate_subject`` goes on from."""
    subject, cfg, base_json = args
    base = WanderConfig.model_validate_json(base_json)
    settled()
    t0, cpu0 = time.perf_counter(), time.process_time()
    h, mass, paper_m, paper_d = TABLE_II[subject]
    out = {"subject": subject, "height_cm": h, "weight_kg": mass, "paper_pbo": [paper_m, paper_d],
           "preferences": cfg.preferences}
    surface = measure_surface(subject, cfg, base) if cfg.preferences == "table2" else None
    model = hidden_preference(subject, cfg, surface)
    if surface is not None:
        out["surface"] = surface.as_dict()
        out["replay_check"] = model.check()
    out["tuning"] = tune(subject, cfg, base, model)
    if surface is not None:
        out["recovery_error_box"] = box_distance(out["tuning"]["best"], (paper_m, paper_d))
        out["answers"] = {"wrong": model.wrong_answers, "close_calls": model.close_calls}
        if cfg.robustness_repeats > 0:
            out["robustness"] = robustness(subject, cfg, surface)
    out["seconds"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - cpu0  # what an idle core would take
    return out


def evaluate_subject(args) -> dict:
    """A tuned subject's evaluation (LT1, LT2 and its PBO set, recorded), added to ``tune_subject``'s result."""
    out, cfg, base_json = args
    base = WanderConfig.model_validate_json(base_json)
    settled()
    t0, cpu0 = time.perf_counter(), time.process_time()
    subject = out["subject"]
    s = out.get("surface")
    surface = None if s is None else MeasuredSurface(s["M"], s["D"], s["effort_n"], s["jerk"])
    model = hidden_preference(subject, cfg, surface)  # the same person (its preferred set) as in the tuning
    out = dict(out, evaluation=evaluate(subject, out["tuning"]["best"], cfg, base, Path(cfg.out_dir) / "recordings",
                                        model))
    out["seconds"] += time.perf_counter() - t0
    out["cpu_s"] += time.process_time() - cpu0
    return out


def run_subject(args) -> dict:
    """One subject's tuning and evaluation, in this process."""
    subject, cfg, base_json = args
    return evaluate_subject((tune_subject((subject, cfg, base_json)), cfg, base_json))


def _robustness_job(args) -> list[dict]:
    subject, cfg, surface = args
    return robustness(subject, cfg, MeasuredSurface(surface["M"], surface["D"], surface["effort_n"], surface["jerk"]))


def add_robustness(out_dir: str, repeats: int, workers: int = 2) -> dict:
    """The robustness sweep for a finished table2 study in ``out_dir``, from
    the measured grids its study.json holds (no closed loop again); the
    report is written anew. The same as running the study with
    ``robustness_repeats = repeats``: every seed is the same."""
    from wander.evaluation.report import write_report

    out = Path(out_dir)
    study = json.loads((out / "study.json").read_text())
    if study["config"].get("preferences") != "table2":
        raise ValueError("the robustness sweep needs a table2 study")
    cfg_fields = {k: v for k, v in study["config"].items() if k in StudyConfig.__dataclass_fields__}
    cfg = StudyConfig(**cfg_fields | {"subjects": tuple(study["config"]["subjects"]), "robustness_repeats": repeats,
                                      "robustness_rates": tuple(study["config"]["robustness_rates"])})
    t0 = time.perf_counter()
    jobs = [(s["subject"], cfg, s["surface"]) for s in study["subjects"]]
    with worker_pool(workers) as pool:
        for s, rob in zip(study["subjects"], pool.map(_robustness_job, jobs)):
            s["robustness"] = rob
    study["config"]["robustness_repeats"] = repeats
    study.pop("report", None)
    wall, cpu = study.pop("wall_s", 0.0), study.pop("cpu_s", 0.0)
    study["report"] = str(write_report(study, out))
    study["wall_s"], study["cpu_s"] = wall, cpu
    study["robustness_wall_s"] = time.perf_counter() - t0
    (out / "study.json").write_text(json.dumps(portable(study, out), indent=1, default=float))
    return study


def run_study(cfg: StudyConfig, base: WanderConfig | None = None, progress: bool = True) -> dict:
    from wander.evaluation.report import write_report

    if cfg.preferences not in PREFERENCES:
        raise ValueError(f"preferences must be one of {PREFERENCES}, not {cfg.preferences!r}")
    base = base or load_config(env={})
    # one absolute folder for the workers and the report (the recordings' paths
    # are made relative to it in study.json: ``portable``)
    cfg = replace(cfg, out_dir=str(Path(cfg.out_dir).resolve()))
    out = Path(cfg.out_dir)
    (out / "recordings").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    base_json = base.model_dump_json()
    n, tuned, done = len(cfg.subjects), 0, {}
    # Two jobs a subject, its evaluation queued when its tuning ends: the
    # last jobs left are short ones, so neither worker idles long at the end.
    with worker_pool(cfg.workers) as pool:
        pending = {pool.submit(tune_subject, (s, cfg, base_json)): "tune" for s in cfg.subjects}
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    r = f.result()
                    if pending.pop(f) == "tune":
                        tuned += 1
                        pending[pool.submit(evaluate_subject, (r, cfg, base_json))] = "evaluate"
                    else:
                        done[r["subject"]] = r
                if progress:
                    bar = "#" * int(30 * (tuned + len(done)) / (2 * n))
                    print(f"\r[{bar:<30}] {tuned}/{n} tuned, {len(done)}/{n} evaluated "
                          f"({time.perf_counter() - t0:5.1f} s)", end="", file=sys.stderr, flush=True)
        except BaseException:
            for f in pending:  # a failed subject (or Ctrl-C) ends the study now, not after every queued job
                f.cancel()
            raise
    results = [done[s] for s in cfg.subjects]
    if progress:
        print(file=sys.stderr)
    study = {"config": cfg.__dict__ | {"subjects": list(cfg.subjects), "robustness_rates": list(cfg.robustness_rates)},
             "subjects": results}
    study["report"] = str(write_report(study, out))
    # run times vary from run to run: kept out of the report (which the same
    # seed reproduces byte for byte) and in study.json and on the console
    study["wall_s"] = time.perf_counter() - t0
    study["cpu_s"] = sum(r["cpu_s"] for r in results)
    (out / "study.json").write_text(json.dumps(portable(study, out), indent=1, default=float))
    return study


PATH_KEYS = ("recording", "file", "report")


def portable(study: dict, out: Path) -> dict:
    """study.json as it is kept and shared: every path relative to its own
    folder (``out``), none of the machine that ran it."""
    root = Path(out).resolve()

    def rel(v: str) -> str:
        p = Path(v)
        try:
            return str(p.resolve().relative_to(root)) if p.is_absolute() or p.exists() else v
        except ValueError:
            return v

    def walk(v, key=None):
        if isinstance(v, dict):
            return {k: walk(x, k) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x, key) for x in v]
        return rel(v) if key in PATH_KEYS and isinstance(v, str) else v

    doc = walk(study)
    doc["config"] = dict(doc["config"], out_dir=".")
    return doc
