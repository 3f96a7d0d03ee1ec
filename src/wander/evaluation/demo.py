"""Does ``make run``'s simulated subject find its own optimum? (issue 33)

``make run`` tunes a simulated person (the sensor bridge's default person,
70 kg, and the comfort model of ``subject/comfort.py`` with the same seed)
walking the tuning path. This measures the same session in-process, as the
study does (``wander.evaluation.study``: the services' cores on a simulated
clock at the study's rate), for several subject seeds:

1. the subject's hidden cost over the box: its effort and jerk measured on a
   grid of trials walked as the tuning walks (``MeasuredSurface``, cubic
   between the nodes) plus its personal term; the hidden optimum is that
   cost's minimum on a fine grid;
2. a session of H_max comparisons answered by the subject from the trials it
   walks, each judged on ``trial_s`` of the clock after ``settle_s`` (the live
   subject's window: a slowed walk covers less than a lap in it, and a
   different part of the lap each time);
3. the distance of the session's result from the hidden optimum, in box
   units (each axis over its range, ``box_distance``).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

from wander.config import WanderConfig, load_config
from wander.evaluation.study import MeasuredSurface, StudyConfig, TrialWalk, grid_points, tune
from wander.evaluation.subject.comfort import W_PERSONAL, ComfortModel
from wander.evaluation.subject.replay import box_distance
from wander.evaluation.trial_windows import DEFAULT_WINDOWS, WINDOWS
from wander.params import MD_BOX

FINE = 121  # points per axis of the grid the hidden optimum is searched on


def recovery(seed: int, grid: int = 6, mass: float | None = None, base_json: str | None = None,
             windows: str = DEFAULT_WINDOWS) -> dict:
    """One subject seed; ``windows``: what the session's trials are judged on
    (``trial_windows.WINDOWS``)."""
    if windows not in WINDOWS:
        raise ValueError(f"windows must be one of {', '.join(WINDOWS)}, not {windows!r}")
    base = WanderConfig.model_validate_json(base_json) if base_json else load_config(env={})
    mass = base.sensor_bridge.person.mass_kg if mass is None else mass
    # The live stack's person and sensor (make run's), not the study's calibrated ones.
    cfg = StudyConfig(grid=grid, calibrated=False, seed=0)
    walk = TrialWalk(seed, cfg, base, mass=mass)
    values = np.array([walk.trial(p) for p in grid_points(grid)]).reshape(grid, grid, 2)
    surface = MeasuredSurface(np.linspace(*MD_BOX[0], grid), np.linspace(*MD_BOX[1], grid),
                              values[..., 0], values[..., 1])
    subject = ComfortModel(mass, seed=seed)  # the simulated subject node's model: ComfortModel(mass, person seed)
    mm, dd = np.meshgrid(np.linspace(*MD_BOX[0], FINE), np.linspace(*MD_BOX[1], FINE), indexing="ij")
    cost = surface.terms(mm, dd) + W_PERSONAL * subject.personal(mm, dd)  # ComfortModel.cost, off the surface
    k = np.unravel_index(int(np.argmin(cost)), cost.shape)
    optimum = [float(mm[k]), float(dd[k])]
    # The session, with its own walk, answered by this subject on the windows
    # asked for (the hidden cost above is each set's over a whole lap).
    session = tune(seed, cfg, base, subject, mass=mass, lap=windows == "lap")
    return {"seed": seed, "mass_kg": mass, "optimum": optimum, "best": session["best"],
            "error_box": box_distance(session["best"], optimum), "m_pref": subject.m_pref, "d_pref": subject.d_pref,
            "surface": {"effort_n": values[..., 0].tolist(), "jerk": values[..., 1].tolist()}}


def bench_demo(seeds=range(10), grid: int = 6, workers: int = 2, progress=None, windows: str = DEFAULT_WINDOWS) -> dict:
    base_json = load_config(env={}).model_dump_json()
    rows = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for row in pool.map(recovery, list(seeds), [grid] * len(seeds), [None] * len(seeds),
                            [base_json] * len(seeds), [windows] * len(seeds)):
            rows.append(row)
            if progress:
                progress(row)
    errors = [r["error_box"] for r in rows]
    return {"windows": windows, "rows": rows, "median": float(np.median(errors)), "worst": float(np.max(errors)),
            "mean": float(np.mean(errors))}
