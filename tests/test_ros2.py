"""ROS 2 CDR through rosbags, byte fixtures, key mappings and the rmw_zenoh attachment."""

import struct

import pytest

from wander.base_bridge.drivers import ros2_wire as ros2

# A geometry_msgs/msg/Twist as a ROS 2 node emits it: the CDR little-endian
# encapsulation header, then six float64 (linear xyz, angular xyz).
TWIST_FIXTURE = bytes.fromhex("00010000") + struct.pack("<6d", 0.5, -0.25, 0.0, 0.0, 0.0, 0.1)


def test_twist_bytes_match_a_ros2_node():
    data = ros2.encode_twist(0.5, -0.25, 0.1)
    assert len(data) == 52 and data == TWIST_FIXTURE
    assert ros2.decode_twist(TWIST_FIXTURE) == (0.5, -0.25, 0.1)


def test_odometry_round_trip_and_layout():
    o = ros2.OdomSample(1_700_000_000.25, 1.5, -2.0, 2.9, 0.3, -0.1, 0.4)
    data = ros2.encode_odometry(o, frame="odom", child="base_footprint")
    assert data[:4] == bytes.fromhex("00010000")
    sec, nsec, n = struct.unpack_from("<iIi", data, 4)  # header.stamp, then the frame_id string length
    assert (sec, nsec, n) == (1_700_000_000, 250_000_000, len("odom") + 1) and data[16:21] == b"odom\x00"
    back = ros2.decode_odometry(data)
    assert back.stamp == pytest.approx(o.stamp) and (back.x, back.y, back.vx, back.vy, back.wz) == (1.5, -2.0, 0.3, -0.1, 0.4)
    assert back.yaw == pytest.approx(2.9)
    with pytest.raises(Exception):
        ros2.decode_odometry(data[:40])


def test_key_mappings():
    assert ros2.key_for("/robotnik_base_control/cmd_vel", ros2.TWIST, "bridge") == "robotnik_base_control/cmd_vel"
    key = ros2.key_for("/robot/robotnik_base_controller/cmd_vel", ros2.TWIST, "rmw_zenoh", 7)
    assert key.startswith("7/robot/robotnik_base_controller/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_")
    assert len(key.rsplit("_", 1)[1]) == 64
    assert ros2.subscribe_key("odom", ros2.ODOMETRY, "rmw_zenoh").endswith("nav_msgs::msg::dds_::Odometry_/*")
    with pytest.raises(ValueError):
        ros2.key_for("x", ros2.TWIST, "dds")


def test_attachment_layout_and_round_trip():
    gid = bytes(range(16))
    data = ros2.encode_attachment(3, 123456789, gid)
    # zenoh-ext serialization: LEB128-length strings, little-endian int64, a length-prefixed buffer
    expected = (b"\x0fsequence_number" + struct.pack("<q", 3) + b"\x10source_timestamp" + struct.pack("<q", 123456789)
                + b"\x0asource_gid" + b"\x10" + gid)
    assert data == expected
    assert ros2.decode_attachment(data) == (3, 123456789, gid)
    a = ros2.Attachment(gid)
    assert ros2.decode_attachment(a.next())[0] == 1 and ros2.decode_attachment(a.next())[0] == 2
