"""What the sensor bridge asks of a wrench source, whatever it is.

A source produces readings at its own pace (a device streams; the simulated
person steps at the configured rate) from ``start()`` on; the node stamps,
validates and publishes them, the same for every source.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from wander.bus.messages import Odometry


@dataclass(frozen=True)
class Reading:
    """One sample in the sensor frame: (Fx, Fy, Fz) [N], (Tx, Ty, Tz) [N m]."""

    values: tuple[float, float, float, float, float, float]
    saturated: bool = False
    status: int = 0  # the device's status word; non-zero is a fault


@runtime_checkable
class WrenchSource(Protocol):
    # A simulated person walks with the robot and needs its odometry; a real
    # sensor does not.
    follows_robot: bool

    def describe(self) -> str:
        """One line for the log: what the source is."""

    def start(self) -> None:
        """Begin producing readings now (anything produced before is dropped)."""

    def read(self) -> list[Reading]:
        """The readings available now, possibly none; blocks for at most
        about one sample period."""

    def observe_robot(self, odom: Odometry) -> None:
        """The robot's motion as its odometry reports it; may raise
        InputRejected. Called only where ``follows_robot``."""

    def values(self) -> dict:
        """Figures for the service's Diagnostics."""

    def close(self) -> None: ...
