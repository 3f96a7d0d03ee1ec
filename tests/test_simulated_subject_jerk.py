"""The live simulated subject judges the jerk a person feels, not the
odometry's noise. It reads the base's accelerations off the published
odometry (differences of measured speeds at the simulated base's 200 Hz),
whose readings' noise, differentiated once more, is a jerk floor of about
2.2 m/s^3 for every set; before this it judged that floor: (70, 40) read
2.17 m/s^3 and (33, 72.6) 2.15, where the chassis moved at 0.47 and 0.69.
These trials are walked in-process by the live stack's person and base
(the tuning walk of a 70 kg person), and their odometry goes through the
subject node's own input and measurement."""

import logging
import threading

import numpy as np

from wander.bus.messages import Trial
from wander.config import load_config
from wander.evaluation.metrics import mean_jerk
from wander.evaluation.study import StudyConfig, TrialWalk
from wander.evaluation.subject.comfort import FELT_BELOW_HZ, ComfortModel
from wander.evaluation.subject.node import SimulatedSubjectNode


def _subject(cfg) -> SimulatedSubjectNode:
    """The node's measurement state, without a bus (``setup`` subscribes)."""
    node = object.__new__(SimulatedSubjectNode)
    node.cfg = cfg
    node.model = ComfortModel(70.0, 0)
    node.lock = threading.Lock()
    node.forces, node.accs, node.measured = [], [], {}
    node.log = logging.getLogger("test")
    return node


def test_the_live_subject_judges_the_chassis_jerk_not_the_odometrys_noise():
    base = load_config(env={})
    live_hz = base.base_bridge.rate_hz  # the simulated base's step and odometry rate
    assert live_hz == 200.0 and base.base_bridge.model.odom_speed_noise_m_s > 0
    walk = TrialWalk(0, StudyConfig(calibrated=False, seed=0, rate_hz=live_hz), base, mass=70.0)
    loop, opt = walk.loop, base.optimizer
    node = _subject(base)
    judged, chassis = {}, {}
    for k, (m, d) in enumerate([(70.0, 40.0), (33.0, 72.6)]):
        loop.set_params(m, d)
        applied = loop.epoch + loop.t
        truth = []
        while loop.t < applied - loop.epoch + opt.settle_s + opt.trial_s + 0.2:
            loop.step()
            node.forces.append((loop.epoch + loop.t, 0.0, 0.0))
            if loop.odom_due:
                o = loop.odometry()
                node.on_odom(o)
                truth.append((o.stamp, *loop.base.acc3[:2]))
        trial = Trial(trial_id=f"t{k}", iteration=0, which="AB"[k], params=loop.pipeline.params,
                      applied_at=applied, ended_at=loop.epoch + loop.t)
        node._measure(trial, loop.epoch + loop.t + 1.0)
        judged[(m, d)] = node.measured[trial.trial_id][0].jerk
        t0, t1 = applied + opt.settle_s, applied + opt.settle_s + opt.trial_s
        tr = np.array([r for r in truth if t0 <= r[0] <= t1])
        chassis[(m, d)] = (mean_jerk(tr[:, 0], tr[:, 1:]), mean_jerk(tr[:, 0], tr[:, 1:], FELT_BELOW_HZ))
    for key, jerk in judged.items():
        raw, felt = chassis[key]
        assert abs(jerk - felt) < 0.01, (key, jerk, felt)  # the readings' noise is gone
        assert abs(jerk - raw) < 0.05, (key, jerk, raw)  # what the chassis did, at these masses
    # and the sets are in the chassis' order
    assert (judged[(70.0, 40.0)] < judged[(33.0, 72.6)]) == (chassis[(70.0, 40.0)][0] < chassis[(33.0, 72.6)][0])
