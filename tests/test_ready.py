"""Processes that bind their own ports and say which: the race a port picked
"free" first loses (issue 34's failure: the simulated Net F/T never listened),
and a start that fails saying why, with the exit code and the last output."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from wander.processes import (StartFailed, bound_in_order, free_port, listening, ready_file_env, wait_for_port,
                              wait_ready)

pytestmark = pytest.mark.integration

NETFT = [sys.executable, "-m", "wander.consoles.cli", "netft-sim"]


@pytest.fixture
def started(tmp_path):
    procs = []

    def start(*args: str) -> tuple[subprocess.Popen, os.PathLike, os.PathLike]:
        log, ready = tmp_path / f"p{len(procs)}.log", tmp_path / f"p{len(procs)}.ready.json"
        p = subprocess.Popen([*NETFT, *args], stdout=open(log, "w"), stderr=subprocess.STDOUT,
                             env=dict(os.environ, **ready_file_env(ready)))
        procs.append(p)
        return p, ready, log

    yield start
    for p in procs:
        p.kill()
        p.wait()


def held_like_an_outgoing_connection(port: int) -> socket.socket:
    """The port bound and not listening, as a connection's local port is: a
    bind to it fails, and nothing answers on it."""
    s = socket.socket()
    s.bind(("127.0.0.1", port))
    return s


def test_a_port_taken_between_pick_and_bind_fails_the_old_way_and_not_the_new(started):
    picked = free_port()  # the old fixture's way: pick a free port, then start the device on it
    squatter = held_like_an_outgoing_connection(picked)  # taken before the device binds it
    try:
        old, ready, log = started("--port", "0", "--http-port", str(picked))
        with pytest.raises(TimeoutError, match=f"nothing listens on 127.0.0.1:{picked}"):
            wait_for_port(picked, timeout_s=3.0)  # the old wait: a bare timeout, the cause unread
        with pytest.raises(StartFailed) as failed:
            wait_ready(old, ready, 20.0, "the simulated Net F/T", log)
        assert failed.value.returncode not in (None, 0)
        assert "Address already in use" in str(failed.value), str(failed.value)

        new, ready, log = started("--port", "0", "--http-port", "0")  # the new way, with the squatter still there
        bound = wait_ready(new, ready, 20.0, "the simulated Net F/T", log)
        assert bound["http_port"] != picked and listening(bound["http_port"])
        assert new.poll() is None
    finally:
        squatter.close()


def test_a_process_that_never_says_it_is_ready_fails_with_what_it_wrote(tmp_path):
    log = tmp_path / "quiet.log"
    p = subprocess.Popen([sys.executable, "-c", "import sys, time; print('warming up', flush=True); time.sleep(30)"],
                         stdout=open(log, "w"), stderr=subprocess.STDOUT)
    try:
        with pytest.raises(StartFailed, match=r"(?s)did not say it was ready after 1\.\d s.*warming up"):
            wait_ready(p, tmp_path / "never.json", 1.0, "the quiet one", log)
    finally:
        p.kill()
        p.wait()


def test_the_configured_endpoints_get_the_ports_bound_for_them():
    configured = ["tcp/127.0.0.1:0", "tls/localhost:0", "tcp/192.0.2.10:7447"]
    bound = ["tcp/192.0.2.10:7447", "tls/127.0.0.1:40001", "tcp/127.0.0.1:40000"]
    assert bound_in_order(configured, bound) == ["tcp/127.0.0.1:40000", "tls/localhost:40001", "tcp/192.0.2.10:7447"]
