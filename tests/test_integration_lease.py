"""A frozen peer on the lab link is noticed within about a second (1 s lease)."""

from __future__ import annotations

import signal
import time

import pytest

from wander.config import load_config
from wander.bus.contract import Keys
from wander.processes import spawn_service, start_router, stop_processes, with_zenoh
from wander.bus.session import alive_services, open_session, wait_alive

pytestmark = pytest.mark.integration


def test_a_frozen_lab_workstation_is_noticed_within_about_a_second(tmp_path):
    base = load_config(env={}, overrides={"optimizer": {"data_dir": str(tmp_path)}})
    log = open(tmp_path / "log.txt", "w")
    router, (endpoint,) = start_router(with_zenoh(base, mode="router", listen=["tcp/127.0.0.1:0"], connect=[],
                                                  lease_ms=1000), log)
    procs = [router]
    session = None
    try:
        lab = spawn_service("optimizer", with_zenoh(base, mode="client", connect=[endpoint], listen=[], lease_ms=1000),
                            log)
        procs.append(lab)
        session = open_session(with_zenoh(base, mode="client", connect=[endpoint], listen=[]).zenoh)
        keys = Keys(base.robot_id)
        wait_alive(session, keys.alive(), {"optimizer"})
        time.sleep(2.0)  # well past a lease: no false alarm while it is healthy
        assert "optimizer" in alive_services(session, keys.alive())
        lab.send_signal(signal.SIGSTOP)
        t0 = time.monotonic()
        while "optimizer" in alive_services(session, keys.alive(), timeout_s=0.2) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        noticed = time.monotonic() - t0
        print(f"\nfrozen lab peer noticed after {noticed:.2f} s (lease 1 s)")
        assert noticed < 2.0
        lab.send_signal(signal.SIGCONT)
    finally:
        if session is not None:
            session.close()
        stop_processes(procs)
        log.close()
