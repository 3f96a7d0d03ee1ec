"""The live simulated subject judges the jerk a person feels, not the
odometry's noise. It reads the base's accelerations off the published
odometry (differences of measured speeds at the simulated base's 200 Hz),
whose readings' noise, differentiated once more, is a jerk floor of about
2 m/s^3 for every set; before this it judged that floor (every set read
2.1-2.2): (70, 40) read 2.17 m/s^3 and (33, 72.6) 2.15, where the chassis
moved at 0.47 and 0.69.
These trials are walked in-process by the live stack's person and base
(the tuning walk of a 70 kg person), the whole loop at the base's 200 Hz
(live, the sensor and controller run at 1 kHz), and their odometry goes
through the subject node's own input and measurement."""

import logging
import threading

import numpy as np

from wander.bus.messages import AdmittanceParams, Trial
from wander.config import load_config
from wander.evaluation.metrics import mean_jerk
from wander.evaluation.study import StudyConfig, TrialWalk
from wander.evaluation.subject.comfort import FELT_BELOW_HZ, ComfortModel
from wander.evaluation.subject.node import SimulatedSubjectNode

PARAMS = AdmittanceParams(M=40.0, D=60.0, Jz=13.2, Dz=19.8, eta=0.7)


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


def test_a_window_of_repeated_or_out_of_order_stamps_is_judged_in_order_or_refused():
    """A second odometry publisher or a replay gives repeated and
    out-of-order stamps: the felt jerk's filter took its rate from their
    median step (zero: ZeroDivisionError; negative: ValueError), the tick
    raised every 0.1 s and the process died. Now the rows are put in stamp
    order, one per stamp; a window too thin for the filter is not judged."""
    from wander.evaluation.subject.node import MIN_WINDOW_SAMPLES, odometry_in_order

    rows = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.0], [3.0, 9.0, 9.0], [2.0, 3.0, 0.0], [1.0, 8.0, 8.0]])
    assert odometry_in_order(rows).tolist() == [[1.0, 2.0, 0.0], [2.0, 3.0, 0.0], [3.0, 1.0, 0.0]]
    base = load_config(env={})
    node = _subject(base)
    applied, n = 1.0e9, 2000
    stamps = applied + np.arange(n) * 0.005
    for k in range(n):  # every stamp three times, the others from foreign publishers: the median step is 0
        node.forces.append((stamps[k], 1.0, 0.0))
        node.accs.append((stamps[k], 0.01 * np.sin(k / 20.0), 0.0))
        node.accs.append((stamps[k], 5.0, -5.0))
        node.accs.append((stamps[k], -5.0, 5.0))
    trial = Trial(trial_id="dup", iteration=0, which="A", params=PARAMS, applied_at=applied,
                  ended_at=stamps[-1])
    node._measure(trial, stamps[-1] + 1.0)
    got = node.measured["dup"]
    assert got is not None and got[0].jerk < 1.0  # the first reading of each stamp: about 0.06 m/s^3
    thin = _subject(base)
    for k in range(n):  # an odometry dropout: 21 samples over the window, to its end
        thin.forces.append((stamps[k], 1.0, 0.0))
        if k % 100 == 0 or k == n - 1:
            thin.accs.append((stamps[k], 0.0, 0.0))
    assert len(thin.accs) <= MIN_WINDOW_SAMPLES
    trial = Trial(trial_id="thin", iteration=0, which="A", params=PARAMS, applied_at=applied,
                  ended_at=stamps[-1])
    thin._measure(trial, stamps[-1] + 1.0)
    assert thin.measured["thin"] is None
    gap = _subject(base)  # a gap in the wrench stream over the whole window: it read as effort 0
    for k in range(n):
        if k == 0 or k == n - 1:
            gap.forces.append((stamps[k], 1.0, 0.0))
        gap.accs.append((stamps[k], 0.0, 0.0))
    trial = Trial(trial_id="gap", iteration=0, which="A", params=PARAMS, applied_at=applied, ended_at=stamps[-1])
    gap._measure(trial, stamps[-1] + 1.0)
    assert gap.measured["gap"] is None


def test_a_window_is_measured_once_its_streams_have_passed_its_end_by_their_stamps():
    """A trial's end reaches the subject as soon as the console switches
    sets, and a restarted or starved subject receives the streams late:
    it measured at once, on what had arrived (in CI, after a restart, a
    window of 0 samples was answered with effort 0). Now it waits for both
    streams to pass the window's end by their stamps, and a stream that
    stops short of it for STREAM_WAIT_S makes no window."""
    from wander.evaluation.subject.node import STREAM_WAIT_S

    base = load_config(env={})
    opt = base.optimizer
    applied = 1.0e9
    t1 = applied + opt.settle_s + opt.trial_s
    stamps = applied - 1.0 + np.arange(int((t1 - applied + 2.0) / 0.005)) * 0.005
    node = _subject(base)

    def arrive(node, upto):
        for s in stamps[(stamps > (node.accs[-1][0] if node.accs else -1.0)) & (stamps <= upto)]:
            node.forces.append((s, 10.0, 0.0))
            node.accs.append((s, 0.0, 0.0))

    trial = Trial(trial_id="late", iteration=0, which="A", params=PARAMS, applied_at=applied, ended_at=t1)
    arrive(node, applied + 2.0)  # the trial has ended; its streams are 2 s into it
    node._measure(trial, t1 + 0.2)
    assert "late" not in node.measured  # waiting, not judged on a cut window
    arrive(node, t1 + 0.5)
    node._measure(trial, t1 + 0.6)
    m = node.measured["late"][0]
    assert m.samples == int(round((m.t1 - m.t0) / 0.005)) + 1 and m.effort_n == 10.0
    stopped = _subject(base)
    arrive(stopped, applied + 2.0)
    trial = Trial(trial_id="stopped", iteration=0, which="A", params=PARAMS, applied_at=applied, ended_at=t1)
    stopped._measure(trial, t1 + STREAM_WAIT_S - 0.1)
    assert "stopped" not in stopped.measured
    stopped._measure(trial, t1 + STREAM_WAIT_S + 0.1)
    assert stopped.measured["stopped"] is None


def test_a_restarted_subject_answers_a_comparison_as_it_would_have():
    """The live subject's flips come from the comparison's number, not from
    a running sequence that a restart (a killed process) starts again."""
    from wander.evaluation.subject.comfort import ComfortModel

    first, restarted = ComfortModel(70.0, seed=3), ComfortModel(70.0, seed=3)
    close = (1.00, 1.05)  # a close call: flipped with probability about 0.5 exp(-0.05 / (FLIP_SCALE 1.025))
    straight = [first.compare(*close, first.flip_draw(k)) for k in range(40)]
    assert [restarted.compare(*close, restarted.flip_draw(k)) for k in range(20, 40)] == straight[20:]
    assert len(set(straight)) == 2  # some flipped, some not
    assert ComfortModel(70.0, seed=4).flip_draw(0) != first.flip_draw(0)
