"""ROS 2 on Zenoh: Twist and the hard stop's Bool out, Odometry in, as CDR, with the two key mappings.

- CDR (little-endian, the 4-byte encapsulation header 00 01 00 00; a Twist
  is 52 bytes) and the RIHS01 type hashes come from the ``rosbags`` type
  store, a maintained ROS 2 message library; nothing is hand-packed.
- ``bridge``: zenoh-bridge-ros2dds keys are the topic name without its
  leading slash, the payload raw CDR.
- ``rmw_zenoh``: what rmw_zenoh_cpp puts on the wire, read from its sources
  at the release tags of ros2-gbp/rmw_zenoh-release (the packaged upstream
  sources): humble 0.1.9-1, jazzy 0.2.10-1, kilted 0.6.7-1, rolling 0.12.0-1.

  * Data keys ``<domain_id>/<topic>/<DDS type name>/<type hash>``
    (liveliness_utils.cpp, TopicInfo::TopicInfo), matched exactly by
    rmw_zenoh's subscribers. The hash is RIHS01 from Jazzy on
    (rosidl_stringify_type_hash in rmw_publisher_data.cpp) and the constant
    ``TypeHashNotSupported`` on Humble (humble's rmw_publisher_data.cpp).
  * The per-sample attachment (attachment_helpers.cpp, since humble 0.1.2,
    jazzy 0.2.4, rolling 0.6.0 and every kilted release: "Change
    serialization format in attachment_helpers.cpp", rmw_zenoh #601/#605/#606):
    zenoh-ext serialization of int64 sequence number, int64 source
    timestamp (ns since the epoch), and the 16-byte GID as a std::array,
    which zenoh-cpp writes as a sequence (LEB128 length 16, then the bytes).
    33 bytes, all little-endian. The earlier layout with the field names as
    strings is not written: every supported rmw_zenoh release reads only
    this one, and an older robot should update rmw_zenoh.
  * Liveliness tokens, from which ROS 2's graph (``ros2 topic list``,
    ``ros2 topic info -v``, matching events) learns of each node, publisher
    and subscriber (liveliness_utils.cpp, Entity::Entity and Entity::make):
    ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/
    <namespace>/<node>[/<topic>/<DDS type>/<hash>/<qos>]``, names mangled
    with every ``/`` replaced by ``%``.
"""

from __future__ import annotations

import math
import os
import struct
import time
from dataclasses import dataclass
from functools import cache

import numpy as np
from rosbags.typesys import Stores, get_typestore

from wander.bus.contract import ROS2_LIVELINESS_PREFIX
from wander.config.base_bridge import Ros2Config

TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
BOOL = "std_msgs/msg/Bool"  # the hard-stop output
GID_SIZE = 16
# Humble's rosidl has no type hashes; rmw_zenoh humble puts this constant in their place.
HUMBLE_TYPE_HASH = "TypeHashNotSupported"
_CDR = get_typestore(Stores.ROS2_HUMBLE)  # Twist and Odometry are the same message in every distribution
_HASH_STORES = {"jazzy": Stores.ROS2_JAZZY, "kilted": Stores.ROS2_KILTED, "rolling": Stores.LATEST}


def dds_type_name(ros_type: str) -> str:
    """geometry_msgs/msg/Twist -> geometry_msgs::msg::dds_::Twist_"""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@cache
def _hash_store(distro: str):
    return get_typestore(_HASH_STORES[distro])


def type_hash(ros_type: str, distro: str) -> str:
    if distro == "humble":
        return HUMBLE_TYPE_HASH
    return _hash_store(distro).hash_rihs01(ros_type)


def fully_qualified(topic: str) -> str:
    """The ROS name rmw_zenoh gets from rcl: one leading slash."""
    return "/" + topic.strip("/")


def key_for(topic: str, ros_type: str, rc: Ros2Config) -> str:
    """The Zenoh key of a topic under the configured mapping."""
    if rc.mapping == "bridge":
        return topic.strip("/")
    return f"{rc.domain_id}/{topic.strip('/')}/{dds_type_name(ros_type)}/{type_hash(ros_type, rc.distro)}"


# ----- CDR ---------------------------------------------------------------------------------
def encode_twist(vx: float, vy: float, wz: float) -> bytes:
    v3 = _CDR.types["geometry_msgs/msg/Vector3"]
    msg = _CDR.types[TWIST](linear=v3(x=vx, y=vy, z=0.0), angular=v3(x=0.0, y=0.0, z=wz))
    return bytes(_CDR.serialize_cdr(msg, TWIST))


def decode_twist(data: bytes) -> tuple[float, float, float]:
    msg = _CDR.deserialize_cdr(data, TWIST)
    return msg.linear.x, msg.linear.y, msg.angular.z


def encode_bool(value: bool) -> bytes:
    return bytes(_CDR.serialize_cdr(_CDR.types[BOOL](data=bool(value)), BOOL))


def decode_bool(data: bytes) -> bool:
    return bool(_CDR.deserialize_cdr(data, BOOL).data)


@dataclass
class OdomSample:
    stamp: float
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float


def encode_odometry(o: OdomSample, frame: str = "odom", child: str = "base_footprint") -> bytes:
    t = _CDR.types
    sec = int(o.stamp)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((o.stamp - sec) * 1e9)),
                                      frame_id=frame)
    q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(o.yaw / 2), w=math.cos(o.yaw / 2))
    pose = t["geometry_msgs/msg/PoseWithCovariance"](
        pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=o.x, y=o.y, z=0.0), orientation=q),
        covariance=np.zeros(36))
    v3 = t["geometry_msgs/msg/Vector3"]
    twist = t["geometry_msgs/msg/TwistWithCovariance"](
        twist=t[TWIST](linear=v3(x=o.vx, y=o.vy, z=0.0), angular=v3(x=0.0, y=0.0, z=o.wz)), covariance=np.zeros(36))
    msg = t[ODOMETRY](header=header, child_frame_id=child, pose=pose, twist=twist)
    return bytes(_CDR.serialize_cdr(msg, ODOMETRY))


def decode_odometry(data: bytes) -> OdomSample:
    m = _CDR.deserialize_cdr(data, ODOMETRY)
    q = m.pose.pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return OdomSample(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.pose.pose.position.x,
                      m.pose.pose.position.y, yaw, m.twist.twist.linear.x, m.twist.twist.linear.y,
                      m.twist.twist.angular.z)


# ----- the attachment ----------------------------------------------------------------------
# int64 sequence number, int64 source timestamp, LEB128 length of the GID (16: one byte), the GID.
_ATTACHMENT = struct.Struct(f"<qqB{GID_SIZE}s")


class Attachment:
    """rmw_zenoh's per-sample attachment for one publisher. Its sequence
    numbers start at 1, as rmw_zenoh's publishers' do (``sequence_number_(1)``,
    post-incremented): a subscriber counts a gap in them as lost messages."""

    def __init__(self, gid: bytes | None = None):
        self.gid = gid or os.urandom(GID_SIZE)
        self.seq = 0

    def next(self) -> bytes:
        self.seq += 1
        return encode_attachment(self.seq, time.time_ns(), self.gid)


def encode_attachment(seq: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    if len(gid) != GID_SIZE:
        raise ValueError(f"a source GID is {GID_SIZE} bytes")
    return _ATTACHMENT.pack(seq, source_timestamp_ns, GID_SIZE, gid)


def decode_attachment(data: bytes) -> tuple[int, int, bytes]:
    """As rmw_zenoh's AttachmentData reads it (two int64, then a 16-element
    sequence, "Incorrect sequence size" otherwise), and whole: rmw_zenoh
    ignores trailing bytes, so it would take 1 in 256 samples of the old
    layout (whose GID length byte is the low byte of the sequence number),
    with a garbage GID; this never does."""
    if len(data) != _ATTACHMENT.size or data[16] != GID_SIZE:
        raise ValueError(f"not rmw_zenoh's attachment: {len(data)} bytes, want {_ATTACHMENT.size} "
                         f"with a {GID_SIZE}-byte GID")
    seq, ts, _, gid = _ATTACHMENT.unpack(data)
    return seq, ts, gid


# ----- liveliness tokens (ROS 2 discovery) ---------------------------------------------------
ADMIN_SPACE = ROS2_LIVELINESS_PREFIX
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
_ENTITY_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, "SS", "SC")
# rmw_zenoh's default depth (qos.cpp, RMW_ZENOH_DEFAULT_HISTORY_DEPTH): a QoS
# field equal to its default is left empty in the token.
_DEFAULT_DEPTH = 42
# Our endpoints' QoS: reliable, volatile, keep last 1 (a command or a pose is
# only worth its newest value); the first three are rmw_zenoh's defaults.
QOS_DEPTH = 1
_NODE_PARTS, _ENDPOINT_PARTS = 9, 13


def mangle(name: str) -> str:
    return name.replace("/", "%")


def demangle(name: str) -> str:
    return name.replace("%", "/")


def qos_keyexpr(depth: int) -> str:
    """qos_to_keyexpr for a reliable, volatile, keep-last, automatic-liveliness
    QoS with no deadline or lifespan: each field that equals rmw_zenoh's
    default is empty; only the depth may differ."""
    return f"::,{'' if depth == _DEFAULT_DEPTH else depth}:,:,:,,"


@dataclass(frozen=True)
class GraphEntity:
    """One token's worth of ROS 2 graph: a node, or an endpoint of a node."""

    kind: str
    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    node: str
    namespace: str = "/"
    enclave: str = "/"
    topic: str | None = None  # fully qualified
    dds_type: str | None = None
    type_hash: str | None = None
    qos: str | None = None

    def token(self) -> str:
        parts = [ADMIN_SPACE, str(self.domain_id), self.zid, str(self.node_id), str(self.entity_id), self.kind,
                 mangle(self.enclave), mangle(self.namespace), mangle(self.node)]
        if self.kind != NODE:
            parts += [mangle(self.topic), mangle(self.dds_type), mangle(self.type_hash), self.qos]
        return "/".join(parts)

    @classmethod
    def parse(cls, key: str) -> GraphEntity:
        """As rmw_zenoh's Entity::make reads a token; ValueError where it
        would log the token as invalid and leave it out of the graph."""
        parts = key.split("/")
        if len(parts) < _NODE_PARTS or "" in parts or parts[0] != ADMIN_SPACE or parts[5] not in _ENTITY_KINDS:
            raise ValueError(f"not a ROS 2 liveliness token: {key}")
        kind = parts[5]
        if kind != NODE and len(parts) < _ENDPOINT_PARTS:
            raise ValueError(f"an endpoint token without its topic, type, hash and QoS: {key}")
        base = dict(kind=kind, domain_id=int(parts[1]), zid=parts[2], node_id=int(parts[3]),
                    entity_id=int(parts[4]), enclave=demangle(parts[6]), namespace=demangle(parts[7]),
                    node=demangle(parts[8]))
        if kind == NODE:
            return cls(**base)
        return cls(**base, topic=demangle(parts[9]), dds_type=demangle(parts[10]), type_hash=demangle(parts[11]),
                   qos=parts[12])


def graph_tokens(rc: Ros2Config, zid: str, node: str, publishes: tuple[tuple[str, str], ...] = (),
                 subscribes: tuple[tuple[str, str], ...] = ()) -> list[str]:
    """The tokens an rmw_zenoh node named ``node`` declares in session ``zid``
    for its publishers and subscriptions, as (topic, ROS type) pairs: the
    node's (ids as rmw_zenoh's context counter hands them out, the node first),
    then one per endpoint. None for zenoh-bridge-ros2dds, which discovers over DDS."""
    if rc.mapping == "bridge":
        return []
    tokens = [GraphEntity(NODE, rc.domain_id, zid, 0, 0, node).token()]
    endpoints = [(PUBLISHER, t) for t in publishes] + [(SUBSCRIPTION, t) for t in subscribes]
    for entity_id, (kind, (topic, ros_type)) in enumerate(endpoints, start=1):
        tokens.append(GraphEntity(kind, rc.domain_id, zid, 0, entity_id, node, topic=fully_qualified(topic),
                                  dds_type=dds_type_name(ros_type), type_hash=type_hash(ros_type, rc.distro),
                                  qos=qos_keyexpr(QOS_DEPTH)).token())
    return tokens


def graph_query(rc: Ros2Config) -> str:
    """Every ROS 2 token of the domain (rmw_zenoh's subscription_token)."""
    return f"{ADMIN_SPACE}/{rc.domain_id}/**"


def ros_side_keys(rc: Ros2Config) -> tuple[list[str], list[str]]:
    """What the link to the ROS side's router must carry for the base bridge
    (the robot router's ``zenoh.security.ros_side_keys`` and
    ``ros_side_commands``): what the ROS side publishes to us (the base's
    odometry and, with rmw_zenoh, the domain's graph), and what it only
    receives from us (the commands and the hard stop)."""
    def key(topic: str) -> str:
        return topic.strip("/") if rc.mapping == "bridge" else f"{rc.domain_id}/{topic.strip('/')}/**"

    inbound = [key(rc.odom_topic)] + ([graph_query(rc)] if rc.mapping == "rmw_zenoh" else [])
    commands = [key(rc.cmd_topic)] + ([key(rc.hard_stop_topic)] if rc.hard_stop_topic else [])
    return inbound, commands
