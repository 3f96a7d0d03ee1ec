"""The tuning console for a lab workstation: ``wander tune``.

It talks to the optimizer service only (which talks to the robot), so it can
run anywhere on the lab network. Answers carry an id, so a retried request
after a lost reply is never counted twice.

Interactive keys: a / b put set A (the best) / B (the candidate) on the
robot; 1 A better, 2 the same, 3 B better; u undo; p pause (e-stop, robot to
rest) and r resume (release); f finish (after the last comparison); q quit
(the session is kept and resumes next time).
"""

from __future__ import annotations

import select
import sys
import termios
import time
import tty
import uuid
from pathlib import Path
from typing import Callable, Iterator

from wander.bus.errors import RequestRejected
from wander.bus.messages import (
    Answer,
    ApplySet,
    SessionStart,
    SessionState,
    SurrogateGrid,
)
from wander.bus.session import Unreachable, request
from wander.consoles.robot import Outcome, engage_estop, release_estop

KEYS_HELP = "[a/b] set A/B  [1] A better  [2] same  [3] B better  [u] undo  [p] pause  [r] resume  [f] finish  [q] quit"
# pi(B, A) for each answer key
ANSWER_KEYS = {"1": 1, "2": 0, "3": -1}
ANSWER_WORDS = {"a": 1, "+1": 1, "1": 1, "same": 0, "0": 0, "b": -1, "-1": -1}


def parse_answers(text: str) -> list[int]:
    """A scripted answers file: one per line, A / same / B (or +1 / 0 / -1)."""
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        word = line.split("#")[0].strip().lower()
        if not word:
            continue
        if word not in ANSWER_WORDS:
            raise ValueError(f"line {n}: {line.strip()!r} is not A, same, B, +1, 0 or -1")
        out.append(ANSWER_WORDS[word])
    return out


def fmt(p) -> str:
    return "-" if p is None else f"M={p.M:6.2f} kg  D={p.D:6.2f} Ns/m"


class TuningConsole:
    def __init__(self, session, keys, cfg, out: Callable[[str], None] = print):
        self.z, self.keys, self.cfg, self.out = session, keys, cfg, out

    def _q(self, key, payload, model, timeout=None):
        """A request, retried with the same payload while the service is
        unreachable (a Wi-Fi drop): answers carry their id, so a retry of one
        that did arrive is not applied twice."""
        deadline = time.monotonic() + self.cfg.optimizer.console_retry_s
        while True:
            try:
                return request(self.z, key, payload, model, timeout_s=timeout or self.cfg.optimizer.apply_timeout_s + 2.0)
            except (Unreachable, RequestRejected) as exc:
                # the optimizer itself unreachable, or it could not reach the robot
                transient = isinstance(exc, Unreachable) or exc.retryable
                if not transient or time.monotonic() >= deadline:
                    raise
                self.out(f"  (no reply: {getattr(exc, 'reason', exc)}; retrying)")
                time.sleep(1.0)

    def status(self) -> SessionState:
        return self._q(self.keys.session_status, None, SessionState)

    def start(self, subject: str, mass: float, height: float, max_evals: int, seed: int, use_prior: bool) -> SessionState:
        st = self.status()
        if st.session_id and not st.finished:
            if st.subject != subject:
                raise RequestRejected(f"session {st.session_id} for {st.subject} is open; finish it first")
            self.out(f"resuming session {st.session_id} for {subject}: {st.iteration} of {st.max_comparisons} answered")
            return st
        req = SessionStart(subject=subject, body_mass_kg=mass, height_m=height, max_evals=max_evals, seed=seed,
                           use_prior=use_prior)
        st = self._q(self.keys.session_start, req, SessionState)
        self.out(f"session {st.session_id} started for {subject}: {st.max_comparisons} comparisons")
        return st

    def apply(self, which: str) -> SessionState:
        return self._q(self.keys.session_apply, ApplySet(which=which), SessionState)

    def answer(self, st: SessionState, pi: int) -> SessionState:
        return self._q(self.keys.session_answer,
                       Answer(answer_id=uuid.uuid4().hex, iteration=st.iteration + 1, pi=pi), SessionState)

    def undo(self) -> SessionState:
        return self._q(self.keys.session_undo, None, SessionState)

    def finish(self) -> SessionState:
        return self._q(self.keys.session_finish, None, SessionState)

    def pause(self) -> Outcome:
        """The e-stop, confirmed by both latches (or the outcome says who failed)."""
        return engage_estop(self.z, self.keys, "tuning console", "pause")

    def resume(self) -> Outcome:
        return release_estop(self.z, self.keys, "tuning console", "resume")

    def picture(self, path: Path) -> Path:
        from wander.consoles.plots import surrogate_png

        grid = self._q(self.keys.session_surrogate, None, SurrogateGrid, timeout=15.0)
        return surrogate_png(grid, path)

    # ----- scripted -----------------------------------------------------------------------
    def _trial(self, which: str) -> SessionState:
        st = self.apply(which)
        time.sleep(self.cfg.optimizer.settle_s + self.cfg.optimizer.trial_s + 0.1)
        return st

    def run_scripted(self, st: SessionState, answers: Iterator[int] | None) -> SessionState:
        """Answers from ``answers``, or (None) from the simulated subject on the bus."""
        total = st.max_comparisons
        started = time.monotonic()
        while st.iteration < total:
            k = st.iteration + 1
            self._trial("A")
            st = self._trial("B")
            if answers is None:
                st = self._wait_answer(k)
            else:
                try:
                    pi = next(answers)
                except StopIteration:
                    self.out("the answers file ran out; the session is kept open")
                    return st
                st = self.answer(st, pi)
            last = st.answers[-1]
            word = {1: "A better", 0: "same", -1: "B better"}[last.pi]
            bar = "#" * int(30 * st.iteration / total)
            self.out(f"[{bar:<30}] {st.iteration:2d}/{total}  A {fmt(last.a)} | B {fmt(last.b)}"
                     f"{' (re-test)' if last.retest else ''} -> {word:8s} "
                     f"best {fmt(st.a)}  ({time.monotonic() - started:5.1f} s)")
        return st

    def _wait_answer(self, k: int) -> SessionState:
        deadline = time.monotonic() + self.cfg.optimizer.answer_timeout_s
        while time.monotonic() < deadline:
            st = self.status()
            if st.iteration >= k:
                return st
            time.sleep(0.2)
        raise RequestRejected(f"no answer to comparison {k} within {self.cfg.optimizer.answer_timeout_s:g} s "
                              "(is the simulated subject running?)")

    # ----- interactive ------------------------------------------------------------------------
    def run_interactive(self, st: SessionState) -> SessionState:
        self.out(KEYS_HELP)
        fd = sys.stdin.fileno()
        old = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        last_line = ""
        try:
            while True:
                line = self._status_line(st)
                if line != last_line:
                    print("\r" + line + " " * 4, end="", flush=True)
                    last_line = line
                ready, _, _ = select.select([sys.stdin], [], [], 0.5)
                if not ready:
                    st = self.status()
                    continue
                key = sys.stdin.read(1).lower()
                try:
                    st = self._key(key, st)
                except (RequestRejected, Unreachable) as exc:
                    print(f"\n  REFUSED: {getattr(exc, 'reason', exc)}")
                if key == "q" or st.finished:
                    print()
                    return st
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

    def _key(self, key: str, st: SessionState) -> SessionState:
        if key in ("a", "b"):
            return self.apply(key.upper())
        if key in ANSWER_KEYS:
            if st.active is None:
                raise RequestRejected("try both sets first (keys a and b)")
            st = self.answer(st, ANSWER_KEYS[key])
            print(f"\n  answered comparison {st.iteration}; next candidate B: {fmt(st.b)}"
                  f"{' (a re-test of a set already tried)' if st.retest else ''}")
            return st
        if key == "u":
            st = self.undo()
            print(f"\n  undone; comparison {st.iteration + 1} is open again")
            return st
        if key == "p":
            outcome = self.pause()
            print(f"\n  paused: {outcome.describe()}")
            return st
        if key == "r":
            outcome = self.resume()
            print(f"\n  resumed: {outcome.describe()}")
            return st
        if key == "f":
            if st.iteration < st.max_comparisons:
                raise RequestRejected(f"{st.max_comparisons - st.iteration} comparisons are still open")
            return self.finish()
        return st

    def _status_line(self, st: SessionState) -> str:
        on = "" if st.active_since is None else f" for {time.time() - st.active_since:4.0f} s"
        active = st.active or "-"
        shown = st.a if st.active == "A" else st.b if st.active == "B" else None
        retest = " (re-test)" if st.retest else ""
        return (f"comparison {min(st.iteration + 1, st.max_comparisons)}/{st.max_comparisons}{retest}  "
                f"on robot: {active} {fmt(shown)}{on}  | answered {st.iteration}")
