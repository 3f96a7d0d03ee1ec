"""The interactive tuning console in a real terminal (a pseudo-terminal, as
tmux gives one), against the stack over real Zenoh: it says sets A and B of
every comparison with their units, the answer it took, and on resuming what
the open comparison still needs, which is then what the optimizer asks."""

from __future__ import annotations

import os
import pty
import re
import select
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "optimizer")
MIN_TRIAL_S = 0.3
SET = r"M=\s*\d+\.\d\d kg  D=\s*\d+\.\d\d N s/m"


class Terminal:
    """``wander tune`` on a pseudo-terminal: keys in, what it printed out."""

    def __init__(self, endpoint: str, cwd):
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "tune", "--subject", "s01",
                                      "--connect", endpoint], stdin=slave, stdout=slave, stderr=slave, cwd=cwd,
                                     close_fds=True, start_new_session=True)
        os.close(slave)
        self.text, self.seen = "", 0  # what it printed; how much of it earlier reads matched

    def read_until(self, pattern: str, timeout_s: float = 30.0) -> re.Match:
        """The next match of ``pattern`` after the last one matched."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if m := re.compile(pattern).search(self.text, self.seen):
                self.seen = m.end()
                return m
            ready, _, _ = select.select([self.master], [], [], 0.2)
            if ready:
                try:
                    self.text += os.read(self.master, 65536).decode(errors="replace")
                except OSError:  # the console ended
                    break
        raise AssertionError(f"{pattern!r} not printed within {timeout_s} s:\n{self.text}")

    def press(self, key: str) -> None:
        os.write(self.master, key.encode())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        os.close(self.master)


def test_every_comparison_says_its_sets_and_a_resume_says_what_is_left(make_stack, tmp_path, path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(SERVICES, sensor_bridge={"person": {"path": stand}},
                       optimizer={"data_dir": str(tmp_path / "data"), "trial_s": 0.6, "settle_s": 0.0,
                                  "min_trial_s": MIN_TRIAL_S})
    term = Terminal(stack.endpoint, tmp_path)
    try:
        first = term.read_until(rf"comparison 1/15: A ({SET}) \| B ({SET})")
        term.press("a")
        term.read_until(r"on robot: A ")
        time.sleep(MIN_TRIAL_S + 0.3)
        term.press("b")
        term.read_until(r"on robot: B ")
        time.sleep(MIN_TRIAL_S + 0.3)
        term.press("3")  # B better
        term.read_until(rf"answered comparison 1 \(B better\); best ({SET})")
        second = term.read_until(rf"comparison 2/15: A ({SET}) \| B ({SET})")
        assert second.group(1) == first.group(2), "B, preferred, is the best: set A of the next comparison"
        # Two keys typed together (a trial of A, then quit, before the trial has run long enough): both taken.
        term.press("aq")
        term.read_until(r"on robot: A ")
        term.read_until(r"is kept open at comparison 2 of 15 \(1 answered\)")
        term.proc.wait(timeout=10)
    finally:
        term.close()
    again = Terminal(stack.endpoint, tmp_path)
    try:
        again.read_until(r"resuming session \S+ for s01: 1 of 15 answered; comparison 2 needs a trial of sets? "
                         r"(A and B|B) \(of at least 0.3 s; none is kept\) before its answer")
        again.read_until(rf"comparison 2/15: A ({SET}) \| B ({SET})")
        again.press("1")  # what it said is left is what the optimizer asks for
        again.read_until(r"REFUSED: .*(set|trial)")
    finally:
        again.close()
