"""ROS 2 on Zenoh: Twist out, Odometry in, as CDR, with the two key mappings.

- CDR (little-endian, the 4-byte encapsulation header 00 01 00 00; a Twist
  is 52 bytes) and the RIHS01 type hashes come from the ``rosbags`` type
  store, a maintained ROS 2 message library; nothing is hand-packed.
- ``bridge``: zenoh-bridge-ros2dds keys are the topic name without its
  leading slash, the payload raw CDR.
- ``rmw_zenoh``: keys are ``<domain_id>/<topic>/<DDS type name>/<type hash>``
  (e.g. ``0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_...``), and every
  sample carries rmw_zenoh's attachment: "sequence_number" int64,
  "source_timestamp" int64 (ns), "source_gid" 16 bytes, in Zenoh's own
  serialization (zenoh.ext), as rmw_zenoh's attachment_helpers.cpp writes it.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np
import zenoh
import zenoh.ext as zext
from rosbags.typesys import Stores, get_typestore

TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
GID_SIZE = 16
_STORE = get_typestore(Stores.ROS2_HUMBLE)


def dds_type_name(ros_type: str) -> str:
    """geometry_msgs/msg/Twist -> geometry_msgs::msg::dds_::Twist_"""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def type_hash(ros_type: str) -> str:
    return _STORE.hash_rihs01(ros_type)


def key_for(topic: str, ros_type: str, mapping: str, domain_id: int = 0) -> str:
    topic = topic.strip("/")
    if mapping == "bridge":
        return topic
    if mapping == "rmw_zenoh":
        return f"{domain_id}/{topic}/{dds_type_name(ros_type)}/{type_hash(ros_type)}"
    raise ValueError(f"unknown ROS 2 key mapping {mapping!r}: bridge or rmw_zenoh")


def subscribe_key(topic: str, ros_type: str, mapping: str, domain_id: int = 0) -> str:
    """What to subscribe to: the exact key, or for rmw_zenoh any type hash
    (a robot on another distribution may hash the type differently)."""
    if mapping == "rmw_zenoh":
        return f"{domain_id}/{topic.strip('/')}/{dds_type_name(ros_type)}/*"
    return key_for(topic, ros_type, mapping, domain_id)


def encode_twist(vx: float, vy: float, wz: float) -> bytes:
    v3 = _STORE.types["geometry_msgs/msg/Vector3"]
    msg = _STORE.types[TWIST](linear=v3(x=vx, y=vy, z=0.0), angular=v3(x=0.0, y=0.0, z=wz))
    return bytes(_STORE.serialize_cdr(msg, TWIST))


def decode_twist(data: bytes) -> tuple[float, float, float]:
    msg = _STORE.deserialize_cdr(data, TWIST)
    return msg.linear.x, msg.linear.y, msg.angular.z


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
    t = _STORE.types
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
    return bytes(_STORE.serialize_cdr(msg, ODOMETRY))


def decode_odometry(data: bytes) -> OdomSample:
    m = _STORE.deserialize_cdr(data, ODOMETRY)
    q = m.pose.pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return OdomSample(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.pose.pose.position.x,
                      m.pose.pose.position.y, yaw, m.twist.twist.linear.x, m.twist.twist.linear.y,
                      m.twist.twist.angular.z)


class Attachment:
    """rmw_zenoh's per-sample attachment for one publisher."""

    def __init__(self, gid: bytes | None = None):
        self.gid = gid or os.urandom(GID_SIZE)
        self.seq = 0

    def next(self) -> bytes:
        self.seq += 1
        return encode_attachment(self.seq, time.time_ns(), self.gid)


def encode_attachment(seq: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    if len(gid) != GID_SIZE:
        raise ValueError(f"a source GID is {GID_SIZE} bytes")
    return zext.z_serialize(("sequence_number", zext.Int64(seq), "source_timestamp",
                             zext.Int64(source_timestamp_ns), "source_gid", gid)).to_bytes()


def decode_attachment(data: bytes) -> tuple[int, int, bytes]:
    k1, seq, k2, ts, k3, gid = zext.z_deserialize(tuple[str, zext.Int64, str, zext.Int64, str, bytes],
                                                   zenoh.ZBytes(data))
    if (k1, k2, k3) != ("sequence_number", "source_timestamp", "source_gid") or len(gid) != GID_SIZE:
        raise ValueError("not an rmw_zenoh attachment")
    return int(seq), int(ts), bytes(gid)
