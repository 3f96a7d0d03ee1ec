"""The base bridge's own safety line, as a pure object: what the base should
be asked to do now, given the commands received so far.

It is independent of the controller's supervisor: a command stream silent
for ``cmd_timeout_ms`` ramps the last command to zero at the watchdog's
deceleration (the same maths as the controller's stop, ``wander.motion``);
an engaged e-stop asks for zero at once and latches until released.

No I/O and no clock of its own: every call is given ``now``, a monotonic
time in seconds. The node, the tests and any simulation drive this object.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import VelocityCommand
from wander.config.base_bridge import BaseBridgeConfig
from wander.motion import StopLimits, decelerate

# A step longer than this (a stalled thread) is not integrated whole.
MAX_STEP_S = 0.05


class BaseMode(str, enum.Enum):
    OK = "ok"  # following the controller's command
    SILENT = "silent"  # no valid command for the timeout: ramping to zero
    ESTOP = "estop"  # latched: zero


@dataclass(frozen=True)
class WatchdogStep:
    """One step's outcome. ``timeout_changed`` is True when the command
    stream just fell silent, False when it just came back, None otherwise."""

    target: tuple[float, float, float]
    mode: BaseMode
    dt: float
    timeout_changed: bool | None = None


class BaseWatchdog:
    def __init__(self, cfg: BaseBridgeConfig):
        self.timeout_s = cfg.cmd_timeout_ms * 1e-3
        self.stop_limits = StopLimits(a_xy_max=cfg.watchdog_decel_xy, alpha_max=cfg.watchdog_decel_w)
        self.v_xy_max = cfg.model.v_xy_max
        self.w_max = cfg.model.w_max
        self.target: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.last_cmd: VelocityCommand | None = None
        self.last_cmd_at: float | None = None
        self.estop = False
        self.timed_out = False
        self._last_step_at: float | None = None

    # ----- inputs ------------------------------------------------------------------
    def accept(self, cmd: VelocityCommand, now: float) -> None:
        """Take a command received at ``now``, or raise InputRejected."""
        if math.hypot(cmd.vx, cmd.vy) > self.v_xy_max or abs(cmd.wz) > self.w_max:
            raise InputRejected(RejectKind.INVALID, "command beyond the base's speed")
        if self.last_cmd is not None and cmd.stamp <= self.last_cmd.stamp:
            raise InputRejected(RejectKind.STALE, "command stamp not after the last one")
        self.last_cmd = cmd
        self.last_cmd_at = now
        self.target = (cmd.vx, cmd.vy, cmd.wz)

    def set_estop(self, engaged: bool) -> bool:
        """Latch or release; True if that changed anything."""
        changed = engaged != self.estop
        self.estop = engaged
        return changed

    # ----- the step ------------------------------------------------------------------
    def step(self, now: float) -> WatchdogStep:
        dt = 0.0 if self._last_step_at is None else min(max(now - self._last_step_at, 0.0), MAX_STEP_S)
        self._last_step_at = now
        silent = self.last_cmd_at is None or now - self.last_cmd_at > self.timeout_s
        if silent and not self.estop:
            # The last command ramps to zero; the base follows the ramp.
            self.target = tuple(float(x) for x in decelerate(self.stop_limits, self.target, dt))
        changed = None
        if silent != self.timed_out and self.last_cmd_at is not None:
            self.timed_out = silent
            changed = silent
        if self.estop:
            return WatchdogStep((0.0, 0.0, 0.0), BaseMode.ESTOP, dt, changed)
        return WatchdogStep(self.target, BaseMode.SILENT if silent else BaseMode.OK, dt, changed)
