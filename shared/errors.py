"""The two ways an input is refused."""


class InputRejected(Exception):
    """A message that must not be acted on. ``kind`` is the diagnostics
    counter it goes to: "invalid" (schema, NaN/inf, out of range) or "stale"
    (stamp not after the last accepted one)."""

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind
        self.reason = reason


class RequestRejected(Exception):
    """A request (parameter change, release, tare...) refused with a reason."""

    def __init__(self, reason: str, field: str | None = None):
        super().__init__(reason)
        self.reason = reason
        self.field = field
