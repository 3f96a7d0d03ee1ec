"""The recorder's rules, pure (no Zenoh, no files, no clock): how lost
samples are found from each key's ``seq``, and which messages also become
events on the recording's /events channel. The node feeds them what it
receives while a recording is open and writes what they return."""

from __future__ import annotations

import json
import re

# Every stamped message has a top-level seq: a scan in C, not a parse.
_SEQ = re.compile(rb'"seq":(\d+)')


class GapCount:
    """Samples lost on the bus, found from gaps in each key's ``seq``: in
    the open (or the last) recording, which ``record stop`` reports, and
    since the service started, which its statistics show."""

    def __init__(self) -> None:
        self.recording = 0
        self.total = 0
        self._last: dict[str, int] = {}

    def start_recording(self) -> None:
        """A new recording: the streams' seq before it are no gap in it."""
        self._last.clear()
        self.recording = 0

    def see(self, key: str, payload: bytes) -> int:
        """The samples of ``key`` lost just before this one (0 for a message
        without a seq, the first of its key, or one older than the newest)."""
        m = _SEQ.search(payload)
        if m is None:
            return 0
        seq = int(m.group(1))
        last = self._last.get(key)
        lost = seq - last - 1 if last is not None and seq > last + 1 else 0
        self.recording += lost
        self.total += lost
        if last is None or seq > last:
            self._last[key] = seq
        return lost


class AutoEvents:
    """E-stops, their releases and each new answer of a tuning session also
    go to /events, where a study looks for them: (kind, detail, stamp)."""

    def __init__(self, estop: str, estop_released: str, session_state: str) -> None:
        self.estop, self.estop_released, self.session_state = estop, estop_released, session_state
        self._answers_seen: dict[str, int] = {}  # per session: its answers already marked

    def events(self, key: str, payload: bytes) -> list[tuple[str, dict, float | None]]:
        """The events one received message makes (raises on a payload that is not JSON)."""
        if key in (self.estop, self.estop_released):
            doc = json.loads(payload)
            return [("estop" if key == self.estop else "estop_release", doc, doc.get("stamp"))]
        if key == self.session_state:
            doc = json.loads(payload)
            answers, session = doc.get("answers", []), doc.get("session_id")
            if len(answers) > self._answers_seen.get(session, 0):
                self._answers_seen[session] = len(answers)
                return [("answer", {"session_id": session, **answers[-1]}, doc.get("stamp"))]
        return []
