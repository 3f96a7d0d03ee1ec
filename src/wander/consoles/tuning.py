"""The tuning console for a lab workstation: ``wander tune``.

It talks to the optimizer service only (which talks to the robot), so it can
run anywhere on the lab network. Answers carry an id, so a retried request
after a lost reply is never counted twice.

Interactive keys: a / b put set A (the best) / B (the candidate) on the
robot; 1 A better, 2 the same, 3 B better; u undo; p pause (e-stop, robot to
rest) and r resume (release); f finish (asks to confirm before the last
comparison); q quit (the session is kept and resumes next time).

What the console shows as "on robot" is what the optimizer recorded from the
controller's confirmation, never what was last asked for; an answer is
taken only once both sets of the comparison ran ``optimizer.min_trial_s``
(the optimizer says which set still needs how long).
"""

from __future__ import annotations

import os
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
    AnsweredComparison,
    Answer,
    ApplySet,
    SessionStart,
    SessionState,
    SurrogateGrid,
)
from wander.bus.session import Unreachable, request
from wander.consoles.robot import Outcome, engage_estop, release_estop

KEYS_HELP = "[a/b] set A/B  [1] A better  [2] same  [3] B better  [u] undo  [p] pause  [r] resume  [f] finish  [q] quit"
GRADED_KEYS_HELP = ("[a/b] set A/B  [1] A much better  [2] A better  [3] same  [4] B better  [5] B much better  "
                    "[u] undo  [p] pause  [r] resume  [f] finish  [q] quit")
ANSWER_WORD = {2: "A much better", 1: "A better", 0: "same", -1: "B better", -2: "B much better"}
# The scripted console holds a set this much past its measured window, so the
# window's last samples are in (bus latency) before the next switch.
HOLD_MARGIN_S = 0.2
# pi(B, A) for each answer key
ANSWER_KEYS = {"1": 1, "2": 0, "3": -1}
GRADED_ANSWER_KEYS = {"1": 2, "2": 1, "3": 0, "4": -1, "5": -2}  # wander tune --graded
ANSWER_WORDS = {"a": 1, "+1": 1, "1": 1, "same": 0, "0": 0, "b": -1, "-1": -1,
                "a+": 2, "+2": 2, "b+": -2, "-2": -2}


def parse_answers(text: str) -> list[int]:
    """A scripted answers file: one per line, A / same / B (or +1 / 0 / -1);
    graded, A+ / B+ (or +2 / -2) for much better."""
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        word = line.split("#")[0].strip().lower()
        if not word:
            continue
        if word not in ANSWER_WORDS:
            raise ValueError(f"line {n}: {line.strip()!r} is not A, same, B, A+, B+, +2, +1, 0, -1 or -2")
        out.append(ANSWER_WORDS[word])
    return out


def fmt(p) -> str:
    return "-" if p is None else f"M={p.M:6.2f} kg  D={p.D:6.2f} N s/m"


def fmt_full(p) -> str:
    """A whole parameter set, every value with its unit."""
    return (f"M = {p.M:.2f} kg, D = {p.D:.2f} N s/m, Jz = {p.Jz:.2f} kg m^2, Dz = {p.Dz:.2f} N m s/rad, "
            f"eta = {p.eta:g}")


def answer_line(e: AnsweredComparison, total: int, elapsed_s: float) -> str:
    """One answered comparison as the terminal shows it: the two sets, the
    answer, the best after it (that answer's own, not today's) and, when it is
    not the set just preferred, why."""
    bar = "#" * int(30 * e.iteration / total)
    best = e.best if e.best is not None else (e.b if e.pi < 0 else e.a)
    line = (f"[{bar:<30}] {e.iteration:2d}/{total}  A {fmt(e.a)} | B {fmt(e.b)}{' (re-test)' if e.retest else ''} "
            f"-> {ANSWER_WORD[e.pi]:8s} best {fmt(best)}  ({elapsed_s:5.1f} s)")
    return line + (f"\n    the optimizer {e.doubt}" if e.doubt else "")


def comparisons_table(st: SessionState) -> str:
    """Every answered comparison: the two sets, how long each ran, the answer
    and, when the answerer measured them, the effort and jerk of each window."""
    rows = ["  k | A: M [kg] D [N s/m] | ran [s] | B: M [kg] D [N s/m] | ran [s] | answer        | "
            "best after: M [kg] D [N s/m] | A effort [N] jerk [m/s^3] | B effort [N] jerk [m/s^3] | "
            "answered after B [s]",
            "----|---------------------|---------|---------------------|---------|---------------|"
            "------------------------------|---------------------------|---------------------------|"
            "---------------------"]
    for e in st.answers:
        cells = [f"{e.iteration:3d}"]
        for w, p in (("A", e.a), ("B", e.b)):
            t = e.trials.get(w)
            ran = "-" if t is None or t.ended_at is None else f"{t.ran_s(t.ended_at):7.1f}"
            cells += [f"{p.M:8.2f} {p.D:10.2f}", f"{ran:>7}"]
        cells.append(f"{ANSWER_WORD[e.pi]:<13}")
        best = e.best or (e.b if e.pi < 0 else e.a)
        # * : the optimizer doubted this answer (its reason is in the session's lines)
        cells.append(f"{best.M:11.2f} {best.D:14.2f} {'*' if e.doubt else ' '} ")
        for w in ("A", "B"):
            m = e.measured.get(w)
            cells.append("-".center(25) if m is None else f"{m.effort_n:12.1f} {m.jerk:12.3f}")
        tb = e.trials.get("B")
        cells.append("-" if tb is None or e.time is None else f"{e.time - tb.applied_at:.1f}")
        rows.append(" | ".join(cells))
    return "\n".join(rows)


class TuningConsole:
    def __init__(self, session, keys, cfg, out: Callable[[str], None] = print, graded: bool = False):
        self.z, self.keys, self.cfg, self.out = session, keys, cfg, out
        self.graded = graded  # five answers (much better, better, same) instead of three
        self.last: SessionState | None = None  # the latest state heard, for what Ctrl-C leaves behind

    def _q(self, key, payload, model, timeout=None):
        """A request, retried with the same payload while the service is
        unreachable (a Wi-Fi drop): answers carry their id, so a retry of one
        that did arrive is not applied twice."""
        deadline = time.monotonic() + self.cfg.optimizer.console_retry_s
        while True:
            try:
                reply = request(self.z, key, payload, model, timeout_s=timeout or self.cfg.optimizer.apply_timeout_s + 2.0)
                if isinstance(reply, SessionState):
                    self.last = reply
                return reply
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
        if st.session_id and not st.finished and not st.abandoned:
            if st.subject != subject:
                raise RequestRejected(f"session {st.session_id} for {st.subject} is open ({st.iteration} of "
                                      f"{st.max_comparisons} answered): resume it with wander tune --subject "
                                      f"{st.subject}, or close it without a result with wander tune --abandon")
            self.out(f"resuming session {st.session_id} for {subject}: {st.iteration} of {st.max_comparisons} answered"
                     f"; {self._resumed(st)}")
            return st
        req = SessionStart(subject=subject, body_mass_kg=mass, height_m=height, max_evals=max_evals, seed=seed,
                           use_prior=use_prior, request_id=uuid.uuid4().hex)
        st = self._q(self.keys.session_start, req, SessionState)
        self.out(f"session {st.session_id} started for {subject}: {st.max_comparisons} comparisons")
        return st

    def _resumed(self, st: SessionState) -> str:
        """What happens to the open comparison of a resumed session, as the
        scripted console and the optimizer will do it."""
        if st.iteration >= st.max_comparisons:
            return "every comparison is answered: it can be finished"
        need = self._needs(st)
        if not need:
            return f"comparison {st.iteration + 1}'s trials are kept: it is answered without walking them again"
        sets = " and ".join(need)
        return (f"comparison {st.iteration + 1} needs a trial of set{'s' if len(need) > 1 else ''} {sets} "
                f"(of at least {st.min_trial_s:g} s; none is kept) before its answer")

    def apply(self, which: str) -> SessionState:
        return self._q(self.keys.session_apply, ApplySet(which=which), SessionState)

    def answer(self, st: SessionState | None, pi: int, iteration: int | None = None,
               timeout: float | None = None) -> SessionState:
        """Answer the comparison after ``st``'s (or, given, comparison ``iteration``)."""
        k = st.iteration + 1 if iteration is None else iteration
        return self._q(self.keys.session_answer, Answer(answer_id=uuid.uuid4().hex, iteration=k, pi=pi),
                       SessionState, timeout=timeout)

    def undo(self) -> SessionState:
        return self._q(self.keys.session_undo, None, SessionState)

    def finish(self) -> SessionState:
        return self._q(self.keys.session_finish, None, SessionState)

    def abandon(self) -> SessionState:
        return self._q(self.keys.session_abandon, None, SessionState)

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
    def _hold_s(self, st: SessionState) -> float:
        """How long the scripted console keeps a set on: the measured window
        (settle_s + trial_s) and at least the optimizer's minimum trial time."""
        oc = self.cfg.optimizer
        return max(oc.settle_s + oc.trial_s, st.min_trial_s) + HOLD_MARGIN_S

    def _needs(self, st: SessionState) -> list[str]:
        """The sets of the open comparison without a trial of the minimum
        time, counting the one running as complete once it has run its hold."""
        out = []
        for which in ("A", "B"):
            mine = [t for t in st.trials if t.which == which]
            if not mine or (mine[-1].ended_at is not None and mine[-1].ran_s(0.0) < st.min_trial_s):
                out.append(which)
        return out

    def _run_set(self, which: str) -> SessionState:
        """Put ``which`` on the robot and keep it there for the hold, or until
        the trial ends otherwise (a restart, an e-stop): the state says."""
        st = self.apply(which)
        k = st.iteration
        mine = st.trials[-1].trial_id if st.trials else None
        deadline = time.monotonic() + self._hold_s(st)
        while time.monotonic() < deadline:
            time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
            st = self.status()
            if st.iteration != k:  # answered (or undone) while it ran
                return st
            if not any(t.trial_id == mine for t in st.trials):
                self.out(f"  the trial of set {which} was discarded: {st.note or 'the session changed'}; running again")
                return st
            if st.trials and st.trials[-1].trial_id == mine and st.trials[-1].ended_at is not None:
                t = st.trials[-1]
                self.out(f"  the trial of set {which} ended after {t.ran_s(0.0):.1f} s: {t.end_reason}")
                return st
        return st

    def run_scripted(self, st: SessionState, answers: Iterator[int] | None) -> SessionState:
        """Answers from ``answers``, or (None) from the simulated subject on the bus.
        Each comparison runs A then B for their hold; the answer comes after
        both; a comparison whose trials were lost (a restart) is run again."""
        total = st.max_comparisons
        started = time.monotonic()
        # Each answer's line once, by its id: a reply that left the optimizer
        # before the last answer (a slower status query) must not print it again.
        shown = {a.answer_id for a in st.answers}
        if st.note:
            self.out(f"  {st.note}")
        while True:
            for last in st.answers:  # a line for every answer, however it arrived
                if last.answer_id not in shown:
                    shown.add(last.answer_id)
                    self.out(answer_line(last, total, time.monotonic() - started))
            if st.iteration >= total:
                return st
            k = st.iteration + 1
            need = self._needs(st)
            if need:
                st = self._run_set(need[0])
                continue
            if answers is None:
                st = self._wait_answer(k)
                if st.iteration < k:
                    if not self._needs(st):  # no answer: the subject lost a window; walk both again
                        self.out(f"  no answer to comparison {k} within {self.cfg.optimizer.answer_timeout_s:g} s; "
                                 "running both sets again")
                        self._run_set("A")
                        st = self._run_set("B")
                    continue
            else:
                try:
                    pi = next(answers)
                except StopIteration:
                    self.out("the answers file ran out; the session is kept open")
                    return st
                st = self.answer(st, pi)

    def _wait_answer(self, k: int) -> SessionState:
        """The state once comparison k is answered, or after answer_timeout_s (unanswered)."""
        deadline = time.monotonic() + self.cfg.optimizer.answer_timeout_s
        while True:
            st = self.status()
            if st.iteration >= k or time.monotonic() >= deadline or self._needs(st):
                return st
            time.sleep(0.2)

    # ----- interactive ------------------------------------------------------------------------
    def run_interactive(self, st: SessionState) -> SessionState:
        self.out(GRADED_KEYS_HELP if self.graded else KEYS_HELP)
        if st.note:
            print(f"  {st.note}")
        fd = sys.stdin.fileno()
        old = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        last_line = ""
        prompted = False
        shown = None  # the comparison whose sets were last said
        try:
            while True:
                if st.b is not None and st.iteration < st.max_comparisons and shown != (st.iteration, st.a, st.b):
                    shown = (st.iteration, st.a, st.b)
                    print(f"\n  {comparison_line(st)}")
                    last_line = ""
                if st.iteration >= st.max_comparisons and not st.finished and not prompted:
                    print(f"\n  all {st.max_comparisons} comparisons answered: press f to finish "
                          "(the result goes to the subject's profile)")
                    prompted = True
                line = self._status_line(st)
                if line != last_line:
                    print("\r" + line + " " * 4, end="", flush=True)
                    last_line = line
                ready, _, _ = select.select([fd], [], [], 0.5)
                if not ready:
                    st = self.status()
                    continue
                key = read_key(fd)
                try:
                    st = self._key(key, st)
                except (RequestRejected, Unreachable) as exc:
                    print(f"\n  REFUSED: {getattr(exc, 'reason', exc)}")
                if key == "q" or st.finished:
                    print()
                    return st
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

    def _confirm(self, question: str) -> bool:
        print(f"\n  {question} [y/N] ", end="", flush=True)
        return read_key(sys.stdin.fileno()) == "y"

    def _key(self, key: str, st: SessionState) -> SessionState:
        if key in ("a", "b"):
            return self.apply(key.upper())
        answer_keys = GRADED_ANSWER_KEYS if self.graded else ANSWER_KEYS
        if key in answer_keys:
            # the optimizer decides (it knows the trials); its refusal says what is missing
            st = self.answer(st, answer_keys[key])
            last = st.answers[-1] if st.answers else None
            if last is not None:
                print(f"\n  answered comparison {last.iteration} ({ANSWER_WORD[last.pi]}); best {fmt(st.a)}"
                      + (f"\n  the optimizer {last.doubt}" if last.doubt else "")
                      + (f"\n  {st.consistency.words}" if st.consistency else "")
                      + (f"\n  {st.settled}" if st.settled else ""))
            return st  # the loop says the next comparison's sets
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
            if st.iteration < st.max_comparisons and not self._confirm(
                    f"{st.max_comparisons - st.iteration} comparisons are still open: finish now with the best of "
                    f"{st.iteration}?"):
                print("  not finished")
                return st
            return self.finish()
        if key in ("q", "\n", "\r", " "):
            return st
        print(f"\n  {key!r} is not a key of this console: {KEYS_HELP}")
        return st

    def _status_line(self, st: SessionState) -> str:
        """The comparison, and what the controller confirmed it runs: the trial's set and
        how long it has run, or the parameters when no trial of this comparison runs."""
        retest = " (re-test)" if st.retest else ""
        head = f"comparison {min(st.iteration + 1, st.max_comparisons)}/{st.max_comparisons}{retest}  "
        running = st.trials[-1] if st.trials and st.trials[-1].ended_at is None else None
        if running is not None:
            on = f"on robot: {running.which} {fmt(running.params)} for {time.time() - running.applied_at:4.0f} s"
        elif st.on_robot is not None:
            on = f"on robot: no trial ({fmt(st.on_robot)})"
        else:
            on = "on robot: unknown (no confirmation from the controller)"
        ran = {w: max((t.ran_s(time.time()) for t in st.trials if t.which == w), default=0.0) for w in ("A", "B")}
        return f"{head}{on}  | ran A {ran['A']:.0f} s, B {ran['B']:.0f} s of {st.min_trial_s:g} s | answered {st.iteration}"


def read_key(fd: int) -> str:
    """One key from the terminal, read from its descriptor: sys.stdin's
    buffer would take two keys typed together and leave the second where
    select() does not see it (until a third key)."""
    return os.read(fd, 1).decode(errors="replace").lower()


def comparison_line(st: SessionState) -> str:
    """The open comparison's two sets, with their units, as the page shows them."""
    retest = " (B is a re-test of a set already tried)" if st.retest else ""
    return f"comparison {st.iteration + 1}/{st.max_comparisons}: A {fmt(st.a)} | B {fmt(st.b)}{retest}"


def kept_message(st: SessionState, subject: str) -> str:
    """What Ctrl-C or q leaves behind, and the two ways on."""
    return (f"session {st.session_id} for {subject} is kept open at comparison {st.iteration + 1} of "
            f"{st.max_comparisons} ({st.iteration} answered). Resume: wander tune --subject {subject}; "
            "abandon it (no result): wander tune --abandon")


def result_message(st: SessionState, subject: str) -> list[str]:
    """Where the result went, and whether it is on the robot."""
    out = [f"personalised parameters for {subject}: {fmt_full(st.a)}", f"  {st.note or 'saved to the subject profile'}"]
    p, r = st.a, st.on_robot
    if r is not None and abs(r.M - p.M) < 1e-6 and abs(r.D - p.D) < 1e-6:
        out.append("  the final set is on the robot now")
    else:
        now = "unknown" if r is None else f"M = {r.M:.2f} kg, D = {r.D:.2f} N s/m"
        out.append(f"  the final set is NOT on the robot (it runs {now}); apply it with: wander profiles --apply {subject}")
    return out
