"""The person's intent in scalar arithmetic (WalkingPath.pose3 / intent3)
gives the very floats of the numpy arithmetic it replaced: each built-in
path's pose, velocity and acceleration by central differences, and a
figure-8's heading by numpy's interpolation rule, NaN and the ends included."""

import math

import numpy as np
import pytest

from wander.sensor_bridge.paths import (FD_STEP_S, WalkingPath, _Figure8, _Move, _Pause, builtin_paths,
                                       load_path_spec, min_jerk, ramped)


def _numpy_segment_pose(seg, tau: float) -> np.ndarray:
    """A segment's pose as the numpy code before the speed-up computed it (commit d5e78af)."""
    start = np.array(seg._start)
    if isinstance(seg, _Pause):
        return start.copy()
    if isinstance(seg, _Move):
        phase = min_jerk(tau) if seg.ramp_frac is None else ramped(tau, seg.ramp_frac)
        return start + phase * np.array(seg._delta)
    u = 2.0 * math.pi * (min_jerk(tau) if seg.ramp_frac is None else ramped(tau, seg.ramp_frac))
    lx, ly = seg.a * math.sin(u), seg.b * math.sin(u) * math.cos(u)
    (r00, r01), (r10, r11) = seg._turn
    x0, y0, yaw0 = start
    yaw = yaw0 + (float(np.interp(u, seg._u, seg._heading)) if seg.tangent else 0.0)
    return np.array([x0 + (r00 * lx + r01 * ly), y0 + (r10 * lx + r11 * ly), yaw])


def _numpy_pose(path: WalkingPath, t: float) -> np.ndarray:
    """WalkingPath.pose before the speed-up (commit d5e78af), on arrays."""
    if t < 0:
        t = 0.0
    if t < path.intro_duration:
        for seg in path._intro:
            if t <= seg.duration:
                return _numpy_segment_pose(seg, t / seg.duration if seg.duration > 0 else 1.0)
            t -= seg.duration
    t = max(t - path.intro_duration, 0.0)
    offset = None
    if path.loop:
        laps, t = divmod(t, path.period)
        if laps and path._lap_delta is not None:
            offset = laps * np.array(path._lap_delta)
    for seg in path._segments:
        if t <= seg.duration:
            p = _numpy_segment_pose(seg, t / seg.duration if seg.duration > 0 else 1.0)
            return p if offset is None else p + offset
        t -= seg.duration
    end = _numpy_segment_pose(path._segments[-1], 1.0)
    return end if offset is None else end + offset


def _numpy_intent(path: WalkingPath, t: float):
    """The arithmetic before the speed-up: arrays, central differences."""
    h = FD_STEP_S
    p0, pm, pp = _numpy_pose(path, t), _numpy_pose(path, t - h), _numpy_pose(path, t + h)
    return p0, (pp - pm) / (2 * h), (pp - 2 * p0 + pm) / (h * h)


@pytest.mark.parametrize("name", builtin_paths())
@pytest.mark.parametrize("loop", [False, True])
def test_the_scalar_intent_is_the_numpy_intent(name, loop):
    path = WalkingPath(load_path_spec(name), loop=loop)
    for t in np.linspace(-1.0, 2.5 * path.duration, 4001):
        scalar = path.intent3(float(t))
        for got, want in zip(scalar, _numpy_intent(path, float(t))):
            assert np.array_equal(np.array(got), want), (name, t)
        assert np.array_equal(path.pose(float(t)), np.array(scalar[0]))


def test_a_figure8_heading_is_numpys_interpolation():
    f = _Figure8(np.array([0.0, 0.0, 0.3]), 30.0, 3.0, 1.2, True, 4.0)
    rng = np.random.default_rng(0)
    points = [*rng.uniform(-0.5, 2 * math.pi + 0.5, 20000), *f._u_list[::97], 0.0, 2 * math.pi]
    for u in points:
        assert f._heading_at(float(u)) == float(np.interp(u, f._u, f._heading)), u
    assert math.isnan(f._heading_at(math.nan)) and math.isnan(float(np.interp(math.nan, f._u, f._heading)))
