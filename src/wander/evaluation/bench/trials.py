"""How much a tuning trial tells about (M, D): ``wander bench trials``.

For each walking path and each corner and the centre of the (M, D) box, the
in-process closed loop (the services' own cores) walks the path with that set
and measures what the person and the preference session see: the mean planar
push, the paper's J_mean, and the share of 1 kHz samples at which the
controller's command sits at a speed or acceleration limit. A path that drives
the command into a limit makes every set feel alike: the limit, not the
admittance law, sets the motion (eq. 4: F = M a + eta D v). On a path inside
the limits the push follows D on steady segments and M on starts and stops.
"""

from __future__ import annotations

import numpy as np

from wander.config import WanderConfig, load_config
from wander.evaluation.calibration import calibrate
from wander.evaluation.closed_loop import ClosedLoop
from wander.evaluation.metrics import mean_jerk
from wander.params import MD_BOX

PATHS = ("tuning", "evaluation")
SECONDS = 30.0
# A command within this share of a limit counts as at the limit.
AT_LIMIT = 0.999
# Issue 33's check of eq. 4 on the tuning walk: at this M the push per walking
# speed at the box's highest D is at least twice that at its lowest.
RATIO_AT_M = 50.0


def box_sets() -> list[tuple[str, float, float]]:
    (m0, m1), (d0, d1) = MD_BOX
    mc, dc = 0.5 * (m0 + m1), 0.5 * (d0 + d1)
    return [("corner", m0, d0), ("corner", m0, d1), ("corner", m1, d0), ("corner", m1, d1), ("centre", mc, dc),
            ("D low", RATIO_AT_M, d0), ("D high", RATIO_AT_M, d1)]


def at_limits(cmd: np.ndarray, dt: float, limits) -> np.ndarray:
    """Per sample: the command at its planar speed, yaw rate, planar
    acceleration or yaw acceleration limit (``wander.motion`` clips to these)."""
    speed = np.hypot(cmd[:, 0], cmd[:, 1])
    step = np.diff(cmd, axis=0, prepend=cmd[:1]) / dt
    acc, alpha = np.hypot(step[:, 0], step[:, 1]), np.abs(step[:, 2])
    return ((speed >= AT_LIMIT * limits.v_xy_max) | (np.abs(cmd[:, 2]) >= AT_LIMIT * limits.w_max)
            | (acc >= AT_LIMIT * limits.a_xy_max) | (alpha >= AT_LIMIT * limits.alpha_max))


def trial(cfg: WanderConfig, path: str, m: float, d: float, seconds: float = SECONDS) -> dict:
    """One set walked on ``path`` for ``seconds`` after its intro (the tare)."""
    c = cfg.model_copy(deep=True)
    c.sensor_bridge.person.path = path
    c.sensor_bridge.person.loop = True
    loop = ClosedLoop(c)
    loop.run(loop.path.intro_duration + 0.5)  # the opening pause: the controller tares
    loop.set_params(m, d)
    tr = loop.run(seconds)
    bias = loop.sensor.bias
    force = tr["wrench"][:, :2] - bias[:2]
    odom = slice(None, None, loop.odom_every)
    cmd = tr["cmd"]
    limited = at_limits(cmd, loop.dt, c.admittance.limits)
    return {
        "path": path, "M": m, "D": d,
        "push_n": float(np.mean(np.hypot(force[:, 0], force[:, 1]))),
        "jerk": mean_jerk(tr["t"][odom], tr["acc"][odom, :2]) or 0.0,
        "at_limit": float(np.mean(limited)),
        "speed_max": float(np.max(np.hypot(cmd[:, 0], cmd[:, 1]))),
        "speed_mean": float(np.mean(np.hypot(tr["vel"][:, 0], tr["vel"][:, 1]))),
    }


def bench_trials(cfg: WanderConfig | None = None, paths=PATHS, seconds: float = SECONDS, calibrated: bool = False,
                 progress=None) -> list[dict]:
    """Every path by every set of ``box_sets()``; ``calibrated``: the sensor's
    noise averaged to the loop's rate as the study has it
    (``wander.evaluation.calibration``), else the live stack's 1 kHz noise per
    sample. The person and base are the live stack's either way."""
    cfg = (cfg or load_config(env={})).model_copy(deep=True)
    if calibrated:
        calibrate(cfg, cfg.sensor_bridge.rate_hz)
    rows = []
    for path in paths:
        for where, m, d in box_sets():
            row = {"set": where, **trial(cfg, path, m, d, seconds)}
            rows.append(row)
            if progress:
                progress(row)
    return rows


def checks(rows: list[dict]) -> list[str]:
    """What issue 33 asks of the tuning path, said where it fails (empty: all hold)."""
    out = []
    tuning = [r for r in rows if r["path"] == "tuning"]
    for r in tuning:
        if r["at_limit"] >= 0.01:
            out.append(f"tuning, M = {r['M']:g}, D = {r['D']:g}: {100 * r['at_limit']:.1f} % of samples at a limit")
    (m0, m1), (d0, d1) = MD_BOX
    mc = RATIO_AT_M
    low = next((r for r in tuning if r["M"] == mc and r["D"] == d0), None)
    high = next((r for r in tuning if r["M"] == mc and r["D"] == d1), None)
    if low and high and push_per_speed(high) < 2.0 * push_per_speed(low):
        out.append(f"tuning, M = {mc:g}: push per walking speed at D = {d1:g} is {push_per_speed(high):.1f} N s/m, "
                   f"under twice the {push_per_speed(low):.1f} N s/m at D = {d0:g}")
    return out


def push_per_speed(row: dict) -> float:
    """The mean push over the mean walking speed [N s/m]: on steady
    stretches eq. 4's eta D. The person feels a higher D as more push, or,
    past the comfortable push, as a slower walk (``comfortable_push_n``):
    this counts both."""
    return row["push_n"] / max(row["speed_mean"], 1e-6)


def table(rows: list[dict]) -> str:
    lines = ["| path | set | M [kg] | D [N s/m] | mean push [N] | mean speed [m/s] | push per speed [N s/m] | "
             "J_mean [m/s^3] | at a limit | peak speed [m/s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['path']} | {r['set']} | {r['M']:g} | {r['D']:g} | {r['push_n']:.1f} | "
                     f"{r['speed_mean']:.2f} | {push_per_speed(r):.1f} | {r['jerk']:.2f} | "
                     f"{100 * r['at_limit']:.2f} % | {r['speed_max']:.2f} |")
    return "\n".join(lines)
