"""The base bridge driving a (fake) ROS 2 base over Zenoh, in both key mappings."""

from __future__ import annotations

import pytest

from wander.bus.messages import Diagnostics, Odometry

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("mapping", ["bridge", "rmw_zenoh"])
def test_person_pushes_and_the_ros2_base_follows(mapping, make_stack, make_bus):
    stack = make_stack(("fake_ros2_base", "base_bridge", "admittance", "sensor_bridge"),
                       sensor_bridge={"person": {"path": "push_forward"}},
                       base_bridge={"driver": "ros2", "ros2": {"mapping": mapping}})
    bus = make_bus(stack)
    odom = bus.record(bus.keys.odom, Odometry)
    diags = bus.record(bus.keys.diagnostics("fake_ros2_base"), Diagnostics)
    bus.wait_for(lambda: odom and odom[-1].msg.x > 0.5, 25.0, "the ROS 2 base to move forward")
    bus.wait_for(lambda: odom[-1].msg.x > 0.9 and all(abs(h.msg.vx) < 1e-3 for h in odom[-50:]), 15.0,
                 "the ROS 2 base to come to rest")
    assert odom[-1].msg.x == pytest.approx(1.0, abs=0.06)
    # the newest diagnostics (1 Hz) after the walk, not whichever came first
    d = bus.wait_for(lambda: diags and diags[-1].msg.values["twists"] > 500 and diags[-1].msg, 3.0,
                     "the fake base to have received > 500 Twists").values
    if mapping == "rmw_zenoh":
        assert d["attachments_ok"] == d["twists"]
