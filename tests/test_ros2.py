"""ROS 2 CDR through rosbags, byte fixtures, key mappings, the rmw_zenoh
attachment and liveliness tokens, against rmw_zenoh's own sources.

Where the golden values come from:
- DESIGN: ros2/rmw_zenoh docs/design.md at commit 99a6a2bd10b9 (the stored
  snapshot names no tag): the key and token examples ("Topic and Service name
  mapping", "Graph Cache") and the attachment layout ("Publishers").
- REL: the packaged upstream sources at the release tags of
  ros2-gbp/rmw_zenoh-release: release/humble/rmw_zenoh_cpp/0.1.9-1,
  release/jazzy/rmw_zenoh_cpp/0.2.10-1 (src/detail/attachment_helpers.cpp,
  liveliness_utils.cpp, rmw_publisher_data.cpp, qos.cpp).
"""

import struct

import pytest
import zenoh.ext as zext

from wander.base_bridge.drivers import ros2_wire as ros2
from wander.config.base_bridge import Ros2Config

# A geometry_msgs/msg/Twist as a ROS 2 node emits it: the CDR little-endian
# encapsulation header, then six float64 (linear xyz, angular xyz).
TWIST_FIXTURE = bytes.fromhex("00010000") + struct.pack("<6d", 0.5, -0.25, 0.0, 0.0, 0.0, 0.1)


def test_twist_bytes_match_a_ros2_node():
    data = ros2.encode_twist(0.5, -0.25, 0.1)
    assert len(data) == 52 and data == TWIST_FIXTURE
    assert ros2.decode_twist(TWIST_FIXTURE) == (0.5, -0.25, 0.1)


# The hard-stop output, a std_msgs/msg/Bool: the same encapsulation header,
# then one octet, 1 for true and 0 for false (CDR's boolean: "encoded as single
# octets, where TRUE is the value 1, and FALSE as 0", CORBA 3.0 section 15.3.1.5,
# the encoding DDS and so ROS 2 use).
BOOL_TRUE, BOOL_FALSE = bytes.fromhex("0001000001"), bytes.fromhex("0001000000")
# Its Jazzy type hash as ROS 2's own rosidl writes it: the type table that
# Pico-ROS-software generated from /opt/ros/jazzy/share/std_msgs
# (generated_types.h, ros_Bool), and the same in several other rmw_zenoh-speaking
# projects' tables.
BOOL_HASH_JAZZY = "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9"


def test_hard_stop_bool_bytes_and_hash_match_ros2():
    assert ros2.encode_bool(True) == BOOL_TRUE and ros2.encode_bool(False) == BOOL_FALSE
    assert ros2.decode_bool(BOOL_TRUE) is True and ros2.decode_bool(BOOL_FALSE) is False
    assert ros2.type_hash(ros2.BOOL, "jazzy") == BOOL_HASH_JAZZY
    key = ros2.key_for("robot/wander/hard_stop", ros2.BOOL, rc())
    assert key == f"0/robot/wander/hard_stop/std_msgs::msg::dds_::Bool_/{BOOL_HASH_JAZZY}"


def test_odometry_round_trip_and_layout():
    o = ros2.OdomSample(1_700_000_000.25, 1.5, -2.0, 2.9, 0.3, -0.1, 0.4)
    data = ros2.encode_odometry(o, frame="odom", child="base_footprint")
    assert data[:4] == bytes.fromhex("00010000")
    sec, nsec, n = struct.unpack_from("<iIi", data, 4)  # header.stamp, then the frame_id string length
    assert (sec, nsec, n) == (1_700_000_000, 250_000_000, len("odom") + 1) and data[16:21] == b"odom\x00"
    back = ros2.decode_odometry(data)
    assert back.stamp == pytest.approx(o.stamp) and (back.x, back.y, back.vx, back.vy, back.wz) == (1.5, -2.0, 0.3, -0.1, 0.4)
    assert back.yaw == pytest.approx(2.9)
    with pytest.raises(Exception):  # noqa: B017 - rosbags' CDR reader raises what its parser hit
        ros2.decode_odometry(data[:40])


def rc(**kw) -> Ros2Config:
    return Ros2Config(mapping="rmw_zenoh", **kw)


# DESIGN, "Topic and Service name mapping": std_msgs/String's hash, which rosidl generates.
STRING = "std_msgs/msg/String"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


def test_the_distro_setting_defaults_to_jazzy_and_names_only_known_distributions():
    assert Ros2Config().distro == "jazzy"
    with pytest.raises(ValueError):
        Ros2Config(distro="iron")


@pytest.mark.parametrize("distro", ["jazzy", "kilted", "rolling"])
def test_keys_from_jazzy_on_carry_the_rihs01_hash(distro):
    # DESIGN: "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66..." and the /robot1 namespace one.
    assert ros2.key_for("chatter", STRING, rc(distro=distro)) == f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert (ros2.key_for("/robot1/chatter", STRING, rc(distro=distro))
            == f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
    # The same rosidl hash for our two types (as rosbags computes it; the String one above checks the algorithm).
    assert ros2.key_for("/robot/robotnik_base_controller/cmd_vel", ros2.TWIST, rc(distro=distro, domain_id=7)) == (
        "7/robot/robotnik_base_controller/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")


def test_humble_keys_carry_rmw_zenohs_placeholder_instead_of_a_hash():
    # REL humble rmw_publisher_data.cpp: type_hash_c_str = "TypeHashNotSupported", in the same TopicInfo key.
    assert ros2.key_for("chatter", STRING, rc(distro="humble")) == "0/chatter/std_msgs::msg::dds_::String_/TypeHashNotSupported"
    assert (ros2.key_for("robot/robotnik_base_controller/odom", ros2.ODOMETRY, rc(distro="humble", domain_id=3))
            == "3/robot/robotnik_base_controller/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported")


def test_bridge_keys_are_the_topic_without_its_leading_slash():
    assert ros2.key_for("/robotnik_base_control/cmd_vel", ros2.TWIST, Ros2Config()) == "robotnik_base_control/cmd_vel"


# DESIGN "Publishers" / REL attachment_helpers.cpp: int64 seq LE, int64 ns LE, 1 byte GID length (16), the GID.
GID = bytes(range(16))
ATTACHMENT = bytes.fromhex("0300000000000000" "15cd5b0700000000" "10" "000102030405060708090a0b0c0d0e0f")


def test_attachment_is_rmw_zenohs_33_byte_layout():
    assert ros2.encode_attachment(3, 123456789, GID) == ATTACHMENT and len(ATTACHMENT) == 33
    assert ros2.decode_attachment(ATTACHMENT) == (3, 123456789, GID)
    # rmw_zenoh writes it with zenoh-ext's serializer (int64, int64, std::array as a sequence); zenoh's own
    # Python serializer agrees byte for byte.
    assert zext.z_serialize((zext.Int64(3), zext.Int64(123456789), GID)).to_bytes() == ATTACHMENT


def test_attachment_sequence_numbers_start_at_one_per_publisher():
    # REL rmw_publisher_data.cpp: sequence_number_(1), post-incremented on each publish.
    a = ros2.Attachment(GID)
    assert [ros2.decode_attachment(a.next())[0] for _ in range(3)] == [1, 2, 3]
    assert ros2.decode_attachment(a.next())[2] == GID


# The layout before rmw_zenoh #601/#605/#606 (jazzy <= 0.2.3, humble <= 0.1.1): each field named by a string.
OLD_ATTACHMENT = (b"\x0fsequence_number" + struct.pack("<q", 16) + b"\x10source_timestamp" + struct.pack("<q", 1)
                  + b"\x0asource_gid" + b"\x10" + GID)


@pytest.mark.parametrize("data", [OLD_ATTACHMENT, ATTACHMENT[:32], ATTACHMENT + b"\0",
                                  ATTACHMENT[:16] + b"\x18" + GID + bytes(8)])
def test_any_other_attachment_is_refused(data):
    # The old layout with sequence number 16 is the 1-in-256 case rmw_zenoh itself would misread.
    with pytest.raises(ValueError):
        ros2.decode_attachment(data)


# DESIGN "Graph Cache" examples (demo_nodes_cpp on domain 2).
TALKER_ZID, LISTENER_ZID = "8b20917502ee955ac4476e0266340d5c", "aac3178e146ba6f1fc6e6a4085e77f21"
TALKER_PUB = (f"@ros2_lv/2/{TALKER_ZID}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
              "/::,7:,:,:,,")
LISTENER_NODE = f"@ros2_lv/2/{LISTENER_ZID}/0/0/NN/%/%/listener"
LISTENER_SUB = (f"@ros2_lv/2/{LISTENER_ZID}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
                "/::,10:,:,:,,")


def test_liveliness_tokens_match_rmw_zenohs_examples():
    pub = ros2.GraphEntity(ros2.PUBLISHER, 2, TALKER_ZID, 0, 10, "talker", topic="/chatter",
                           dds_type="std_msgs::msg::dds_::String_", type_hash=STRING_HASH, qos=ros2.qos_keyexpr(7))
    assert pub.token() == TALKER_PUB and ros2.GraphEntity.parse(TALKER_PUB) == pub
    assert ros2.GraphEntity(ros2.NODE, 2, LISTENER_ZID, 0, 0, "listener").token() == LISTENER_NODE
    sub = ros2.GraphEntity.parse(LISTENER_SUB)
    assert (sub.kind, sub.node, sub.topic, sub.qos) == ("MS", "listener", "/chatter", ros2.qos_keyexpr(10))
    assert sub.token() == LISTENER_SUB
    # REL qos.cpp: the default depth is 42, and a field at its default is left empty.
    assert ros2.qos_keyexpr(42) == "::,:,:,:,,"


@pytest.mark.parametrize("distro,hash_", [("humble", "TypeHashNotSupported"), ("jazzy", None)])
def test_the_base_bridge_announces_its_publisher_and_subscription(distro, hash_):
    config = rc(distro=distro, domain_id=5)
    tokens = ros2.graph_tokens(config, TALKER_ZID, "wander_base_bridge",
                               publishes=(("robot/robotnik_base_controller/cmd_vel", ros2.TWIST),),
                               subscribes=(("robot/robotnik_base_controller/odom", ros2.ODOMETRY),))
    twist_hash = hash_ or ros2.type_hash(ros2.TWIST, distro)
    odom_hash = hash_ or ros2.type_hash(ros2.ODOMETRY, distro)
    assert tokens == [
        f"@ros2_lv/5/{TALKER_ZID}/0/0/NN/%/%/wander_base_bridge",
        f"@ros2_lv/5/{TALKER_ZID}/0/1/MP/%/%/wander_base_bridge/%robot%robotnik_base_controller%cmd_vel/"
        f"geometry_msgs::msg::dds_::Twist_/{twist_hash}/::,1:,:,:,,",
        f"@ros2_lv/5/{TALKER_ZID}/0/2/MS/%/%/wander_base_bridge/%robot%robotnik_base_controller%odom/"
        f"nav_msgs::msg::dds_::Odometry_/{odom_hash}/::,1:,:,:,,",
    ]
    # Each endpoint's token names the same key its data travels on.
    pub = ros2.GraphEntity.parse(tokens[1])
    assert (f"{pub.domain_id}/{pub.topic.strip('/')}/{pub.dds_type}/{pub.type_hash}"
            == ros2.key_for("robot/robotnik_base_controller/cmd_vel", ros2.TWIST, config))
    assert ros2.graph_tokens(Ros2Config(), TALKER_ZID, "x", publishes=(("cmd_vel", ros2.TWIST),)) == []


@pytest.mark.parametrize("key", [
    f"@ros2_lv/2/{LISTENER_ZID}/0/0/NN/%/%",                   # too few parts
    f"@ros2_lv/2/{LISTENER_ZID}/0/0/NN//%/listener",           # an empty part (an unmangled name)
    f"@other/2/{LISTENER_ZID}/0/0/NN/%/%/listener",            # another admin space
    f"@ros2_lv/2/{LISTENER_ZID}/0/0/XX/%/%/listener",          # an unknown entity kind
    f"@ros2_lv/2/{LISTENER_ZID}/0/10/MS/%/%/listener/%chatter",  # an endpoint without type, hash, QoS
])
def test_tokens_rmw_zenoh_rejects_are_rejected(key):
    with pytest.raises(ValueError):
        ros2.GraphEntity.parse(key)
