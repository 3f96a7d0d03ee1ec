"""A fake ROS 2 base for tests and demos: it speaks the same Zenoh keys as
a real one (Twist in, nav_msgs/Odometry out, CDR, either key mapping),
integrates the simulated base, and stops on its own after 0.5 s without a
Twist, as the SUMMIT-XL's twist_mux does. A std_msgs/Bool true on the
hard-stop topic brakes it (false releases); it fails as
``base_bridge.model.fault`` says, as the mock driver does (``base_faults.py``).

In rmw_zenoh mode it behaves as an rmw_zenoh node of the configured
distribution would: it subscribes to the exact key (another distribution's
type hash never matches), drops a Twist whose attachment is not the current
layout, declares its node's liveliness tokens, and reads the ROS 2 graph from
everyone else's tokens, as ``ros2 topic info -v`` would show it."""

from __future__ import annotations

import threading
import time

import numpy as np

from wander.base_bridge.drivers import ros2_wire as ros2
from wander.base_bridge.base_faults import FaultyBase
from wander.base_bridge.base_model import OmniBase
from wander.bus.errors import InputRejected, RejectKind
from wander.bus.runtime import Service
from wander.bus.session import STATE

MUX_TIMEOUT_S = 0.5
GRAPH_NODE = "robotnik_base_control"


class FakeRos2BaseNode(Service):
    name = "fake_ros2_base"

    def setup(self) -> None:
        rc = self.cfg.base_bridge.ros2
        self.base = OmniBase(self.cfg.base_bridge.model)
        self.faulty = FaultyBase(self.cfg.base_bridge.model, self.base)
        self.hard_stops = 0
        self.lock = threading.Lock()
        self.target = np.zeros(3)
        self.last_twist: float | None = None
        self.last_step: float | None = None
        self.twists = 0
        self.odom_key = ros2.key_for(rc.odom_topic, ros2.ODOMETRY, rc)
        self.odom_pub = self.publisher(self.odom_key, "odom", STATE)
        self.attachment = ros2.Attachment() if rc.mapping == "rmw_zenoh" else None
        self.attachments_ok = 0

        def parse(payload: bytes, attachment: bytes | None):
            twist = ros2.decode_twist(payload)
            if self.attachment is not None:
                if attachment is None:
                    raise InputRejected(RejectKind.INVALID, "a Twist without rmw_zenoh's attachment")
                ros2.decode_attachment(attachment)
                self.attachments_ok += 1
            return twist

        self.subscribe(ros2.key_for(rc.cmd_topic, ros2.TWIST, rc), self.on_twist, model=parse, label="twist")
        if rc.hard_stop_topic:
            self.subscribe(ros2.key_for(rc.hard_stop_topic, ros2.BOOL, rc), self.on_hard_stop, model=lambda payload, attachment: ros2.decode_bool(payload), label="hard_stop")
        zid = str(self.session.info.zid())
        for key in ros2.graph_tokens(rc, zid, GRAPH_NODE, publishes=((rc.odom_topic, ros2.ODOMETRY),),
                                     subscribes=((rc.cmd_topic, ros2.TWIST),)):
            self.token(key)
        self.every(0.01, self.step, "base")
        if rc.mapping == "rmw_zenoh":
            # rmw_zenoh keeps its graph from a liveliness subscription with
            # history (the tokens already declared, then every change), not
            # from a timed query whose replies a busy machine may deliver late.
            self.tokens: set[str] = set()
            self.own_zid = zid
            self.inputs.liveliness(ros2.graph_query(rc), self.on_token, history=True)

    def on_twist(self, twist) -> None:
        with self.lock:
            self.target = np.array(twist)
            self.last_twist = time.monotonic()
            self.twists += 1

    def on_hard_stop(self, engaged: bool) -> None:
        with self.lock:
            if engaged and not self.base.braked:
                self.hard_stops += 1
            self.base.braked = engaged

    def step(self) -> None:
        mono = time.monotonic()
        dt = 0.0 if self.last_step is None else min(mono - self.last_step, 0.05)
        self.last_step = mono
        with self.lock:
            fresh = self.last_twist is not None and mono - self.last_twist <= MUX_TIMEOUT_S
            target = self.target.copy() if fresh else np.zeros(3)
        with self.lock:
            self.faulty.step(target, dt, time.time())
        sent = self.faulty.report(self.base.odometry(time.time(), 0))  # measured as the mock base's is
        if sent is None:
            return
        data = ros2.encode_odometry(ros2.OdomSample(sent.stamp, sent.x, sent.y, sent.yaw, sent.vx, sent.vy, sent.wz))
        if self.attachment is not None:
            self.odom_pub.put_bytes(data, self.attachment.next())
        else:
            self.odom_pub.put_bytes(data)

    def on_token(self, key: str, alive: bool) -> None:
        """A token appeared (alive) or went."""
        with self.lock:
            if alive:
                self.tokens.add(key)
            else:
                self.tokens.discard(key)

    def read_graph(self) -> str:
        """The other sessions' endpoints, as ``ros2 topic info -v`` lists them."""
        with self.lock:
            keys = list(self.tokens)
        found = []
        for key in keys:
            try:
                e = ros2.GraphEntity.parse(key)
            except ValueError:
                continue  # rmw_zenoh logs it and leaves it out of the graph
            if e.zid != self.own_zid and e.kind != ros2.NODE:
                found.append(f"{e.kind} {e.topic} {e.dds_type} {e.type_hash} {e.node}")
        return "; ".join(sorted(found))  # Diagnostics values are scalars

    def values(self) -> dict:
        return {"twists": self.twists, "attachments_ok": self.attachments_ok, "x": float(self.base.pose[0]),
                "y": float(self.base.pose[1]), "speed": float(np.hypot(*self.base.vel[:2])), "travelled": self.faulty.travelled, "hard_stops": self.hard_stops,
                "braked": self.base.braked, "fault_began": self.faulty.began_wall,
                "graph": self.read_graph() if self.attachment is not None else ""}
