"""The ros2 driver: a ROS 2 base through Zenoh (``ros2_wire.py`` has the
wire format). It sends Twists at the base's rate and turns the base's
nav_msgs/Odometry into ours, with the accelerations from consecutive samples."""

from __future__ import annotations

from wander.base_bridge.drivers import WireSample
from wander.base_bridge.drivers import ros2_wire as wire
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig

# The ROS 2 node our Twist publisher and Odometry subscription show under (ros2 node list).
NODE_NAME = "wander_base_bridge"


class Ros2Base:
    def __init__(self, cfg: BaseBridgeConfig):
        rc = self.ros2 = cfg.ros2
        self.rate_hz = rc.rate_hz
        self.command_key = wire.key_for(rc.cmd_topic, wire.TWIST, rc)
        self.feedback_key = wire.key_for(rc.odom_topic, wire.ODOMETRY, rc)
        self.attachment = wire.Attachment() if rc.mapping == "rmw_zenoh" else None
        self.hard_stop_key = wire.key_for(rc.hard_stop_topic, wire.BOOL, rc) if rc.hard_stop_topic else None
        self.has_hard_stop = self.hard_stop_key is not None
        # a publisher of its own in rmw_zenoh's eyes: its own GID and sequence numbers
        self.hard_stop_attachment = wire.Attachment() if rc.mapping == "rmw_zenoh" else None
        self.last: wire.OdomSample | None = None
        self.last_odom: Odometry | None = None

    def graph_tokens(self, zid: str) -> list[str]:
        rc = self.ros2
        publishes = ((rc.cmd_topic, wire.TWIST),) + (((rc.hard_stop_topic, wire.BOOL),) if rc.hard_stop_topic else ())
        return wire.graph_tokens(rc, zid, NODE_NAME, publishes=publishes, subscribes=((rc.odom_topic, wire.ODOMETRY),))

    def drive(self, target, dt: float, wall: float) -> WireSample:
        payload = wire.encode_twist(*map(float, target))
        return WireSample(payload, self.attachment.next() if self.attachment is not None else None)

    def hard_stop(self, engaged: bool) -> WireSample | None:
        if self.hard_stop_key is None:
            return None
        a = self.hard_stop_attachment
        return WireSample(wire.encode_bool(engaged), a.next() if a is not None else None)

    def feedback(self, payload: bytes, attachment: bytes | None) -> Odometry:
        """The base's odometry, decoded. A stamp that does not go forward is
        passed on (the standstill monitor judges it: odometry_implausible)."""
        o = wire.decode_odometry(payload)
        prev = self.last
        ax = ay = al = 0.0
        if prev is not None and o.stamp > prev.stamp:
            dt = o.stamp - prev.stamp
            ax, ay, al = (o.vx - prev.vx) / dt, (o.vy - prev.vy) / dt, (o.wz - prev.wz) / dt
        seq = 1 if self.last_odom is None else self.last_odom.seq + 1
        odom = Odometry(stamp=o.stamp, seq=seq, x=o.x, y=o.y, yaw=o.yaw, vx=o.vx, vy=o.vy, wz=o.wz,
                        ax=ax, ay=ay, alpha=al)
        self.last, self.last_odom = o, odom
        return odom

    def pose(self) -> Odometry | None:
        return self.last_odom
