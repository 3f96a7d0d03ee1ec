"""Tuning sessions as an append-only event log.

A session is a JSON-lines file: one ``start`` event (subject, body, bounds,
hyperparameters, budget, seed, first point), then ``apply`` (which set went
on the robot, when, with what parameters), ``answer`` (with its id) and
``undo`` events, and ``finish``. The optimizer is never stored: it is rebuilt
by replaying the effective answers on a fresh optimizer with the same seed,
which proposes the same points (``PreferenceOptimizer`` is deterministic), so
a killed service resumes exactly where it was. Every event is flushed and
fsync'ed before the request that caused it is answered, so an acknowledged
answer survives a crash, and an answer id seen before is never applied twice.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wander.bus.errors import RequestRejected
from wander.optimizer.preference_optimizer import PreferenceOptimizer


def _append(path: Path, event: dict) -> None:
    with open(path, "a") as fh:
        fh.write(json.dumps(event) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_events(path: Path) -> list[dict]:
    """The log's events; a torn last line (a crash mid-write) is ignored."""
    events = []
    for line in Path(path).read_text().splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return events


@dataclass
class Effective:
    answer_id: str
    pi: int
    a: list[float]
    b: list[float]
    retest: bool = False


@dataclass
class TuningSession:
    """The replayed state of one session log."""

    path: Path
    start: dict
    optimizer: PreferenceOptimizer
    answers: list[Effective] = field(default_factory=list)
    seen_ids: set[str] = field(default_factory=set)
    active: str | None = None
    active_since: float | None = None
    finished: bool = False

    # ----- creation and replay --------------------------------------------------------
    @classmethod
    def create(cls, folder: Path, subject: str, body_mass_kg: float, height_m: float, bounds, max_evals: int,
               seed: int, hyperparameters: dict, first_point: list[float] | None = None) -> "TuningSession":
        folder.mkdir(parents=True, exist_ok=True)
        session_id = time.strftime("%Y%m%d-%H%M%S") + "-" + uuid.uuid4().hex[:6]
        start = {
            "type": "start", "time": time.time(), "session_id": session_id, "subject": subject,
            "body_mass_kg": body_mass_kg, "height_m": height_m, "bounds": [list(map(float, b)) for b in bounds],
            "max_evals": max_evals, "seed": seed, "hyperparameters": hyperparameters, "first_point": first_point,
        }
        path = folder / f"{session_id}.jsonl"
        cls._optimizer(start)  # refuse bad hyperparameters before anything is written
        _append(path, start)
        return cls.replay(path)

    @staticmethod
    def _optimizer(start: dict) -> PreferenceOptimizer:
        opt = PreferenceOptimizer(start["bounds"], max_evals=start["max_evals"], seed=start["seed"],
                                  **start["hyperparameters"])
        if start.get("first_point") is not None:
            # a population prior replaces the design's first point
            opt.design[0] = np.clip(opt.to_unit(start["first_point"]), 0.0, 1.0)
        return opt

    @classmethod
    def replay(cls, path: Path) -> "TuningSession":
        events = read_events(path)
        if not events or events[0].get("type") != "start":
            raise ValueError(f"{path} is not a session log (no start event)")
        start = events[0]
        stack: list[tuple[str, int]] = []
        seen: set[str] = set()
        s = cls(path=Path(path), start=start, optimizer=cls._optimizer(start))
        for ev in events[1:]:
            kind = ev.get("type")
            if kind == "answer":
                stack.append((ev["answer_id"], int(ev["pi"])))
                seen.add(ev["answer_id"])
            elif kind == "undo" and stack:
                stack.pop()
            elif kind == "apply":
                s.active, s.active_since = ev["which"], ev["time"]
            elif kind == "finish":
                s.finished = True
        s.seen_ids = seen
        for answer_id, pi in stack:
            s._tell(answer_id, pi)
        if s.optimizer.remaining:
            s.optimizer.ask()  # the pending candidate
        return s

    def _tell(self, answer_id: str, pi: int) -> None:
        opt = self.optimizer
        b = opt.ask()
        a, retest = opt.best, opt.retest
        opt.tell(pi)
        self.answers.append(Effective(answer_id, pi, a.tolist(), b.tolist(), retest))

    # ----- what the robot gets -----------------------------------------------------------
    @property
    def session_id(self) -> str:
        return self.start["session_id"]

    @property
    def iteration(self) -> int:
        return len(self.answers)

    @property
    def max_comparisons(self) -> int:
        return self.start["max_evals"] - 1

    def point(self, which: str) -> list[float]:
        if which == "A":
            return self.optimizer.best.tolist()
        cand = self.optimizer.candidate
        if cand is None:
            raise RequestRejected("no candidate left: every comparison is answered; finish the session")
        return cand.tolist()

    # ----- events -------------------------------------------------------------------------
    def _require_open(self) -> None:
        if self.finished:
            raise RequestRejected(f"session {self.session_id} is finished")

    def record_apply(self, which: str, params: dict) -> None:
        self._require_open()
        now = time.time()
        _append(self.path, {"type": "apply", "time": now, "which": which, "params": params})
        self.active, self.active_since = which, now

    def answer(self, answer_id: str, iteration: int, pi: int) -> bool:
        """Apply an answer once. Returns False (and changes nothing) for an id
        already seen, so a retried request is harmless."""
        if answer_id in self.seen_ids:
            return False
        self._require_open()
        if iteration != self.iteration + 1:
            raise RequestRejected(f"this answers comparison {iteration}, but comparison {self.iteration + 1} is open")
        if self.optimizer.candidate is None:
            raise RequestRejected("every comparison is answered; finish the session")
        _append(self.path, {"type": "answer", "time": time.time(), "answer_id": answer_id,
                            "iteration": iteration, "pi": pi})
        self.seen_ids.add(answer_id)
        self._tell(answer_id, pi)
        if self.optimizer.remaining:
            self.optimizer.ask()
        return True

    def undo(self) -> None:
        self._require_open()
        if not self.answers:
            raise RequestRejected("there is no answer to undo")
        _append(self.path, {"type": "undo", "time": time.time(), "answer_id": self.answers[-1].answer_id})
        replayed = TuningSession.replay(self.path)
        self.__dict__.update(replayed.__dict__)

    def finish(self) -> list[float]:
        self._require_open()
        best = self.optimizer.best.tolist()
        _append(self.path, {"type": "finish", "time": time.time(), "best": best})
        self.finished = True
        return best


def latest_open_session(folder: Path) -> Path | None:
    """The newest session log without a finish event, for resuming."""
    if not folder.exists():
        return None
    for path in sorted(folder.glob("*.jsonl"), reverse=True):
        events = read_events(path)
        if events and events[0].get("type") == "start" and not any(e.get("type") == "finish" for e in events):
            return path
    return None
