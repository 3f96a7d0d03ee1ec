"""The mock driver: the simulated omnidirectional base (``base_model.py``),
failing as ``base_bridge.model.fault`` says (``base_faults.py``)."""

from __future__ import annotations

from wander.base_bridge.base_faults import FaultyBase
from wander.base_bridge.base_model import OmniBase
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig


class SimulatedBase:
    command_key = None
    feedback_key = None
    hard_stop_key = None
    has_hard_stop = True  # its brakes

    def __init__(self, cfg: BaseBridgeConfig):
        self.rate_hz = cfg.rate_hz
        self.base = OmniBase(cfg.model)
        self.faulty = FaultyBase(cfg.model, self.base)
        self.last: Odometry | None = None  # the base's true state (diagnostics), whatever its odometry says

    def graph_tokens(self, zid: str) -> list[str]:
        return []

    def drive(self, target, dt: float, wall: float) -> Odometry | None:
        self.faulty.step(target, dt, wall)
        self.last = self.base.odometry(wall, 1 if self.last is None else self.last.seq + 1)
        return self.faulty.report(self.last)

    def feedback(self, payload: bytes, attachment: bytes | None) -> Odometry:
        raise NotImplementedError("the simulated base has no feedback key")

    def hard_stop(self, engaged: bool) -> None:
        self.base.braked = engaged  # the base's brakes: they act whatever its controller does

    @property
    def travelled(self) -> float:
        return self.faulty.travelled

    @property
    def fault_began(self) -> float:
        return self.faulty.began_wall

    def pose(self) -> Odometry | None:
        return self.last
