"""The evaluation protocol driven from the page: ``consoles.protocol.run_protocol``
on a thread of its own, its two questions (the trial has ended; the NASA-TLX
of the condition) answered by the page instead of a terminal.

Everything the protocol writes (its ``.jsonl`` log, fsync'ed step by step,
and the summary) is written by ``run_protocol`` itself, so a protocol run
from the page is stored as one run from ``wander protocol``.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Callable

from wander.bus.errors import RequestRejected
from wander.bus.session import Unreachable
from wander.consoles.protocol import pbo_from_profiles, run_protocol
from wander.consoles.web.core import Refused, number, parse_start

# How often a waiting protocol thread looks at the console's stop.
WAIT_S = 0.2


class ProtocolRun:
    def __init__(self, session, keys, cfg, stop: threading.Event, changed: Callable[[], None]):
        self.session, self.keys, self.cfg, self.stop, self._changed = session, keys, cfg, stop, changed
        self.lock = threading.Lock()
        self.thread: threading.Thread | None = None
        self.subject: str | None = None
        self.order: list[str] = []
        self.current: str | None = None
        self.phase = "idle"  # idle, walking, tlx, done, stopped
        self.done: list[str] = []
        self.messages: list[str] = []
        self._trial_done = threading.Event()
        self._tlx: dict[str, int] | None = None
        self._tlx_ready = threading.Event()

    def view(self) -> dict:
        with self.lock:
            return {"subject": self.subject, "order": list(self.order), "current": self.current, "phase": self.phase,
                    "done": list(self.done), "messages": self.messages[-6:]}

    def _say(self, text: str) -> None:
        with self.lock:
            self.messages.append(text.strip())
            if text.startswith("subject ") and ": order " in text:
                self.order = text.split(": order ", 1)[1].split(" (")[0].split(" -> ")
        self._changed()

    def _phase(self, phase: str, cond: str | None) -> None:
        with self.lock:
            if self.current and self.current != cond and self.current not in self.done:
                self.done.append(self.current)
            self.phase, self.current = phase, cond
        self._changed()

    def start(self, msg: dict) -> str:
        if self.thread is not None and self.thread.is_alive():
            raise Refused(f"the protocol for {self.subject} is running ({self.current}, {self.phase})")
        a = parse_start(msg)
        pbo = msg.get("pbo")
        if pbo:
            values = tuple(map(number, pbo)) if isinstance(pbo, list) and len(pbo) == 2 else (None,)
            if None in values:
                raise Refused("PBO parameters: M and D must be numbers")
            pbo = values
            if not all(math.isfinite(v) and v > 0 for v in pbo):
                raise Refused("PBO parameters: M and D must be above 0")
        else:
            pbo = pbo_from_profiles(self.session, self.keys, a["subject"])  # its refusal names the subject
        with self.lock:
            self.subject, self.order, self.current, self.phase = a["subject"], [], None, "starting"
            self.done, self.messages = [], []
        self._trial_done.clear()
        self._tlx_ready.clear()
        folder = Path(self.cfg.optimizer.data_dir) / "protocol"

        def run() -> None:
            try:
                run_protocol(self.session, self.keys, a["subject"], a["mass"], a["height"], pbo, folder, None,
                             self._walk, self._ask_tlx, self._say)
                self._phase("done", None)
            except KeyboardInterrupt:  # the console stopped; run_protocol said what was kept
                self._phase("stopped", self.current)
            except (RequestRejected, Unreachable, ValueError, OSError) as exc:
                # a thread that ends says why, never silently (a bad name, a full disk)
                self._say(f"the protocol stopped: {getattr(exc, 'reason', exc)}")
                self._phase("stopped", self.current)

        self.thread = threading.Thread(target=run, name="console-protocol", daemon=True)
        self.thread.start()
        return f"protocol for {a['subject']} started (PBO: M = {pbo[0]:.1f} kg, D = {pbo[1]:.1f} N s/m)"

    def _wait(self, event: threading.Event) -> None:
        while not event.wait(WAIT_S):
            if self.stop.is_set():
                raise KeyboardInterrupt

    def _walk(self, cond: str) -> None:
        self._phase("walking", cond)
        self._wait(self._trial_done)
        self._trial_done.clear()

    def _ask_tlx(self, cond: str) -> dict[str, int]:
        self._phase("tlx", cond)
        self._wait(self._tlx_ready)
        self._tlx_ready.clear()
        scores, self._tlx = self._tlx, None
        return scores

    def trial_done(self) -> str:
        with self.lock:
            phase, cond = self.phase, self.current
        if phase != "walking":
            raise Refused(f"no trial is being walked (the protocol is {phase})")
        self._trial_done.set()
        return f"{cond}: trial ended; enter the NASA-TLX"

    def tlx(self, scores: dict[str, int]) -> str:
        with self.lock:
            phase, cond = self.phase, self.current
        if phase != "tlx":
            raise Refused(f"no NASA-TLX is asked now (the protocol is {phase})")
        self._tlx = scores
        self._tlx_ready.set()
        return f"{cond}: NASA-TLX stored"

    def close(self) -> None:
        if self.thread is not None:
            self.thread.join(2.0)
