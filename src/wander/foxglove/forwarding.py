"""The Foxglove bridge's forwarding rules, pure (no Zenoh, no Foxglove
server, no clock): which bus samples become a Foxglove channel and under
which schema, the time each is logged at, which are decimated away, and
which also feed the bridge's parameters and the odometry's standard
messages. The node feeds it each sample with the time it came and does what
it says."""

from __future__ import annotations

from dataclasses import dataclass

from wander.bus.schemas import channel_schema, key_suffix, leading_stamp
from wander.foxglove.decimation import Decimator, rate_for

# A message stamp is trusted as the log time only inside this range (s since
# the epoch; the upper bound is the year 2099): a zero or absurd stamp
# would put a sample decades away on Foxglove's timeline.
PLAUSIBLE_STAMP_S = (0.0, 4.1e9)


@dataclass(frozen=True)
class Forward:
    """What to do with one sample of a key of ours."""
    schema: tuple[str, dict]  # its channel's (name, JSON Schema)
    log_ns: int  # its time on Foxglove's timeline
    send: bool  # False: decimated away (the viewer's rate for its channel)
    params: bool  # the admittance parameters: the Parameters panel follows them
    odom: bool  # also sent as PoseInFrame, FrameTransform and the path


class Forwarding:
    """Per-key schemas and decimators, made on a key's first sample."""

    def __init__(self, prefix: str, params_key: str, odom_key: str, max_hz: dict[str, float],
                 default_max_hz: float | None):
        self.prefix, self.params_key, self.odom_key = prefix, params_key, odom_key
        self.max_hz, self.default_max_hz = max_hz, default_max_hz
        self._schemas: dict[str, tuple[str, dict] | None] = {}
        self.decimators: dict[str, Decimator] = {}
        self.forwarded = 0

    def schema(self, key: str) -> tuple[str, dict] | None:
        """(schema name, JSON Schema) of a key's channel; None for a key that
        is not ours (a foreign key has no schema to show it by)."""
        if key not in self._schemas:
            self._schemas[key] = channel_schema(key, self.prefix)
            suffix = key_suffix(key, self.prefix) or key
            self.decimators[key] = Decimator(rate_for(suffix, self.max_hz, self.default_max_hz))
        return self._schemas[key]

    def route(self, key: str, payload: bytes, now_s: float) -> Forward | None:
        """The sample's fate; None for a key that is not ours. Its log time is
        its own stamp where plausible, else the time it came (``now_s``)."""
        schema = self.schema(key)
        if schema is None:
            return None
        stamp = leading_stamp(payload)
        lo, hi = PLAUSIBLE_STAMP_S
        t = stamp if stamp is not None and lo < stamp < hi else now_s
        send = self.decimators[key].keep(t)
        self.forwarded += send
        return Forward(schema=schema, log_ns=int(t * 1e9), send=send, params=key == self.params_key,
                       odom=send and key == self.odom_key)


class PathThrottle:
    """The whole path is sent again at most every ``period_s`` of odometry
    stamps, and at once after a jump back in time (a replay that loops)."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self._sent_at: float | None = None

    def due(self, stamp: float, changed: bool) -> bool:
        last = self._sent_at
        if changed and (last is None or stamp < last or stamp - last >= self.period_s):
            self._sent_at = stamp
            return True
        return False
