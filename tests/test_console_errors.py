"""A person's mistakes at the command line: one line that says what to do,
the subcommand's usage where the command was given wrongly, the exit code,
and never a traceback (issue 28, point 3). Arguments are checked before any
connection is tried: each case here gives a port that refuses, and must not
be answered "unreachable"."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import pytest

from wander.names import SUBJECT_RULE
from wander.bus import messages as m
from wander.bus.contract import Keys
from wander.config import load_config
from wander.processes import refused_port, start_router, stop_processes, with_zenoh
from wander.recorder.mcap_log import McapLog

CLI = [sys.executable, "-m", "wander.consoles.cli"]


def wander(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def said(r: subprocess.CompletedProcess) -> str:
    """The last line on stderr: the one that says what went wrong."""
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    return r.stderr.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def nobody():
    with refused_port() as port:
        yield f"tcp/127.0.0.1:{port}"


@pytest.fixture(scope="module")
def truncated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    keys = Keys("r1")
    log = McapLog(folder, "cut", keys.prefix, {}, chunk_size=1 << 16)
    for i in range(3000):
        w = m.Wrench(stamp=1.7e9 + i * 1e-3, seq=i + 1, force=m.Vector3(x=i), torque=m.Vector3())
        log.write(keys.wrench, w.to_bytes(), time.time_ns())
    log.close()
    data = log.files[0].read_bytes()
    path = folder / "broken.mcap"
    path.write_bytes(data[: len(data) * 2 // 3])
    return path


def test_a_missing_recording_is_one_line_with_the_usage(tmp_path):
    for command in (["metrics"], ["export", "--csv", str(tmp_path)], ["replay"]):
        r = wander(*command, "nosuch.mcap")
        assert r.returncode == 2 and said(r) == f"wander {command[0]}: error: no such file nosuch.mcap"
        assert r.stderr.startswith(f"usage: wander {command[0]}")


def test_a_truncated_recording_names_the_repair(truncated, tmp_path, nobody):
    for command in (["metrics"], ["export", "--csv", str(tmp_path)], ["replay", "--connect", nobody]):
        r = wander(*command, str(truncated))
        assert r.returncode == 1, r.stderr
        assert said(r) == (f"{truncated} is truncated (no summary at its end: it was not closed, or was cut; if it "
                           f"is still being recorded, stop the recording first); repair it with "
                           f"`wander recover {truncated}`")
    # and the repair it names does repair it
    assert wander("recover", str(truncated)).returncode == 0
    assert wander("metrics", str(truncated.with_suffix(".recovered.mcap"))).returncode == 0


def test_a_traceback_only_with_log_level_debug(truncated):
    r = wander("metrics", str(truncated), "--log-level", "debug")
    assert r.returncode == 1 and "Traceback" in r.stderr and "wander recover" in r.stderr.splitlines()[-1]


@pytest.mark.parametrize("values, line", [
    (["--M", "nan", "--D", "90"], "--M nan is outside the allowed 10 to 100 kg (admittance.bounds.M)"),
    (["--M", "inf", "--D", "90"], "--M inf is outside the allowed 10 to 100 kg (admittance.bounds.M)"),
    (["--M", "60", "--D", "1e9"], "--D 1e+09 is outside the allowed 40 to 200 N s/m (admittance.bounds.D)"),
    (["--M", "1e9"], "give both --M and --D (Jz, Dz and eta follow Table I's rule when left out)"),
])
def test_parameters_are_checked_before_connecting(values, line, nobody):
    # nobody listens at --connect: a check after connecting would say "unreachable"
    r = wander("params", *values, "--connect", nobody)
    assert r.returncode == 2 and said(r) == f"wander params: error: {line}"
    assert r.stderr.startswith("usage: wander params")


def test_a_subject_id_is_checked_before_connecting(nobody):
    r = wander("tune", "--subject", "bad id!", "--simulated", "--connect", nobody)
    assert r.returncode == 2 and said(r) == ("wander tune: error: argument --subject: subject 'bad id!' is not a "
                                             "valid subject id: " + SUBJECT_RULE)
    r = wander("tune", "--subject", "s01", "--mass", "5", "--simulated", "--connect", nobody)
    assert r.returncode == 2 and said(r) == "wander tune: error: --mass = 5.0: must be >= 20.0"


def test_a_mistyped_flag_is_said_by_its_subcommand_with_the_likely_one():
    r = wander("estop", "--relase")
    assert r.returncode == 2 and r.stderr.startswith("usage: wander estop")
    assert said(r) == "wander estop: error: unrecognized arguments: --relase (did you mean --release?)"


def test_an_unreachable_stack_says_how_to_start_it(nobody):
    for command in ("status", "estop", "params"):
        r = wander(command, "--connect", nobody)
        assert r.returncode == 1
        line = said(r)
        assert line.startswith(f"unreachable: no Zenoh router answers at {nobody} (")
        assert line.endswith("; start it with `wander up`, or pass --connect ENDPOINT"), line
        assert " at /" not in line  # Zenoh's Rust source location is not the person's business


def test_a_port_out_of_range_and_a_bad_tuning_subject_are_said_before_anything_starts(tmp_path):
    r = subprocess.run([*CLI, "up", "--port", "70000"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2 and said(r) == ("wander up: error: argument --port: 70000 is not a port (0 to 65535; "
                                             "0: one the system chooses)")
    r = subprocess.run([*CLI, "up", "--tune", "bad id"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2 and said(r) == ("wander up: error: argument --tune: subject 'bad id' is not a valid "
                                             "subject id: " + SUBJECT_RULE)
    assert not list(tmp_path.iterdir())  # nothing started, nothing written


def test_a_taken_port_names_the_flag(tmp_path):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = subprocess.run([*CLI, "up", "--port", str(port), "--duration", "1", "--quiet"], capture_output=True,
                           text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, lines  # nothing said of ports that nothing ended up using
    assert lines[0].startswith(f"wander up: port {port} is taken") and "Use --port N" in lines[0]


def as_in_a_terminal() -> None:
    """Ctrl-C as a terminal delivers it: a suite run as a background job
    (CI, nohup) hands its children SIGINT ignored, and Python keeps it so."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="module")
def lone_router(tmp_path_factory):
    """A router with no service behind it: a console waits there for the ones it needs."""
    base = load_config(env={})
    log = open(tmp_path_factory.mktemp("router") / "router.log", "w")
    router, (endpoint,) = start_router(with_zenoh(base, mode="router", listen=["tcp/127.0.0.1:0"], connect=[]), log)
    yield endpoint
    stop_processes([router])
    log.close()


# From 0.6 s: before that a busy machine may still be starting the interpreter,
# where no program of Python's can say anything but its own traceback.
@pytest.mark.parametrize("after_s", [0.6, 1.2, 2.0])
def test_ctrl_c_at_any_moment_is_one_line_and_exit_130(after_s, lone_router):
    # The tuning console waits up to 3 s for the optimizer, which is nowhere:
    # a Ctrl-C lands while it starts, connects or waits.
    p = subprocess.Popen([*CLI, "tune", "--subject", "s01", "--simulated", "--connect", lone_router],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=as_in_a_terminal)
    time.sleep(after_s)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, (p.returncode, err)  # the wait (3 s) begins only once it has started
    assert "Traceback" not in err and err.strip().splitlines() == ["interrupted"], err


def test_importing_the_command_line_leaves_ctrl_c_to_the_importer():
    # In a process of its own: this one may have imported it already, or
    # been started with SIGINT ignored (a background job).
    code = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "import wander.consoles.cli; "
            "assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, signal.getsignal(signal.SIGINT)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
