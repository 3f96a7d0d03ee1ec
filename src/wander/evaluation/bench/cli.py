"""``wander bench cli``: how long a person waits for a console, from Enter to
its effect, on an idle machine and beside two CPU-bound processes.

Each run is a new ``wander`` process against a running simulated stack
(router, bridges, controller), timed from just before it is started:

- ``--help``: until it has printed its help and exited;
- ``status``: until it has printed the state of both latches and the live
  services, and exited;
- ``estop``: until it prints that both latches confirmed the engage (the
  person reads it then; the robot stopped before);
- ``estop --release``: until it prints that both confirmed the release;
- ``params``, ``profiles``, ``record status``: until they printed their
  answer and exited (read-only; each must answer every run).

The targets are issue 28's: ``--help`` 0.3 s and ``status`` 0.6 s idle;
``estop`` 0.5 s idle and 1.5 s with two CPU hogs.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wander.config import WanderConfig
from wander.processes import CONTROL_LOOP, LocalStack, robot_tuned

# name -> (arguments, the line that shows the effect, whether the effect is whole only at exit).
COMMANDS = {
    "--help": (["--help"], "usage: wander", True),
    "status": (["status"], "services alive:", True),
    "estop": (["estop"], "e-stop engaged confirmed by admittance and base_bridge", False),
    "estop --release": (["estop", "--release"], "e-stop released confirmed by admittance and base_bridge", False),
    # the other read-only commands: each must answer every run (no target of time)
    "params": (["params"], '"M":', True),
    "profiles": (["profiles"], "no stored profiles", True),
    "record status": (["record", "status"], '"recording": false', True),
}
# The stack the consoles talk to: the control loop, and what profiles and record ask.
STACK = CONTROL_LOOP + ("optimizer", "recorder")
# (command, load) -> seconds from Enter to effect: each row says whether its median and its worst run met it.
TARGETS = {("--help", "idle"): 0.3, ("status", "idle"): 0.6, ("estop", "idle"): 0.5, ("estop", "two hogs"): 1.5}
HOGS = 2


def wander_command() -> list[str]:
    """The installed ``wander`` script beside this interpreter (what a person
    types), else the module."""
    script = Path(sys.executable).with_name("wander")
    return [str(script)] if script.exists() else [sys.executable, "-m", "wander.consoles.cli"]


def time_once(argv: list[str], done_when: str, at_exit: bool, timeout_s: float = 30.0) -> tuple[float | None, str]:
    """Seconds from starting ``argv`` to the line containing ``done_when``
    (read as it is printed; with ``at_exit``, to the process's end), the
    process exiting 0; None if it failed."""
    start = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            stdin=subprocess.DEVNULL)
    seen, out = None, []
    try:
        for line in proc.stdout:
            out.append(line)
            if seen is None and done_when in line:
                seen = time.monotonic() - start
        rc = proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None, "".join(out) + "\n(timed out)"
    if rc != 0 or seen is None:
        return None, "".join(out)
    return (time.monotonic() - start if at_exit else seen), "".join(out)


def _hogs(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def bench_cli(cfg: WanderConfig, runs: int = 20, robot_tuning: bool = False, progress=None) -> list[dict]:
    """Every command ``runs`` times idle, then beside two CPU hogs. The
    stack runs as ``wander up`` runs it, or (``robot_tuning``) under the
    robot profile's real-time settings: its loop then takes the CPU first,
    and idle cores poll, so a console starting beside it waits longer."""
    cfg = robot_tuned(cfg) if robot_tuning else cfg.model_copy(deep=True)
    folder = Path(tempfile.mkdtemp(prefix="wander-bench-cli-"))
    cfg.optimizer.data_dir = str(folder / "data")
    cfg.recorder.folder, cfg.recorder.autostart = str(folder / "recordings"), False
    log = open(folder / "stack.log", "w")
    stack = LocalStack(cfg, 0, STACK, output=log)
    try:
        stack.start()
        for name in stack.services:
            stack.ready(name)
        # The connection flags belong to each subcommand: they go after it.
        connect = ["--connect", f"tcp/127.0.0.1:{stack.port}", "--robot-id", cfg.robot_id]
        rows = []
        for load, hogs in (("idle", 0), ("two hogs", HOGS)):
            started = _hogs(hogs)
            try:
                rows += _measure(wander_command(), connect, runs, load, progress)
            finally:
                for h in started:
                    h.kill()
                    h.wait()
        return rows
    finally:
        stack.stop()
        log.close()
        shutil.rmtree(folder, ignore_errors=True)


def _measure(cmd: list[str], connect: list[str], runs: int, load: str, progress) -> list[dict]:
    rows = []
    for name, (args, done_when, at_exit) in COMMANDS.items():
        argv = [*cmd, *args] if name == "--help" else [*cmd, *args, *connect]
        times, failures = [], []
        for _ in range(runs):
            t, out = time_once(argv, done_when, at_exit)
            if t is None:
                failures.append(out[-400:])
            else:
                times.append(t)
        target = TARGETS.get((name, load))
        row = {"command": name, "load": load, "runs": runs, "answered": len(times),
               "p50_s": statistics.median(times) if times else None, "max_s": max(times) if times else None,
               "target_s": target, "failures": failures[:3]}
        whole = len(times) == runs
        row["p50_met"] = None if target is None else (whole and row["p50_s"] <= target)
        row["max_met"] = None if target is None else (whole and row["max_s"] <= target)
        rows.append(row)
        if progress:
            progress(row)
    return rows


def table(rows: list[dict]) -> str:
    def s(v):
        return "-" if v is None else f"{v:.3f}"

    def yes(v):
        return "" if v is None else ("yes" if v else "NO")

    lines = [f"{'command':<16} {'load':<9} {'answered':>8} {'p50 [s]':>8} {'max [s]':>8} {'target':>7}  "
             "met at p50 / max"]
    for r in rows:
        met = "" if r["target_s"] is None else f"{yes(r['p50_met'])} / {yes(r['max_met'])}"
        lines.append(f"{r['command']:<16} {r['load']:<9} {r['answered']:>3}/{r['runs']:<4} {s(r['p50_s']):>8} "
                     f"{s(r['max_s']):>8} {s(r['target_s']):>7}  {met}")
    return "\n".join(lines)
