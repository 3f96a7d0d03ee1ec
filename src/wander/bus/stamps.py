"""Time from message stamps, bounded against the receiver's clock: one rule
for every control input (the controller's wrenches, the base bridge's
commands)."""

from __future__ import annotations

from dataclasses import dataclass

from wander.bus.errors import InputRejected, RejectKind
from wander.bus.messages import STAMP_MAX


@dataclass(frozen=True)
class StampBounds:
    max_age_s: float  # older is stale
    max_skew_s: float  # further ahead of the receiver's clock is invalid
    max_jump_s: float  # further ahead of the stream than the receiver's clock advanced is invalid


def check_stamp(what: str, stamp: float, wall: float, last: tuple[float, float] | None, b: StampBounds) -> None:
    """Raise InputRejected unless ``stamp`` (received at the wall time
    ``wall``) is fresh, not in the future, after the last accepted stamp and
    not jumping ahead of its stream. ``last``: (stamp, wall) of the last
    accepted one. The jump is the last one's latency minus this one's: with
    ages bounded, one stream on one clock never jumps by more than the age
    bound; a stream stamped ahead does."""
    if not 0.0 < stamp < STAMP_MAX:  # a message's own rule, for a stamp handed over as a number (NaN too)
        raise InputRejected(RejectKind.INVALID, f"{what} stamp {stamp!r} is no clock's")
    if stamp > wall + b.max_skew_s:
        raise InputRejected(RejectKind.INVALID, f"{what} stamp {stamp - wall:.3f} s in the future")
    if wall - stamp > b.max_age_s:
        raise InputRejected(RejectKind.STALE, f"{what} {1e3 * (wall - stamp):.0f} ms old (> {1e3 * b.max_age_s:g} ms)")
    if last is None:
        return
    last_stamp, last_wall = last
    if stamp <= last_stamp:
        raise InputRejected(RejectKind.STALE, f"{what} stamp not after the last one")
    jump = (stamp - last_stamp) - (wall - last_wall)
    if jump > b.max_jump_s:
        raise InputRejected(RejectKind.INVALID, f"{what} stamp jumps {1e3 * jump:.0f} ms ahead of the stream "
                                                "(a second source?)")
