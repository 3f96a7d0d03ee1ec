"""The base bridge driving a (fake) ROS 2 base over Zenoh: zenoh-bridge-ros2dds
keys, and rmw_zenoh's for Humble and for Jazzy. The fake base reads keys,
attachments and liveliness tokens as that distribution's rmw_zenoh does."""

from __future__ import annotations

import pytest

from wander.base_bridge.drivers import ros2_wire as ros2
from wander.bus.messages import Diagnostics, Odometry
from wander.config.base_bridge import Ros2Config

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("mapping,distro", [("bridge", "jazzy"), ("rmw_zenoh", "humble"), ("rmw_zenoh", "jazzy")])
def test_person_pushes_and_the_ros2_base_follows(mapping, distro, make_stack, make_bus):
    stack = make_stack(("fake_ros2_base", "base_bridge", "admittance", "sensor_bridge"),
                       sensor_bridge={"person": {"path": "push_forward"}},
                       base_bridge={"driver": "ros2", "ros2": {"mapping": mapping, "distro": distro}})
    bus = make_bus(stack)
    odom = bus.record(bus.keys.odom, Odometry)
    diags = bus.record(bus.keys.diagnostics("fake_ros2_base"), Diagnostics)
    bus.wait_for(lambda: odom and odom[-1].msg.x > 0.5, 25.0, "the ROS 2 base to move forward")
    bus.wait_for(lambda: odom[-1].msg.x > 0.9 and all(abs(h.msg.vx) < 1e-3 for h in odom[-50:]), 15.0,
                 "the ROS 2 base to come to rest")
    assert odom[-1].msg.x == pytest.approx(1.0, abs=0.06)
    # the newest diagnostics (1 Hz) after the walk, not whichever came first
    d = bus.wait_for(lambda: diags and diags[-1].msg.values["twists"] > 500 and diags[-1].msg, 3.0,
                     "the fake base to have received > 500 Twists")
    if mapping == "rmw_zenoh":
        assert d.values["attachments_ok"] == d.values["twists"] and d.dropped_invalid.get("twist", 0) == 0
        # What `ros2 topic info -v` on the robot would list for the base bridge's node.
        rc = Ros2Config(mapping=mapping, distro=distro)
        assert d.values["graph"].split("; ") == [
            f"MP /{rc.cmd_topic} {ros2.dds_type_name(ros2.TWIST)} {ros2.type_hash(ros2.TWIST, distro)} wander_base_bridge",
            f"MP /{rc.hard_stop_topic} {ros2.dds_type_name(ros2.BOOL)} {ros2.type_hash(ros2.BOOL, distro)} "
            "wander_base_bridge",
            f"MS /{rc.odom_topic} {ros2.dds_type_name(ros2.ODOMETRY)} {ros2.type_hash(ros2.ODOMETRY, distro)} "
            "wander_base_bridge",
        ]
