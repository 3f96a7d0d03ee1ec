"""The Foxglove live bridge: every channel the recorder writes, served to a
Foxglove WebSocket server (foxglove-sdk) under the recordings' topics and
JSON Schemas (wander.bus.schemas, the one definition), decimated per channel
for a remote viewer; the odometry also as Foxglove's PoseInFrame and
FrameTransform for the 3D panel; the admittance parameters through the
Parameters capability.

A workstation-side lab service, like the recorder: it reads telemetry, and
its subscriptions are ring buffers that drop the oldest sample when full, so
a slow viewer never pushes back on the control loop. A parameter change from
a Foxglove panel is offered only with ``foxglove.allow_params_set``; it goes
to the controller's validated ``admittance/params/set`` queryable (which the
router refuses unless this workstation is an operator), and a refusal is
shown as the parameter ``admittance/refusal``.
"""

from __future__ import annotations

import threading
import time

import foxglove
from foxglove.channels import FrameTransformChannel, PoseInFrameChannel, PosesInFrameChannel
from foxglove.websocket import Capability, Parameter, ParameterType

from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.inputs import Latest
from wander.bus.messages import AdmittanceParams, Odometry, ParamsRequest
from wander.bus.runtime import Service
from wander.bus.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, schema_bytes
from wander.bus.session import Unreachable, request
from wander.foxglove.forwarding import Forwarding, PathThrottle
from wander.foxglove.standard import PathTrail, frame_transform, pose_in_frame

POLL_S = 0.01
PARAM_PREFIX = "admittance/"
PARAM_FIELDS = ("M", "D", "Jz", "Dz", "eta")
REFUSAL = PARAM_PREFIX + "refusal"
WRITABLE = "bridge/params_writable"
# Foxglove topics of the odometry in standard schemas (not bus keys: derived here).
POSE_SUFFIX = "base/odom/pose"
TF_SUFFIX = "base/odom/tf"
PATH_SUFFIX = "base/odom/path"
PATH_PERIOD_S = 0.5  # the whole path, twice a second at most


class FoxgloveBridgeNode(Service):
    name = "foxglove"
    zenoh_runtime = "(rx: (worker_threads: 1))"

    def setup(self) -> None:
        fc = self.cfg.foxglove
        self.fc = fc
        self.context = foxglove.Context()
        self.channels: dict[str, foxglove.Channel] = {}
        self.rules = Forwarding(self.keys.prefix, self.keys.params, self.keys.odom, fc.max_hz, fc.default_max_hz)
        self.lock = threading.Lock()
        self.params: AdmittanceParams | None = None
        self.refusal = ""
        prefix = self.keys.prefix
        self.pose_channel = PoseInFrameChannel(f"{prefix}/{POSE_SUFFIX}", context=self.context)
        self.tf_channel = FrameTransformChannel(f"{prefix}/{TF_SUFFIX}", context=self.context)
        self.path_channel = PosesInFrameChannel(f"{prefix}/{PATH_SUFFIX}", context=self.context)
        self.trail = PathTrail()
        self.path_due = PathThrottle(PATH_PERIOD_S)
        self.server = foxglove.start_server(
            name=f"WANDER {self.cfg.robot_id}", host=fc.host, port=fc.port, capabilities=[Capability.Parameters],
            server_listener=_Listener(self), context=self.context)
        self.log.info("Foxglove WebSocket server on ws://%s:%d", fc.host, self.server.port)
        for expr in fc.keys:
            self.tap(f"{prefix}/{expr}", "bus", self._forward, Latest(fc.queue, POLL_S))
        self.thread(self._first_params, "params-get")

    @property
    def port(self) -> int:
        return self.server.port

    def ready_facts(self) -> dict:
        return {"port": self.server.port}

    # ----- the bus to Foxglove ---------------------------------------------------------
    def _channel(self, key: str, schema: tuple[str, dict]) -> foxglove.Channel:
        ch = self.channels.get(key)
        if ch is None:
            ch = self.channels[key] = foxglove.Channel(
                key, message_encoding=MESSAGE_ENCODING, context=self.context,
                schema=foxglove.Schema(name=schema[0], encoding=SCHEMA_ENCODING, data=schema_bytes(schema[1])))
        return ch

    def _forward(self, key: str, payload: bytes, received_ns: int) -> None:
        fate = self.rules.route(key, payload, received_ns / 1e9)
        if fate is None:
            raise InputRejected(RejectKind.INVALID, f"{key}: not a key of ours")
        if fate.params:
            self._on_params(payload)
        if fate.send:
            self._channel(key, fate.schema).log(payload, log_time=fate.log_ns)
        if fate.odom:
            self._odom_standard(payload, fate.log_ns)

    def _odom_standard(self, payload: bytes, log_ns: int) -> None:
        try:
            odom = Odometry.from_bytes(payload)
        except ValueError as exc:
            self.counters.reject("odom", RejectKind.INVALID, str(exc)[:200])
            return
        self.pose_channel.log(pose_in_frame(odom), log_time=log_ns)
        self.tf_channel.log(frame_transform(odom), log_time=log_ns)
        if self.path_due.due(odom.stamp, self.trail.add(odom)):
            self.path_channel.log(self.trail.message(odom.stamp), log_time=log_ns)

    # ----- parameters -----------------------------------------------------------------
    def _first_params(self) -> None:
        # Until the controller's first publication: ask it once a second.
        while not self.stop.is_set() and self.params is None:
            try:
                self._set_params(request(self.session, self.keys.params_get, None, AdmittanceParams, timeout_s=1.0))
            except (RequestRejected, Unreachable):
                self.stop.wait(1.0)

    def _on_params(self, payload: bytes) -> None:
        try:
            self._set_params(AdmittanceParams.from_bytes(payload))
        except ValueError as exc:
            self.counters.reject("params", RejectKind.INVALID, str(exc)[:200])

    def _set_params(self, p: AdmittanceParams) -> None:
        with self.lock:
            changed = p != self.params
            self.params = p
        if changed:
            self.server.publish_parameter_values(self.parameters())

    def parameters(self) -> list[Parameter]:
        with self.lock:
            p, refusal = self.params, self.refusal
        out = [Parameter(WRITABLE, value=self.fc.allow_params_set), Parameter(REFUSAL, value=refusal)]
        if p is not None:
            out += [Parameter(PARAM_PREFIX + f, value=float(getattr(p, f)), type=ParameterType.Float64)
                    for f in PARAM_FIELDS]
        return out

    def set_parameters(self, changes: dict[str, object]) -> list[Parameter]:
        """A Parameters panel's change: through the validated queryable, or refused with the reason shown."""
        ours = {k[len(PARAM_PREFIX):]: v for k, v in changes.items() if k.startswith(PARAM_PREFIX) and k != REFUSAL}
        if not ours:
            return self.parameters()
        refusal = ""
        with self.lock:
            current = self.params
        if not self.fc.allow_params_set:
            refusal = ("read-only: this bridge changes no parameter (foxglove.allow_params_set = false); "
                       "use wander params --M M --D D")
        elif current is None:
            refusal = "the controller's parameters are not known yet"
        elif not set(ours) <= set(PARAM_FIELDS):
            refusal = f"no such parameter: {', '.join(sorted(set(ours) - set(PARAM_FIELDS)))}"
        else:
            # As wander params: M and D whole, Jz, Dz and eta only where changed (else Table I's rule).
            fields = {"M": current.M, "D": current.D} | {k: v for k, v in ours.items()}
            try:
                req = ParamsRequest(**fields, request_id=f"foxglove-{time.time_ns()}")
                self._set_params(request(self.session, self.keys.params_set, req, AdmittanceParams, timeout_s=2.0))
            except RequestRejected as exc:
                refusal = f"refused: {exc.reason}"
            except Unreachable as exc:
                refusal = f"refused: {exc}"
            except ValueError as exc:
                refusal = f"refused: invalid value: {str(exc).splitlines()[-1][:200]}"
        with self.lock:
            self.refusal = refusal
        if refusal:
            self.counters.reject("params_set", RejectKind.INVALID, refusal)
        params = self.parameters()
        self.server.publish_parameter_values(params)
        return params

    def values(self) -> dict:
        return {"forwarded": self.rules.forwarded, "channels": len(self.channels),
                "port": self.server.port if getattr(self, "server", None) else 0}

    def teardown(self) -> None:
        self.server.stop()


class _Listener(foxglove.websocket.ServerListener):
    """The SDK calls these on its own threads (not Zenoh's)."""

    def __init__(self, node: FoxgloveBridgeNode):
        self.node = node

    def on_get_parameters(self, client, param_names, request_id=None):
        params = self.node.parameters()
        return params if not param_names else [p for p in params if p.name in param_names]

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.node.set_parameters({p.name: p.get_value() for p in parameters})
