"""Metrics against closed forms, and from a recording."""

import math
import time

import numpy as np
import pytest

from wander.bus import messages as m
from wander.bus.contract import Keys
from wander.evaluation.metrics import bias_from_rest, compute, jerk_magnitudes
from wander.recorder.mcap_log import McapLog
from wander.evaluation.recordings import file_metrics


def test_constant_force_along_a_straight_line():
    t = np.linspace(0, 4, 4001)
    x = 0.5 * t
    pose = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    f = np.column_stack([np.full_like(t, 12.0), np.full_like(t, 16.0)])  # |F| = 20 N
    r = compute(t, f, np.zeros_like(t), t, pose, np.zeros((len(t), 2)))
    assert r.E_L == pytest.approx(20.0, rel=1e-9) and r.distance_m == pytest.approx(2.0)
    assert r.E_A is None and r.J_mean == pytest.approx(0.0)


def test_pauses_add_nothing():
    t = np.linspace(0, 4, 401)
    x = np.where(t < 2, 0.0, t - 2)  # still for 2 s (pushing hard), then moves
    f = np.column_stack([np.where(t < 2, 100.0, 10.0), np.zeros_like(t)])
    r = compute(t, f, np.zeros_like(t), t, np.column_stack([x, 0 * t, 0 * t]), np.zeros((len(t), 2)))
    assert r.E_L == pytest.approx(10.0, rel=1e-2)


def test_polynomial_trajectory_has_its_analytic_jerk():
    t = np.linspace(0, 2, 2001)
    # q = t^4 / 12 in x, t^3 in y: a = (t^2, 6 t), J = (2 t, 6)
    acc = np.column_stack([t**2, 6 * t])
    j = jerk_magnitudes(t, acc)
    mid = 0.5 * (t[1:] + t[:-1])
    assert np.allclose(j, np.hypot(2 * mid, 6.0), rtol=1e-6)
    pose = np.column_stack([t**4 / 12, t**3, 0 * t])
    r = compute(t, np.zeros((len(t), 2)), 0 * t, t, pose, acc)
    assert r.J_mean == pytest.approx(np.mean(np.hypot(2 * mid, 6.0)), rel=1e-9)


def test_the_jerk_takes_repeated_and_out_of_order_stamps():
    """``wander metrics`` of a recording with two publishers of the odometry
    (each stamp twice), a replayed stretch (stamps going back) or stamps in
    reverse: with ``--jerk-filter-hz`` the filter's rate came from a median
    step of 0 (ZeroDivisionError) or below 0 (ValueError), and without it
    the jerk was differenced across stamps that go back. Each stamp now
    counts once, its first sample, in stamp order."""
    t = np.linspace(0, 2, 401)
    acc = np.column_stack([t**2, 6 * t])  # J = (2 t, 6)
    for hz in (None, 10.0):
        clean = jerk_magnitudes(t, acc, hz)
        assert len(clean) == 400
        twice = np.repeat(t, 2), np.repeat(acc, 2, axis=0) + np.tile([[0.0, 0.0], [9.0, 9.0]], (401, 1))
        assert np.allclose(jerk_magnitudes(*twice, hz), clean)  # the second of each stamp (off by 9) is dropped
        replayed = np.r_[t, t[200:]], np.r_[acc, acc[200:]]
        assert np.allclose(jerk_magnitudes(*replayed, hz), clean)
        assert np.allclose(jerk_magnitudes(t[::-1], acc[::-1], hz), clean)


def test_the_energy_takes_repeated_and_out_of_order_stamps():
    t = np.linspace(0, 10, 1001)
    f = np.column_stack([np.full_like(t, 10.0), np.zeros_like(t)])
    pose, acc = np.column_stack([0.1 * t, 0 * t, 0 * t]), np.zeros((len(t), 2))
    clean = compute(t, f, 0 * t, t, pose, acc)
    shuffled = np.random.default_rng(0).permutation(len(t))
    again = compute(t[shuffled], f[shuffled], 0 * t, np.r_[t, t[:300]], np.r_[pose, pose[:300] + 5.0], np.r_[acc, acc[:300]])
    assert again.E_L == pytest.approx(clean.E_L) and again.distance_m == pytest.approx(clean.distance_m)


def test_pure_rotation():
    t = np.linspace(0, 4, 801)
    yaw = np.unwrap(np.mod(0.9 * t + math.pi, 2 * math.pi) - math.pi)  # wraps through +-pi on the way
    r = compute(t, np.zeros((len(t), 2)), np.full_like(t, -3.0), t,
                np.column_stack([0 * t, 0 * t, np.mod(yaw + math.pi, 2 * math.pi) - math.pi]), np.zeros((len(t), 2)))
    assert r.E_A == pytest.approx(3.0, rel=1e-9) and r.angle_rad == pytest.approx(3.6, rel=1e-6)
    assert r.E_L is None


def test_bias_is_the_mean_at_rest_before_motion():
    t = np.linspace(0, 3, 301)
    w = np.zeros((301, 6))
    w[:, 0] = np.where(t < 1.5, 2.0, 30.0)
    speed = np.where(t < 1.5, 0.0, 0.4)
    assert bias_from_rest(t, w, t, speed)[0] == pytest.approx(2.0)


def test_metrics_from_a_recording_by_condition(tmp_path):
    k = Keys("r1")
    log = McapLog(tmp_path, "rec", k.prefix, {"condition": "x"})
    t0 = 1.7e9
    seq = 0
    for cond, force in (("LT1", 20.0), ("PBO", 8.0)):
        log.event("condition_start", {"condition": cond}, t0 + 0.001)
        for i in range(1, 2001):
            t = t0 + i * 1e-3
            seq += 1
            log.write(k.wrench, m.Wrench(stamp=t, seq=seq, force=m.Vector3(x=force + 1.5, y=-1.0),
                                         torque=m.Vector3()).to_bytes(), time.time_ns())
            if i % 5 == 0:
                x = 0.25 * (t - t0)
                log.write(k.odom, m.Odometry(stamp=t, seq=seq, x=x, y=0, yaw=0, vx=0.25, vy=0, wz=0).to_bytes(),
                          time.time_ns())
        log.event("condition_stop", {"condition": cond}, t0 + 2.0)
        t0 += 10.0
    log.close()
    # no rest at the start: the bias is not known, so it is not removed
    rows = {r["condition"]: r for r in file_metrics(log.files[0], by_condition=True)}
    assert rows["LT1"]["E_L"] == pytest.approx(math.hypot(21.5, -1.0), rel=1e-3)
    assert rows["PBO"]["E_L"] == pytest.approx(math.hypot(9.5, -1.0), rel=1e-3)
    assert rows["LT1"]["distance_m"] == pytest.approx(0.5, rel=1e-2)
