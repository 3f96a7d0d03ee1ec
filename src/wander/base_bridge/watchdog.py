"""The base bridge's own safety line, as a pure object: what the base should
be asked to do now, given the commands received so far.

It is independent of the controller's supervisor: the base follows the
command no faster than the bridge's own acceleration limit (in this clock's
time, so no backlog or burst of commands steps the base); a command stream
silent for ``cmd_timeout_ms`` ramps to zero at that limit (the same maths as
the controller's, ``wander.motion``); an engaged e-stop asks for zero at once
and latches until the controller announces its release.

No I/O and no clock of its own: every call is given ``now``, a monotonic
time in seconds. The node, the tests and any simulation drive this object.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import VelocityCommand
from wander.bus.stamps import StampBounds, check_stamp
from wander.config.base_bridge import BaseBridgeConfig
from wander.motion import StopLimits, limited

# The stop ramp's longest step: after a stalled thread the ramp is not integrated whole.
MAX_RAMP_STEP_S = 0.05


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
    stopping: bool = False  # a stop in force: the e-stop, silence, or the controller's own stopping command


class BaseWatchdog:
    def __init__(self, cfg: BaseBridgeConfig):
        self.cfg = cfg
        self.timeout_s = cfg.cmd_timeout_ms * 1e-3
        self.stamp_bounds = StampBounds(cfg.max_cmd_age_ms * 1e-3, cfg.max_clock_skew_s, cfg.max_stamp_jump_ms * 1e-3)
        self.limits = StopLimits(a_xy_max=cfg.accel_xy_max, alpha_max=cfg.accel_w_max)
        self.v_xy_max = cfg.model.v_xy_max
        self.w_max = cfg.model.w_max
        self.commanded: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.target: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.last_cmd_stamp: float | None = None  # the last command accepted: its stamp
        self.last_cmd_stopping = False  # and whether the safety supervisor issued it
        self.last_cmd_at: float | None = None
        self.last_cmd_wall: float | None = None
        self.estop = False
        self.timed_out = False
        self._last_step_at: float | None = None

    # ----- inputs ------------------------------------------------------------------
    def accept(self, cmd: VelocityCommand, now: float, wall: float) -> None:
        """Take a command received at ``now`` (monotonic; ``wall``: the wall
        clock then), or raise InputRejected: beyond the base's speed, stamped
        in the future, too old, out of order, or jumping ahead of the stream."""
        self.accept_velocity(cmd.stamp, cmd.vx, cmd.vy, cmd.wz, cmd.stopping, now, wall)

    def accept_velocity(self, stamp: float, vx: float, vy: float, wz: float, stopping: bool, now: float,
                        wall: float) -> None:
        """``accept`` for a command's fields (an in-process loop's controller
        hands them over without the message); a speed that is not a number
        is beyond the base's too."""
        if not (math.hypot(vx, vy) <= self.v_xy_max and abs(wz) <= self.w_max):
            raise InputRejected(RejectKind.INVALID, "command beyond the base's speed")
        last = None if self.last_cmd_stamp is None else (self.last_cmd_stamp, self.last_cmd_wall)
        check_stamp("command", stamp, wall, last, self.stamp_bounds)
        self.last_cmd_stamp, self.last_cmd_stopping, self.last_cmd_at, self.last_cmd_wall = stamp, stopping, now, wall
        self.commanded = (vx, vy, wz)

    def engage(self) -> bool:
        """Latch; True if it was not latched."""
        changed, self.estop = not self.estop, True
        return changed

    def release(self) -> bool:
        """Release (on the controller's announcement only); True if it was latched."""
        changed, self.estop = self.estop, False
        return changed

    @property
    def mode(self) -> BaseMode:
        """What the base is doing as of the last step (the one rule for the step and the base's state)."""
        if self.estop:
            return BaseMode.ESTOP
        return BaseMode.SILENT if self.timed_out or self.last_cmd_at is None else BaseMode.OK

    # ----- the step ------------------------------------------------------------------
    def step(self, now: float) -> WatchdogStep:
        dt = 0.0 if self._last_step_at is None else min(max(now - self._last_step_at, 0.0), MAX_RAMP_STEP_S)
        self._last_step_at = now
        silent = self.last_cmd_at is None or now - self.last_cmd_at > self.timeout_s
        if self.estop:
            self.target = (0.0, 0.0, 0.0)  # at once: the base's full deceleration
        else:
            # Follow the command, or on silence ramp to zero, no faster than
            # the base's own limit in this clock's time.
            goal = (0.0, 0.0, 0.0) if silent else self.commanded
            self.target = limited(self.limits, self.target, goal, dt)
        changed = None
        if silent != self.timed_out and self.last_cmd_at is not None:
            self.timed_out = silent
            changed = silent
        mode = self.mode  # timed_out is silent now (or no command ever came)
        stopping = mode is not BaseMode.OK or self.last_cmd_stopping
        return WatchdogStep(self.target, mode, dt, changed, stopping)
