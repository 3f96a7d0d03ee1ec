"""The robot router with TLS (mutual), user/password and default-deny access
control: only the authorized workstation may set parameters or release the
e-stop; others are refused and the robot's state is unchanged."""

from __future__ import annotations

import time

import pytest
import zenoh

from wander.consoles.certs import make_certs
from wander.config import load_config
from wander.bus.errors import RequestRejected
from wander.bus.contract import Keys
from wander.processes import spawn_service, start_router, stop_processes, with_zenoh
from wander.bus.messages import AdmittanceParams, EStop, EStopRelease, ParamsRequest, SafetyState
from wander.bus.session import Unreachable, open_session, request, wait_alive

pytestmark = pytest.mark.integration


@pytest.fixture
def secured_robot(tmp_path):
    certs = tmp_path / "certs"
    make_certs(certs, [], ["lab", "intruder"])
    users = tmp_path / "users.txt"
    users.write_text("robot:robot-pw\nlab:lab-pw\nviewer:viewer-pw\n")
    base = load_config(env={}, overrides={"admittance": {"tare_on_start": False}})
    tls = {"root_ca": str(certs / "ca.pem"), "cert": str(certs / "robot.pem"), "key": str(certs / "robot.key")}
    router = base.model_copy(deep=True)
    router.zenoh = router.zenoh.model_validate({
        "mode": "router", "listen": ["tcp/127.0.0.1:0", "tls/localhost:0"], "tls": tls,
        "security": {"enabled": True, "control": ["lab"], "telemetry": ["viewer"], "robot": ["robot"],
                     "users_file": str(users)}})
    log = open(tmp_path / "robot.log", "w")
    # Ports the router binds itself (0) and reports: none picked first to race for.
    proc, (inner, outer) = start_router(router, log)
    procs = [proc]
    robot_side = with_zenoh(base, mode="client", connect=[inner], listen=[], user="robot", password="robot-pw")
    procs.append(spawn_service("admittance", robot_side, log))
    inside = open_session(robot_side.zenoh)
    keys = Keys(base.robot_id)
    wait_alive(inside, keys.alive(), {"admittance"})

    def client(cert: str | None, user: str | None, password: str | None):
        z = {"mode": "client", "connect": [outer], "user": user, "password": password,
             "tls": {"root_ca": str(certs / "ca.pem")} | (
                 {"cert": str(certs / f"{cert}.pem"), "key": str(certs / f"{cert}.key")} if cert else {})}
        return open_session(base.zenoh.model_validate(z))

    yield inside, keys, client
    inside.close()
    stop_processes(procs)
    log.close()


def state(inside, keys):
    return (request(inside, keys.params_get, None, AdmittanceParams),
            request(inside, keys.safety_get, None, SafetyState).estop_latched)


def engage(session, keys):
    session.put(keys.estop, EStop(stamp=time.time(), source="test", reason="security").to_bytes(),
                congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(0.3)


def test_only_the_authorized_workstation_controls_the_robot(secured_robot):
    inside, keys, client = secured_robot
    engage(inside, keys)
    before = state(inside, keys)
    assert before[1] is True  # latched

    # no credentials, and a wrong password: no link at all
    for cert, user, pw in [(None, None, None), ("lab", "lab", "wrong")]:
        with pytest.raises(zenoh.ZError):
            client(cert, user, pw).close()
    # a valid certificate but an unauthorized identity: connected, and refused
    intruder = client("intruder", "viewer", "viewer-pw")
    try:
        for key, payload, model in [(keys.params_set, ParamsRequest(M=90, D=150), AdmittanceParams),
                                    (keys.estop_release, EStopRelease(source="intruder"), SafetyState)]:
            with pytest.raises((Unreachable, RequestRejected)):
                request(intruder, key, payload, model, timeout_s=1.0)
        # A certificate and a username naming different identities: not even telemetry.
        with pytest.raises(Unreachable):
            request(intruder, keys.safety_get, None, SafetyState, timeout_s=2.0)
    finally:
        intruder.close()
    assert state(inside, keys) == before  # nothing changed

    lab = client("lab", "lab", "lab-pw")
    try:
        released = request(lab, keys.estop_release, EStopRelease(source="lab"), SafetyState, timeout_s=2.0)
        assert not released.estop_latched
        applied = request(lab, keys.params_set, ParamsRequest(M=60, D=90), AdmittanceParams, timeout_s=2.0)
        assert (applied.M, applied.D) == (60, 90)
    finally:
        lab.close()
    print("\nsecurity: no credentials and a wrong password could not connect; an unauthorized certificate was "
          "refused parameters and e-stop release; the authorized workstation was obeyed")
