"""How much one page may ask, and one e-stop for many: pure (the caller
passes the time), so the rules are tested without a browser or a bus."""

from __future__ import annotations

import ipaddress
import threading
from concurrent.futures import Future
from typing import Callable

# Per page: a person presses a few buttons a second; a burst is a double
# click or a reconnect. Beyond it a request is refused (an e-stop is never
# refused: it joins the one in progress).
PAGE_RATE_HZ = 10.0
PAGE_BURST = 20
# A page that went past its rate is flooding until it has kept to it this
# long: its e-stops meanwhile join its last engage instead of engaging again,
# so a backlog read after an operator's release cannot latch the robot anew.
FLOOD_HOLD_S = 2.0


class TokenBucket:
    """``take(now)``: True while the page is within its rate."""

    def __init__(self, rate_hz: float = PAGE_RATE_HZ, burst: int = PAGE_BURST):
        self.rate, self.burst = rate_hz, float(burst)
        self.tokens, self.at = float(burst), None

    def take(self, now: float) -> bool:
        if self.at is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.at) * self.rate)
        self.at = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class Coalesced:
    """One confirmed engage at a time, whoever asks: a request while one is
    in progress joins it (the same future, the same outcome) instead of
    queueing another, so a burst of thousands is one engage, and a release
    or a status query never waits behind them."""

    def __init__(self, start: Callable[[Callable[[], object]], Future]):
        self._start = start  # runs the action on a worker, returns its future
        self._lock = threading.Lock()
        self._running: Future | None = None
        self.started = self.joined = 0

    def run(self, action: Callable[[], object]) -> tuple[Future, bool]:
        """The engage's future, and whether this request joined one in progress."""
        with self._lock:
            if self._running is not None and not self._running.done():
                self.joined += 1
                return self._running, True
            self.started += 1
            self._running = self._start(action)
            return self._running, False


# Names any console answers to; the configured host and console.allowed_hosts
# are added. An address (10.0.0.5, [::1]) is always served: a page reached by
# an address is of that origin, which no rebound name can take.
LOCAL_NAMES = ("localhost",)


def allowed_hosts(cc, hostname: str | None = None) -> frozenset[str]:
    """The host names a page may use for this console (lower case)."""
    import socket

    names = set(LOCAL_NAMES) | {h.lower() for h in cc.allowed_hosts}
    if cc.host not in ("0.0.0.0", "::", ""):
        names.add(cc.host.lower())
    own = hostname if hostname is not None else socket.gethostname()
    if own:
        names |= {own.lower(), f"{own.lower()}.local"}
    return frozenset(names)


def host_allowed(host_header: str | None, allowed: frozenset[str]) -> bool:
    """Whether a request's Host (name or address, with or without a port)
    is one this console serves; an empty one is refused (aiohttp puts this
    computer's name where a request has none)."""
    if not host_header:
        return False
    host = host_header.strip().lower()
    if host.startswith("["):  # [::1]:8080
        name = host[1:host.find("]")] if "]" in host else host
    else:
        name = host.rsplit(":", 1)[0] if host.count(":") == 1 else host
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return name.rstrip(".") in allowed
