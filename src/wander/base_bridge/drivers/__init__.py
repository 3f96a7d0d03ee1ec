"""What the base bridge asks of a base, whatever it is.

A driver turns the watchdog's target velocity into motion and reports the
base's odometry. The node does everything else (the watchdog, the bus,
counting), the same for every driver.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from wander.bus.messages import Odometry


@dataclass(frozen=True)
class WireSample:
    """A payload in the driver's own wire format (ROS 2 CDR), for its command key."""

    payload: bytes
    attachment: bytes | None = None


@runtime_checkable
class BaseDriver(Protocol):
    rate_hz: float  # how often the node calls drive()
    # Where drive()'s WireSample goes and where the base's own feedback comes
    # from, as Zenoh keys; None where the driver has none.
    command_key: str | None
    feedback_key: str | None
    # Where hard_stop()'s WireSample goes (None: the driver stops the base itself, or has no output).
    hard_stop_key: str | None
    has_hard_stop: bool  # whether hard_stop() does anything (a ROS 2 base: only with a hard-stop topic)

    def graph_tokens(self, zid: str) -> list[str]:
        """Liveliness tokens that announce the driver's endpoints to the base's
        own discovery (ROS 2's graph) for the session ``zid``; held while the
        node runs."""

    def drive(self, target: tuple[float, float, float], dt: float, wall: float) -> Odometry | WireSample | None:
        """Move toward ``target`` (body frame) for ``dt`` seconds: the base's
        odometry when the driver knows it at once (a simulated base; None when
        its odometry sends nothing this step), or the sample to send to the base."""

    def feedback(self, payload: bytes, attachment: bytes | None) -> Odometry:
        """The base's own report, decoded; raises InputRejected (or any
        exception: an undecodable sample) when it must be dropped."""

    def hard_stop(self, engaged: bool) -> WireSample | None:
        """Engage (True) or release the base's own stop, beyond a zero command:
        its brakes, or an output the integrator wires to the drives' stop.
        The base bridge asks it when a standstill check fails, and releases
        it with the operator's release. The sample to send, if any."""

    def pose(self) -> Odometry | None:
        """The latest known pose and velocity (None before the first), for diagnostics."""
