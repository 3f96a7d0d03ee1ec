"""Per-channel decimation for a viewer: at most ``max_hz`` messages a second
of each channel, by the messages' own stamps, so a 1 kHz wrench reaches a
remote Foxglove at 50 Hz whatever the network does to the delivery times.

Pure: no I/O, no clock.
"""

from __future__ import annotations


class Decimator:
    """Keeps a message when its time reaches the next slot. Slots advance by
    the period from the previous slot, not from the kept message, so a
    1000 Hz stream with 50 Hz slots keeps 50 a second on average (not one in
    every 21 because of jitter), and never two closer than half a period
    (no burst after a late one); after a gap or a jump back in time (a new
    publisher, a replay that loops) the slots start again."""

    def __init__(self, max_hz: float | None):
        self.period = None if max_hz is None else 1.0 / max_hz
        self._due: float | None = None
        self._last: float | None = None
        self.kept = 0
        self.skipped = 0

    def keep(self, t: float) -> bool:
        if self.period is None:
            self.kept += 1
            return True
        due = self._due
        if due is None or t < due - 2 * self.period or t >= due + self.period:
            self._due = t + self.period  # first, after a gap, or after a jump back
        elif t >= due and t - self._last >= 0.5 * self.period:
            self._due = due + self.period
        else:
            self.skipped += 1
            return False
        self._last = t
        self.kept += 1
        return True


def rate_for(suffix: str, max_hz: dict[str, float], default_hz: float | None) -> float | None:
    """The configured rate of a key suffix (exact, then by the family's prefix ``diag/``)."""
    if suffix in max_hz:
        return max_hz[suffix]
    for pattern, hz in max_hz.items():
        if pattern.endswith("/*") and suffix.startswith(pattern[:-1]):
            return hz
    return default_hz
