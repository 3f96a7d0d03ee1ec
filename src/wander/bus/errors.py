"""The two ways an input is refused, each with a code to act on (never a
sentence to match)."""

from __future__ import annotations

import enum


class RejectKind(str, enum.Enum):
    """The diagnostics counter a dropped input goes to."""

    INVALID = "invalid"  # schema, NaN/inf, out of range
    STALE = "stale"  # stamp not after the last accepted one


class ErrorCode(str, enum.Enum):
    """Why a request was refused; travels in every error reply (``Rejection``)."""

    INVALID_REQUEST = "invalid_request"  # the payload does not parse or is out of range
    REFUSED = "refused"  # valid, but not now or not here (e-stop engaged, no session, ...)
    NOT_FOUND = "not_found"  # it names something that does not exist (a profile)
    FORBIDDEN = "forbidden"  # not asked the way this service answers (a wildcard query)
    UPSTREAM_UNREACHABLE = "upstream_unreachable"  # a service this one needed did not answer: retry
    INTERNAL = "internal"  # a bug in the service


class InputRejected(Exception):
    """A message that must not be acted on."""

    def __init__(self, kind: RejectKind, reason: str):
        super().__init__(reason)
        self.kind = RejectKind(kind)
        self.reason = reason


class RequestRejected(Exception):
    """A request (parameter change, release, tare...) refused with a reason."""

    def __init__(self, reason: str, field: str | None = None, code: ErrorCode = ErrorCode.REFUSED):
        super().__init__(reason)
        self.reason = reason
        self.field = field
        self.code = ErrorCode(code)

    @property
    def retryable(self) -> bool:
        return self.code is ErrorCode.UPSTREAM_UNREACHABLE
