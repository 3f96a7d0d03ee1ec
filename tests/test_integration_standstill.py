"""Standstill monitoring over real Zenoh processes (issue 29, point 5): a base
that ignores zero commands, odometry that freezes while the base moves, and
odometry that jumps 0.5 m, on the simulated base and on the fake ROS 2 base.
Each is detected within the stated 0.5 s, latches both latches with the
check's name, hard-stops the base (the simulated base's brakes; the ROS 2
base's std_msgs/Bool output, which the fake base obeys), leaves the base at
rest, and is released only once the base has stood still and the operator
releases. Before the monitor, every part said "engaged" and the base moved on.
"""

from __future__ import annotations

import math
import time

import pytest

from wander.bus.messages import BaseState, Diagnostics, EStop, FaultEvent, Odometry, SafetyState
from wander.bus.session import request
from wander.consoles.robot import read_latches, release_estop

pytestmark = pytest.mark.integration

DETECT_WITHIN_S = 0.5  # the stated target
FAULT_AFTER_S = 1.0  # of commanded motion: mid-way through push_forward's 1 m


def _stack(make_stack, driver: str, fault: str):
    services = ("base_bridge", "admittance", "sensor_bridge") + (("fake_ros2_base",) if driver == "ros2" else ())
    return make_stack(services, sensor_bridge={"person": {"path": "push_forward"}},
                      base_bridge={"driver": driver, "model": {"fault": fault, "fault_after_s": FAULT_AFTER_S}})


def _truth(bus, driver):
    """Diagnostics of whatever knows the base's true state."""
    return bus.record(bus.keys.diagnostics("fake_ros2_base" if driver == "ros2" else "base_bridge"), Diagnostics)


def _fault_began(bus, truth) -> float:
    return bus.wait_for(lambda: truth and truth[-1].msg.values.get("fault_began"), 30.0,
                        "the simulated fault to begin while the base moves")


def _detection(bus, faults, check: str) -> FaultEvent:
    got = bus.wait_for(lambda: next((h.msg for h in faults if h.msg.source == "base_bridge" and h.msg.active), None),
                       5.0, f"the base bridge's {check}")
    assert got.code == check, got
    return got


def _latched_with_hard_stop(bus, check: str) -> tuple[BaseState, SafetyState]:
    def both():
        latches = read_latches(bus.session, bus.keys, timeout_s=1.0)
        c, b = latches.controller, latches.base
        return (c is not None and b is not None and c.estop_latched and b.estop_latched and b.hard_stop
                and (b, c))
    base, controller = bus.wait_for(both, 3.0, "both latches engaged and the hard stop on")
    assert base.standstill_fault == check and base.standstill_detail
    assert check in controller.reason and "base_bridge" in controller.reason  # the console says which check
    return base, controller


def _at_rest(bus, truth):
    bus.wait_for(lambda: truth and abs(float(truth[-1].msg.values["speed"])) < 0.02, 6.0,
                 "the base at rest (its true speed)")


@pytest.mark.parametrize("driver", ["mock", "ros2"])
def test_a_base_that_ignores_zero_is_caught_stopped_and_released_only_at_rest(driver, make_stack, make_bus):
    stack = _stack(make_stack, driver, "ignores_zero")
    bus = make_bus(stack)
    truth = _truth(bus, driver)
    faults = bus.record(bus.keys.fault, FaultEvent)
    odom = bus.record(bus.keys.odom, Odometry)
    estop = bus.publisher(bus.keys.estop)
    _fault_began(bus, truth)
    bus.wait_for(lambda: odom and math.hypot(odom[-1].msg.vx, odom[-1].msg.vy) > 0.1, 10.0, "the base moving")
    asked = time.time()
    estop.put(EStop(stamp=asked, engaged=True, source="test", reason="stop request").to_bytes())
    found = _detection(bus, faults, "base_not_stopping")
    assert found.stamp - asked <= DETECT_WITHIN_S, f"detected {found.stamp - asked:.3f} s after the stop request"
    _latched_with_hard_stop(bus, "base_not_stopping")

    # Released at once: refused, the base has not stood still long enough; both stay latched.
    out = release_estop(bus.session, bus.keys, "test", "too soon")
    assert not out.ok and "stood still for" in out.describe()
    _latched_with_hard_stop(bus, "base_not_stopping")
    _at_rest(bus, truth)
    time.sleep(1.2)  # base_bridge.standstill.release_rest_s, and a margin
    out = release_estop(bus.session, bus.keys, "test", "checked the base")
    assert out.ok, out.describe()
    assert "released after base_not_stopping: fresh odometry, standstill for" in out.describe()
    b = request(bus.session, bus.keys.base_state_get, None, BaseState)
    assert not b.hard_stop and not b.standstill_fault and not b.estop_latched


@pytest.mark.parametrize("driver", ["mock", "ros2"])
@pytest.mark.parametrize("fault, check", [("odometry_freezes", "odometry_stale"),
                                          ("odometry_jumps", "odometry_implausible")])
def test_odometry_that_freezes_or_jumps_while_moving_stops_the_robot(driver, fault, check, make_stack, make_bus):
    stack = _stack(make_stack, driver, fault)
    bus = make_bus(stack)
    truth = _truth(bus, driver)
    faults = bus.record(bus.keys.fault, FaultEvent)
    began = _fault_began(bus, truth)
    found = _detection(bus, faults, check)
    assert found.stamp - began <= DETECT_WITHIN_S, f"detected {found.stamp - began:.3f} s after the fault began"
    _latched_with_hard_stop(bus, check)
    _at_rest(bus, truth)  # braked: it stands, whatever its odometry says
