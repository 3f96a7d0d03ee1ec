"""Issue 31: the walker's model of the support (its felt time constant),
the stop the path shows ahead, the roll into a stop instead of braking, and
the sideways push felt as the harder one."""

import math

import numpy as np
import pytest

from wander.config import load_config
from wander.config.sensor_bridge import PersonConfig
from wander.sensor_bridge.felt import FeltDynamics
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson


def _felt_from_a_support(mass: float, damping: float, seconds: float = 12.0) -> FeltDynamics:
    """The model fed by a first-order support M v' + C v = F under a push
    that starts, holds and stops, seen at 100 Hz and pushed at 1 kHz."""
    felt, v, dt = FeltDynamics(), 0.0, 0.001
    for k in range(int(seconds / dt)):
        t = k * dt
        push = 40.0 if (t % 6.0) < 3.0 else 4.0
        felt.feel(push, 0.0, dt)
        v += dt * (push - damping * v) / mass
        if k % 10 == 9:
            felt.update(t + dt, v, 0.0)
    return felt


@pytest.mark.parametrize("mass, damping", [(100.0, 28.0), (33.0, 50.8), (10.0, 84.0)])
def test_the_felt_time_constant_is_the_supports_mass_over_its_damping(mass, damping):
    felt = _felt_from_a_support(mass, damping)
    assert felt.tau_s == pytest.approx(mass / damping, rel=0.05)


def test_a_support_that_never_changes_speed_tells_nothing_of_its_mass():
    felt = FeltDynamics()
    for k in range(1000):
        felt.feel(10.0, 0.0, 0.01)
        felt.update(0.01 * (k + 1), 0.3 + 1e-9 * k, 0.0)  # steady: no acceleration to tell M from C
    assert felt.tau_s is None


def test_the_path_shows_the_stop_ahead_of_a_straight_move_and_nothing_else():
    path = WalkingPath(load_path_spec("evaluation"))
    assert path.stop_ahead(1.0) is None  # the opening pause
    x, y, ux, uy, t0, t1 = path.stop_ahead(5.0)  # the first move: 4 m ahead in 11 s after 3 s standing
    assert (x, y, ux, uy, t0, t1) == pytest.approx((4.0, 0.0, 1.0, 0.0, 3.0, 14.0))
    assert path.stop_ahead(14.5) is None  # its pause
    x, y, ux, uy, _t0, t1 = path.stop_ahead(20.0)  # and back
    assert (x, y, ux, uy, t1) == pytest.approx((0.0, 0.0, -1.0, 0.0, 26.0))
    assert path.stop_ahead(60.0) is None  # the figure-8 turns all along


def _evaluation_walk(roll_out: float, m: float, d: float):
    """The evaluation path walked with the robot at (M, D), at 250 Hz, the gait the same every walk."""
    from wander.evaluation.closed_loop import ClosedLoop

    cfg = load_config(env={}, overrides={"sensor_bridge": {"rate_hz": 250.0, "person": {
        "path": "evaluation", "roll_out": roll_out, "trial_variability": 0.0}}})
    loop = ClosedLoop(cfg)
    loop.set_params(m, d)
    return loop


def _walk_on(roll_out: float, m: float, d: float, seconds: float):
    """(the path's time, the robot's x) every 0.1 s of the same walk."""
    loop = _evaluation_walk(roll_out, m, d)
    return [(loop.person.path_time, float(loop.run(0.1, trace_every=25)["pose"][-1, 0]))
            for _ in range(round(seconds / 0.1))]


def _first_stop(roll_out: float, m: float, d: float):
    """The evaluation path's first move and its pause with the robot at
    (M, D): the push on the robot along the walk and the robot's x."""
    loop = _evaluation_walk(roll_out, m, d)
    tr = loop.run(15.0, trace_every=1)
    # the robot does not turn on this move: the sensor's x is the walk's
    return loop, tr["wrench"][:, 0] - loop.sensor.bias[0], tr["pose"][:, 0]


def test_a_walker_who_rolls_into_the_stop_brakes_less_and_stops_where_the_path_does():
    heavy = (100.0, 40.0)  # S6's Table II set: it rolls on for seconds once the push stops
    _l0, push0, x0 = _first_stop(0.0, *heavy)
    loop, push1, x1 = _first_stop(1.0, *heavy)
    dt = loop.dt
    braking0, braking1 = np.sum(np.maximum(-push0, 0.0)) * dt, np.sum(np.maximum(-push1, 0.0)) * dt
    assert braking1 < 0.5 * braking0, (braking0, braking1)
    assert np.sum(np.abs(push1)) < np.sum(np.abs(push0))  # less force spent over the move
    assert loop.person.felt.tau_s == pytest.approx(100.0 / (0.7 * 40.0), rel=0.3)
    assert abs(x0[-1] - 4.0) < 0.15  # braked, it stands at the stop on the path's time
    assert loop.person._rolled_to == pytest.approx(14.0)  # it rolled into this stop
    # Rolled, it gets there later (the walk goes on from where the support stops): it stands at the
    # stop through the path's pause (its time 14-16 s), whenever that comes.
    paused = [x for path_time, x in _walk_on(1.0, *heavy, seconds=21.0) if 14.0 <= path_time <= 15.5]
    assert len(paused) >= 10 and max(abs(x - 4.0) for x in paused) < 0.03


def test_a_walker_who_does_not_roll_out_never_consults_a_model_of_the_support():
    from wander.evaluation.closed_loop import ClosedLoop

    cfg = load_config(env={}, overrides={"sensor_bridge": {"rate_hz": 250.0, "person": {
        "path": "evaluation", "roll_out": 0.0}}})
    loop = ClosedLoop(cfg)
    loop.set_params(100.0, 40.0)
    loop.person.felt = None  # any use of it would raise
    loop.run(15.0, trace_every=1000)
    assert loop.person.roll_weight == 0.0 and loop.person.rolling is None


def test_a_looped_path_shows_each_laps_stop_where_that_lap_ends():
    path = WalkingPath({"name": "lap", "loop": True, "segments": [
        {"move": [1.0, 0, 0], "duration": 2.0}, {"pause": 1.0}, {"move": [0, 0, 90], "duration": 1.0}]})
    first, third = path.stop_ahead(0.5), path.stop_ahead(2 * 4.0 + 0.5)
    assert first == pytest.approx((1.0, 0.0, 1.0, 0.0, 0.0, 2.0))
    # each lap goes on from the last one's end, turned a quarter: the lap's offset, as pose3 has it
    x, y, _yaw = path.pose3(2 * 4.0 + 2.0)
    assert third == pytest.approx((x, y, 1.0, 0.0, 8.0, 10.0))
    assert path.stop_ahead(2.5) is None and path.stop_ahead(3.5) is None  # the pause, the turn on the spot


def test_a_sideways_push_counts_as_the_harder_one():
    person = SimulatedPerson(PersonConfig(lateral_push_ratio=0.5), WalkingPath(load_path_spec("demo")))
    assert person._felt_push(10.0, 0.0, 0.0) == pytest.approx(10.0)  # ahead
    assert person._felt_push(0.0, 10.0, 0.0) == pytest.approx(20.0)  # sideways
    assert person._felt_push(10.0, 0.0, math.pi / 2) == pytest.approx(20.0)  # sideways to a person facing +y
    diagonal = person._felt_push(1.0, 1.0, math.pi / 4)  # straight ahead of a person facing +x +y
    assert diagonal == pytest.approx(math.sqrt(2.0))
    assert person._felt_push(-1.0, 1.0, math.pi / 4) == pytest.approx(2.0 * math.sqrt(2.0))
    even = SimulatedPerson(PersonConfig(lateral_push_ratio=1.0), WalkingPath(load_path_spec("demo")))
    assert even._felt_push(3.0, 4.0, 0.3) == pytest.approx(5.0)


def test_a_walker_who_rolls_into_the_stop_lets_the_support_slow_by_itself_and_not_past_the_stop():
    """Going with the support is moving as it moves, slowing too. A pelvis
    that only matched the support's position and speed lagged it as it
    slowed and pushed it on: in S5's evaluation trial (Table II's M = 90,
    D = 40, the study's rate and sensor) it rolled past the stop at 0.17 m/s
    and was braked and pulled back."""
    from wander.config import load_config as load
    from wander.evaluation.calibration import CALIBRATED
    from wander.evaluation.closed_loop import ClosedLoop
    from wander.evaluation.study import _loop_config, trial_seed
    from wander.evaluation.study_calibration import RATE_HZ
    from wander.evaluation.table2 import TABLE_II

    _h, mass, m, d = TABLE_II[5]
    cfg = _loop_config(load(env={}), mass, "evaluation", RATE_HZ, trial_seed(5, "PBO"), calibrated=True,
                       physics=dict(CALIBRATED, roll_out=1.0))
    loop = ClosedLoop(cfg)
    loop.set_params(m, d)
    x = loop.run(18.0, trace_every=1)["pose"][:, 0]
    assert loop.person._rolled_to == pytest.approx(14.0)  # it rolled into the first stop
    assert x.max() < 4.0 + 0.01, x.max()  # it went 7 cm past; now what is walked after the roll ends 3 cm short
