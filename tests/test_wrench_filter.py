"""Tare, sensor-to-base transform, low-pass, dead band."""

import math

import numpy as np

from wander.config.admittance import AdmittanceConfig, SensorMount
from wander.admittance.wrench_filter import DeadBand, LowPass, SensorToBase, Tare, WrenchFilter


def test_transform_rotates_and_adds_the_lever_arm_moment():
    # Sensor turned 90 deg about z, mounted 0.3 m behind the base origin.
    tf = SensorToBase(SensorMount(rpy_deg=(0, 0, 90), lever_arm_m=(-0.3, 0.0, 0.0)))
    f_b, tau_b = tf(np.array([10.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    assert np.allclose(f_b, [0.0, 10.0, 0.0], atol=1e-12)
    # tau_z = 1 + (r x F)_z = 1 + (-0.3 * 10 - 0 * 0) = -2
    assert math.isclose(tau_b[2], -2.0, abs_tol=1e-12)


def test_tare_returns_the_block_of_samples():
    tare = Tare()
    tare.start(3)
    assert tare.feed(np.ones(6)) is None
    assert tare.feed(np.ones(6)) is None
    block = tare.feed(np.ones(6) * 4)
    assert block.shape == (3, 6) and np.allclose(block.mean(axis=0), 2.0)
    assert not tare.pending


def test_lowpass_is_exact_first_order():
    lp = LowPass(5.0)
    lp(np.zeros(3), 0.001)
    y = None
    for _ in range(200):
        y = lp(np.ones(3), 0.001)
    expected = 1 - math.exp(-2 * math.pi * 5.0 * 0.2)
    assert np.allclose(y, expected, rtol=1e-9)
    assert LowPass(None)(np.ones(3), 0.001) is not None


def test_deadband_zeroes_small_inputs_and_does_not_chatter():
    dt = 1e-3
    db = DeadBand(force_n=1.0, torque_nm=0.1, hysteresis=0.25, release_s=0.02)
    assert not any(db(np.array([0.9, 0.0, 0.0]), dt))
    assert db(np.array([1.1, 0.0, 0.0]), dt)[0] == 1.1
    # sensor noise right at the threshold: it switches on once and stays on
    rng = np.random.default_rng(0)
    outputs = [db(np.array([1.0 + 0.2 * rng.standard_normal(), 0, 0]), dt)[0] for _ in range(2000)]
    switches = sum(1 for a, b in zip(outputs, outputs[1:]) if (a == 0) != (b == 0))
    assert switches == 0
    # a real release: below the band for the release time
    for _ in range(19):
        db(np.array([0.5, 0.0, 0.0]), dt)
    assert not db.at_rest
    db(np.array([0.5, 0.0, 0.0]), dt)
    assert db.at_rest
    # the torque group is independent
    out = db(np.array([0.0, 0.0, 0.5]), dt)
    assert out[2] == 0.5 and out[0] == 0.0


def test_filter_chain_removes_bias_after_tare():
    cfg = AdmittanceConfig(tare_on_start=False)
    wf = WrenchFilter(cfg)
    bias = np.array([3.0, -2.0, 5.0, 0.1, 0.0, 0.2])
    wf.tare.bias = bias
    t_ext = wf(bias + np.array([10.0, 0, 0, 0, 0, 0]), 0.001)
    assert np.allclose(t_ext, [10.0, 0.0, 0.0])


def test_planar_shortcut_agrees_with_the_full_transform_and_with_numpy():
    rng = np.random.default_rng(3)
    for _ in range(50):
        mount = SensorMount(rpy_deg=tuple(rng.uniform(-180, 180, 3)), lever_arm_m=tuple(rng.uniform(-0.5, 0.5, 3)))
        tf = SensorToBase(mount)
        f, tau = rng.normal(0, 50, 3), rng.normal(0, 5, 3)
        f_b, tau_b = tf(f, tau)
        # the definition, in numpy: F_b = R F, tau_b = R tau + p x F_b
        assert np.allclose(f_b, tf.rotation @ f, atol=1e-9)
        assert np.allclose(tau_b, tf.rotation @ tau + np.cross(tf.lever_arm, tf.rotation @ f), atol=1e-9)
        assert np.allclose(tf.planar(*f, *tau), [f_b[0], f_b[1], tau_b[2]], atol=1e-12)
