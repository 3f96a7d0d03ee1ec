"""The mock driver: the simulated omnidirectional base (``base_model.py``)."""

from __future__ import annotations

from wander.base_bridge.base_model import OmniBase
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig


class SimulatedBase:
    command_key = None
    feedback_key = None

    def __init__(self, cfg: BaseBridgeConfig):
        self.rate_hz = cfg.rate_hz
        self.base = OmniBase(cfg.model)
        self.last: Odometry | None = None

    def graph_tokens(self, zid: str) -> list[str]:
        return []

    def drive(self, target, dt: float, wall: float) -> Odometry:
        self.base.step(target, dt)
        self.last = self.base.odometry(wall, 1 if self.last is None else self.last.seq + 1)
        return self.last

    def feedback(self, payload: bytes, attachment: bytes | None) -> Odometry:
        raise NotImplementedError("the simulated base has no feedback key")

    def pose(self) -> Odometry | None:
        return self.last
