"""Tuning sessions as an append-only event log.

A session is a JSON-lines file: one ``start`` event (subject, body, bounds,
hyperparameters, budget, seed, first point), then trials (``apply``: which
set the controller confirmed, when, with what parameters; ``trial_end``: when
and why it stopped; ``trial_discard``: a trial that does not count),
``answer`` (with its id and the two trials it judged) and ``undo`` events,
and ``finish`` or ``abandon``.

Trials are facts, not intentions: a trial starts when the controller
confirms the set and ends at the next change the controller confirms, at the
answer, at an e-stop or when the optimizer stops; an answer is taken only
once both sets of the open comparison have run ``min_trial_s``. A restart
discards the open comparison's trials (the person walks both again, and the
one that was running was interrupted), so no answer is ever about a window
that was not walked in full. The optimizer is never stored: it is rebuilt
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

from wander.names import check_subject
from wander.bus.errors import RequestRejected
from wander.bus.messages import AdmittanceParams, Trial
from wander.optimizer.preference_optimizer import Doubt, PreferenceOptimizer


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
    best: list[float] | None = None  # the best after this answer (set A of the next comparison)
    doubt: "Doubt | None" = None  # why that best is not the set this answer preferred
    time: float | None = None
    trials: dict = field(default_factory=dict)  # "A"/"B" -> Trial
    measured: dict = field(default_factory=dict)  # "A"/"B" -> the answerer's window measurement (a dict)


@dataclass
class TuningSession:
    """The replayed state of one session log."""

    path: Path
    start: dict
    optimizer: PreferenceOptimizer
    answers: list[Effective] = field(default_factory=list)
    seen_ids: set[str] = field(default_factory=set)
    trials: list[Trial] = field(default_factory=list)  # every trial of the session, oldest first
    finished: bool = False
    abandoned: bool = False

    # ----- creation and replay --------------------------------------------------------
    @classmethod
    def create(cls, folder: Path, subject: str, body_mass_kg: float, height_m: float, bounds, max_evals: int,
               seed: int, hyperparameters: dict, first_point: list[float] | None = None,
               request_id: str = "") -> "TuningSession":
        check_subject(subject)
        folder.mkdir(parents=True, exist_ok=True)
        session_id = time.strftime("%Y%m%d-%H%M%S") + "-" + uuid.uuid4().hex[:6]
        start = {
            "type": "start", "time": time.time(), "session_id": session_id, "subject": subject,
            "body_mass_kg": body_mass_kg, "height_m": height_m, "bounds": [list(map(float, b)) for b in bounds],
            "max_evals": max_evals, "seed": seed, "hyperparameters": hyperparameters, "first_point": first_point,
            "request_id": request_id,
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
        stack: list[dict] = []
        seen: set[str] = set()
        s = cls(path=Path(path), start=start, optimizer=cls._optimizer(start))
        by_id: dict[str, int] = {}
        for ev in events[1:]:
            kind = ev.get("type")
            if kind == "answer":
                stack.append(ev)
                seen.add(ev["answer_id"])
            elif kind == "undo" and stack:
                stack.pop()
            elif kind == "apply":
                by_id[ev["trial_id"]] = len(s.trials)
                s.trials.append(Trial(trial_id=ev["trial_id"], iteration=ev["iteration"], which=ev["which"],
                                      params=AdmittanceParams(**ev["params"]), applied_at=ev["applied_at"]))
            elif kind in ("trial_end", "trial_discard") and ev.get("trial_id") in by_id:
                i = by_id[ev["trial_id"]]
                t = s.trials[i]
                if kind == "trial_end" and t.ended_at is None:
                    s.trials[i] = t.model_copy(update={"ended_at": ev["ended_at"], "end_reason": ev["reason"]})
                elif kind == "trial_discard":
                    s.trials[i] = t.model_copy(update={"discarded": ev["reason"]})
            elif kind == "finish":
                s.finished = True
            elif kind == "abandon":
                s.abandoned = True
        s.seen_ids = seen
        for ev in stack:
            s._tell(ev["answer_id"], int(ev["pi"]), ev.get("time"),
                    {w: Trial(**t) for w, t in ev.get("trials", {}).items()}, ev.get("measured", {}))
        if s.optimizer.remaining:
            s.optimizer.ask()  # the pending candidate
        return s

    def _tell(self, answer_id: str, pi: int, at: float | None = None, trials: dict | None = None,
              measured: dict | None = None) -> None:
        opt = self.optimizer
        b = opt.ask()
        a, retest = opt.best, opt.retest
        opt.tell(pi)
        # The best after the answer, by the optimizer's one rule, and its reason when it is not the set preferred.
        self.answers.append(Effective(answer_id, pi, a.tolist(), b.tolist(), retest, opt.best.tolist(), opt.doubt, at,
                                      trials or {}, measured or {}))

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

    @property
    def closed(self) -> bool:
        return self.finished or self.abandoned

    def point(self, which: str) -> list[float]:
        if which == "A":
            return self.optimizer.best.tolist()
        cand = self.optimizer.candidate
        if cand is None:
            raise RequestRejected("no candidate left: every comparison is answered; finish the session")
        return cand.tolist()

    # ----- trials -------------------------------------------------------------------------
    @property
    def running(self) -> Trial | None:
        """The trial on the robot now, if it belongs to this session and runs."""
        t = self.trials[-1] if self.trials else None
        return t if t is not None and t.ended_at is None and t.discarded is None else None

    def open_trials(self) -> list[Trial]:
        """The open comparison's trials that count, oldest first."""
        return [t for t in self.trials if t.iteration == self.iteration and t.discarded is None]

    def judged(self, now: float, min_trial_s: float) -> tuple[dict[str, Trial], list[str]]:
        """For A and B, the latest trial of the open comparison that ran at
        least ``min_trial_s``; and, for a set without one, what it still needs."""
        out, missing = {}, []
        for which in ("A", "B"):
            mine = [t for t in self.open_trials() if t.which == which]
            done = [t for t in mine if t.ran_s(now) >= min_trial_s]
            if done:
                out[which] = done[-1]
            elif mine:
                ran = mine[-1].ran_s(now)
                missing.append(f"set {which} still needs {min_trial_s - ran:.1f} s (it ran {ran:.1f} s of "
                               f"{min_trial_s:g} s)")
            else:
                missing.append(f"set {which} has not run in this comparison (at least {min_trial_s:g} s)")
        return out, missing

    def _end(self, ended_at: float, reason: str) -> Trial | None:
        t = self.running
        if t is None:
            return None
        _append(self.path, {"type": "trial_end", "time": time.time(), "trial_id": t.trial_id, "ended_at": ended_at,
                            "reason": reason})
        self.trials[-1] = t.model_copy(update={"ended_at": ended_at, "end_reason": reason})
        return self.trials[-1]

    def end_trial(self, ended_at: float, reason: str) -> Trial | None:
        """The running trial stops (the controller changed its parameters, an
        e-stop, the service stopping); None when nothing ran."""
        return self._end(ended_at, reason)

    def record_apply(self, which: str, params: AdmittanceParams, applied_at: float) -> Trial:
        """A set the controller confirmed at ``applied_at``: the running trial
        ends there and a new one starts."""
        self._require_open()
        self._end(applied_at, f"set {which} applied")
        t = Trial(trial_id=uuid.uuid4().hex[:12], iteration=self.iteration, which=which, params=params,
                  applied_at=applied_at)
        _append(self.path, {"type": "apply", "time": time.time(), "trial_id": t.trial_id, "iteration": t.iteration,
                            "which": which, "params": params.model_dump(), "applied_at": applied_at})
        self.trials.append(t)
        return t

    def discard_open(self, reason: str) -> list[Trial]:
        """Discard the open comparison's trials (at a restart: the one running
        was interrupted, the others are walked again): returns them."""
        gone = self.open_trials()
        for t in gone:
            _append(self.path, {"type": "trial_discard", "time": time.time(), "trial_id": t.trial_id,
                                "reason": reason})
        ids = {t.trial_id for t in gone}
        self.trials = [t.model_copy(update={"discarded": reason}) if t.trial_id in ids else t for t in self.trials]
        return gone

    # ----- events -------------------------------------------------------------------------
    def _require_open(self) -> None:
        if self.finished:
            raise RequestRejected(f"session {self.session_id} is finished")
        if self.abandoned:
            raise RequestRejected(f"session {self.session_id} was abandoned")

    def answer(self, answer_id: str, iteration: int, pi: int, now: float, min_trial_s: float,
               measured: dict | None = None) -> bool:
        """Apply an answer once, if both sets of the comparison ran at least
        ``min_trial_s``. Returns False (and changes nothing) for an id already
        seen, so a retried request is harmless."""
        if answer_id in self.seen_ids:
            return False
        self._require_open()
        if iteration != self.iteration + 1:
            raise RequestRejected(f"this answers comparison {iteration}, but comparison {self.iteration + 1} is open")
        if self.optimizer.candidate is None:
            raise RequestRejected("every comparison is answered; finish the session")
        judged, missing = self.judged(now, min_trial_s)
        if missing:
            raise RequestRejected(f"comparison {iteration} cannot be answered yet: " + "; ".join(missing))
        # the answer ends the trial it interrupts: the next comparison starts from nothing
        if self.running is not None and self.running.iteration == self.iteration:
            ended = self._end(now, "answered")
            judged = {w: (ended if t.trial_id == ended.trial_id else t) for w, t in judged.items()}
        trials = {w: t.model_dump() for w, t in judged.items()}
        _append(self.path, {"type": "answer", "time": now, "answer_id": answer_id, "iteration": iteration, "pi": pi,
                            "trials": trials, "measured": measured or {}})
        self.seen_ids.add(answer_id)
        self._tell(answer_id, pi, now, judged, measured or {})
        if self.optimizer.remaining:
            self.optimizer.ask()
        return True

    def undo(self) -> None:
        self._require_open()
        if not self.answers:
            raise RequestRejected("there is no answer to undo")
        _append(self.path, {"type": "undo", "time": time.time(), "answer_id": self.answers[-1].answer_id})
        # The next comparison's trials were of a candidate that the undone answer chose.
        for t in self.trials:
            if t.iteration >= self.iteration and t.discarded is None:
                _append(self.path, {"type": "trial_discard", "time": time.time(), "trial_id": t.trial_id,
                                    "reason": "its comparison was undone"})
        replayed = TuningSession.replay(self.path)
        self.__dict__.update(replayed.__dict__)

    def finish(self) -> list[float]:
        self._require_open()
        self._end(time.time(), "session finished")
        best = self.optimizer.best.tolist()
        _append(self.path, {"type": "finish", "time": time.time(), "best": best})
        self.finished = True
        return best

    def abandon(self) -> None:
        """Close the session without a result: no profile is written."""
        self._require_open()
        self._end(time.time(), "session abandoned")
        _append(self.path, {"type": "abandon", "time": time.time(), "answered": self.iteration})
        self.abandoned = True


def latest_open_session(folder: Path) -> Path | None:
    """The newest session log without a finish event, for resuming."""
    if not folder.exists():
        return None
    for path in sorted(folder.glob("*.jsonl"), reverse=True):
        events = read_events(path)
        if events and events[0].get("type") == "start" and not any(e.get("type") in ("finish", "abandon")
                                                                      for e in events):
            return path
    return None
