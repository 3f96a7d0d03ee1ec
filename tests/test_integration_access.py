"""docs/deployment.md's "Security on the robot-lab link", followed as written,
with the robot and a lab workstation in two network namespaces joined by a veth
pair: the robot's address 10.0.0.2 of the docs becomes the namespace's, nothing else
is changed. Then, as the viewer, as the operator and as a mixed identity,
each refusal of the access-control issue is tried from the lab, and the
allowed actions of each role are done with the consoles. Needs root."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import two_hosts
from wander.bus.security import POLICY, PUBLISH

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2"),
]

ROOT = Path(__file__).resolve().parents[1]
DOCS_ROBOT = "10.0.0.2"
ROBOT_IP, LAB_IP = "10.78.0.1", "10.78.0.2"
PROBE = str(Path(__file__).with_name("access_probe.py"))
CLI = [sys.executable, "-m", "wander.consoles.cli"]


def readme_block(name: str) -> str:
    text = (ROOT / "docs" / "deployment.md").read_text()
    m = re.search(rf"<!-- security: {re.escape(name)} -->\n```\w*\n(.*?)```", text, re.S)
    assert m, f"docs/deployment.md has no security block {name!r}"
    return m.group(1).replace(DOCS_ROBOT, ROBOT_IP)


class Hosts:
    def __init__(self, tmp: Path, robot_ns: str, lab_ns: str):
        self.tmp, self.robot_ns, self.lab_ns = tmp, robot_ns, lab_ns
        self.robot_dir, self.lab_dir = tmp / "robot", tmp / "lab"
        self.env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs: list[subprocess.Popen] = []

    def run(self, ns: str, args: list[str], cwd: Path, timeout: float = 30.0) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", ns, *args], cwd=cwd, env=self.env, capture_output=True,
                              text=True, timeout=timeout)

    def wander(self, ns: str, command: str, cwd: Path) -> subprocess.CompletedProcess:
        assert command.startswith("wander ")
        return self.run(ns, CLI + command.split()[1:], cwd)

    def probe(self, ns: str, action: str, config: str, cwd: Path, *extra: str) -> dict:
        r = self.run(ns, [sys.executable, PROBE, action, *extra, "--config", config], cwd)
        assert r.returncode == 0, r.stdout + r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    def robot_state(self) -> dict:
        return self.probe(self.robot_ns, "state", "robot.toml", self.robot_dir, "--connect", "tcp/127.0.0.1:7448")


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("access")
    namespaces = contextlib.ExitStack()
    robot_ns, lab_ns, _ = namespaces.enter_context(two_hosts("a", ROBOT_IP, LAB_IP))
    h = Hosts(tmp, robot_ns, lab_ns)
    log = open(tmp / "robot-up.log", "w+")
    try:
        # --- on the robot PC, as docs/deployment.md says
        h.robot_dir.mkdir()
        certs = h.wander(robot_ns, readme_block("certs").strip(), h.robot_dir)
        assert certs.returncode == 0, certs.stderr
        assert "never copy it" in certs.stdout
        assert not (h.robot_dir / "certs" / "ca.key").exists()  # the CA's key is not among what is handed out
        (h.robot_dir / "users.txt").write_text(readme_block("users.txt"))
        robot_toml = readme_block("robot.toml")
        (h.robot_dir / robot_toml.splitlines()[0].lstrip("# ").strip()).write_text(robot_toml)
        up = readme_block("robot").strip()
        p = subprocess.Popen(["ip", "netns", "exec", robot_ns, *CLI, *up.split()[1:], "--quiet"], cwd=h.robot_dir,
                             env=h.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        h.procs.append(p)
        # --- on the workstations: ca.pem and their own pair, and their configuration
        h.lab_dir.mkdir()
        (h.lab_dir / "certs").mkdir()
        lab_toml = readme_block("lab1.toml")
        for name in ("lab1", "viewer"):
            for f in ("ca.pem", f"{name}.pem", f"{name}.key"):
                shutil.copy(h.robot_dir / "certs" / f, h.lab_dir / "certs" / f)
            (h.lab_dir / f"{name}.toml").write_text(lab_toml.replace("lab1", name))
        # the mixed identity: the viewer's certificate with the operator's password
        (h.lab_dir / "mixed.toml").write_text(lab_toml.replace("certs/lab1.", "certs/viewer."))
        deadline = time.monotonic() + 60
        while True:
            r = h.wander(lab_ns, "wander status --config lab1.toml", h.lab_dir)
            if r.returncode == 0 and all(s in r.stdout for s in ("admittance", "base_bridge", "sensor_bridge")):
                break
            assert p.poll() is None, log.seek(0) or log.read()
            assert time.monotonic() < deadline, r.stdout + r.stderr
            time.sleep(1.0)
        yield h
    finally:
        for p in h.procs:
            if p.poll() is None:
                os.killpg(p.pid, 2)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, 9)
                    p.wait()
        log.seek(0)
        print(log.read()[-3000:])
        log.close()
        namespaces.close()


def test_the_robot_router_refuses_every_lab_write_wildcard_and_mixed_identity(hosts):
    h = hosts
    engaged = h.wander(h.lab_ns, "wander estop --config viewer.toml", h.lab_dir)  # a viewer may engage
    assert engaged.returncode == 0, engaged.stdout + engaged.stderr
    before = h.robot_state()
    assert before["latched"] and before["base_latched"]
    watcher = subprocess.Popen(["ip", "netns", "exec", h.robot_ns, sys.executable, PROBE, "watch", "25",
                                "--config", "robot.toml", "--connect", "tcp/127.0.0.1:7448"], cwd=h.robot_dir,
                               env=h.env, stdout=subprocess.PIPE, text=True)
    h.procs.append(watcher)
    assert json.loads(watcher.stdout.readline()) == {"watching": True}
    time.sleep(0.5)
    attacks = {who: h.probe(h.lab_ns, "attack", f"{who}.toml", h.lab_dir) for who in ("viewer", "mixed")}
    # Nothing the viewer or the mixed identity sent changed the robot: latched in both places, same parameters.
    assert h.robot_state() == before
    attacks["lab1"] = h.probe(h.lab_ns, "attack", "lab1.toml", h.lab_dir)
    after = h.robot_state()
    watched = json.loads(watcher.communicate(timeout=60)[0].strip().splitlines()[-1])
    print(json.dumps(attacks, indent=1), json.dumps(watched))

    # No write on a robot-only key and no liveliness token from the lab reached
    # the robot: of all the probe's writes, only the operator's on the keys the
    # policy lets it publish (the session state of an optimizer it hosts).
    operator_may = {f"wander/wander1/{g.suffix}" for g in POLICY if PUBLISH in g.operator}
    assert all(who == "lab1" and key in operator_may for key, who in watched["marked"]), watched
    assert watched["tokens"] == [], watched
    for who, a in attacks.items():
        assert set(a["wildcards"].values()) == {"Unreachable"}, (who, a["wildcards"])
    viewer, operator, mixed = attacks["viewer"], attacks["lab1"], attacks["mixed"]
    assert set(viewer["control"].values()) == {"Unreachable"}, viewer["control"]
    assert viewer["reads"]["safety_get"] == viewer["reads"]["base_state_get"] == "ok"
    assert viewer["reads"]["wrench_samples_in_1s"] > 100
    assert {"admittance", "base_bridge", "sensor_bridge"} <= set(viewer["reads"]["alive"])
    # The mixed identity may do nothing at all, not even read.
    assert set(mixed["control"].values()) == {"Unreachable"}
    assert mixed["reads"] == {"safety_get": "Unreachable", "base_state_get": "Unreachable",
                              "wrench_samples_in_1s": 0, "alive": []}
    # The operator's control queries reach the controller and are obeyed,
    # its wildcards are not (M = 95, not 99).
    assert operator["control"]["params_set"] == operator["control"]["estop_release"] == "ok"
    assert (after["M"], after["D"]) == (95, 150)
    assert not after["latched"] and not after["base_latched"]


def test_the_robot_runs_its_loop_under_sched_fifo_and_its_router_just_below(hosts):
    """The router carries every console's query and the lab's e-stop: normally
    scheduled, a busy robot computer starved it (no query through it for
    40 s beside a second stack); just below the loop, the loop still preempts it."""
    from wander.bus.runtime import ROUTER_BELOW_LOOP
    from wander.processes import CONTROL_LOOP, ROBOT_RT_PRIORITY

    pids = subprocess.run(["ip", "netns", "pids", hosts.robot_ns], capture_output=True, text=True).stdout.split()
    # service: the set of (policy, priority) of its main thread and of Zenoh's (named ones: app-0,
    # net-0, acc-0, ...). Python's own threads are named "python"; one of them, numpy's BLAS worker,
    # starts at import, before the priority is set, and stays normally scheduled (and idle).
    scheduling = {}
    for pid in map(int, pids):
        try:
            argv = [a for a in Path(f"/proc/{pid}/cmdline").read_text().split("\0") if a]
            if "wander.consoles.cli" in argv and argv[-2:-1] == ["run"]:  # a service: ... cli run <name>
                tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
                named = [t for t in tids if t == pid or Path(f"/proc/{pid}/task/{t}/comm").read_text().strip() != "python"]
                assert len(named) > 1, (argv[-1], "no Zenoh thread")
                scheduling[argv[-1]] = {(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority) for t in named}
        except (OSError, ProcessLookupError):
            continue
    assert set(scheduling) == {"router", *CONTROL_LOOP}, scheduling
    for name in CONTROL_LOOP:
        assert scheduling[name] == {(os.SCHED_FIFO, ROBOT_RT_PRIORITY)}, (name, scheduling)
    assert scheduling["router"] == {(os.SCHED_FIFO, ROBOT_RT_PRIORITY - ROUTER_BELOW_LOOP)}, scheduling


def test_roles_do_what_they_may_and_nothing_reaches_a_robot_service_directly(hosts):
    h = hosts
    lab = lambda cmd, who: h.wander(h.lab_ns, f"{cmd} --config {who}.toml", h.lab_dir)  # noqa: E731
    assert lab("wander estop", "viewer").returncode == 0
    refused = lab("wander estop --release", "viewer")
    assert refused.returncode != 0 and h.robot_state()["latched"], refused.stdout + refused.stderr
    assert lab("wander estop --release", "lab1").returncode == 0, "the operator releases"
    state = h.robot_state()
    assert not state["latched"] and not state["base_latched"]
    assert lab("wander params --M 60 --D 90", "viewer").returncode != 0
    assert lab("wander params --M 60 --D 90", "lab1").returncode == 0
    assert (h.robot_state()["M"], h.robot_state()["D"]) == (60, 90)
    mixed = lab("wander estop", "mixed")
    assert mixed.returncode != 0, "a mixed identity cannot even engage (nothing confirms it)"

    # the docs' last lab step: the operator's workstation hosts the optimizer and the recorder.
    up = [c for c in readme_block("lab1").splitlines() if c.startswith("wander up")]
    assert up == ["wander up --profile lab --config lab1.toml"]
    p = subprocess.Popen(["ip", "netns", "exec", h.lab_ns, *CLI, *up[0].split()[1:], "--quiet"], cwd=h.lab_dir,
                         env=h.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    h.procs.append(p)
    deadline, out, seen = time.monotonic() + 40, "", None
    while time.monotonic() < deadline and not ("optimizer" in out and "recorder" in out):
        time.sleep(1.0)
        seen = lab("wander status", "viewer")  # seen by the viewer, through the robot's router
        out = next((line for line in seen.stdout.splitlines() if line.startswith("services alive")), "")
    assert "optimizer" in out and "recorder" in out, (time.monotonic() - deadline + 40, seen.returncode, seen.stdout, seen.stderr)
    profiles = lab("wander profiles", "lab1")
    assert profiles.returncode == 0, profiles.stdout + profiles.stderr
    assert lab("wander profiles", "viewer").returncode != 0  # subjects' data: the operator's

    # Every port the robot listens on, from the lab: only the router's TLS port answers.
    ss = h.run(h.robot_ns, ["ss", "-ltnH"], h.robot_dir).stdout
    listening = sorted({(m.group(1), int(m.group(2))) for m in re.finditer(r"\s(\S+):(\d+)\s", ss)})
    ports = {port for _, port in listening}
    assert {7447, 7448} <= ports, ss
    assert all(addr in ("127.0.0.1", "0.0.0.0", "*") for addr, _ in listening), ss
    reached = []
    for port in sorted(ports):
        r = h.run(h.lab_ns, [sys.executable, "-c",
                             f"import socket; socket.create_connection(({ROBOT_IP!r}, {port}), timeout=2)"], h.lab_dir)
        if r.returncode == 0:
            reached.append(port)
    assert reached == [7447], (reached, ss)
    # and that one only with TLS: a plain client with the operator's password gets no session
    (h.lab_dir / "plain.toml").write_text(
        f'[zenoh]\nmode = "client"\nconnect = ["tcp/{ROBOT_IP}:7447"]\nuser = "lab1"\npassword = "change-me-lab1"\n')
    plain = h.probe(h.lab_ns, "state", "plain.toml", h.lab_dir)
    assert plain.get("session") == "refused", plain


def test_wander_up_robot_refuses_to_start_unprotected_and_on_a_taken_port(tmp_path):
    r = subprocess.run(CLI + ["up", "--profile", "robot", "--duration", "1"], capture_output=True, text=True,
                       cwd=tmp_path, timeout=30)
    assert r.returncode == 2 and "zenoh.tls is not set" in r.stderr and "--insecure" in r.stderr, r.stderr
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = subprocess.run(CLI + ["up", "--profile", "robot", "--insecure", "--port", str(port), "--duration", "5"],
                           capture_output=True, text=True, cwd=tmp_path, timeout=30)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"port {port} is taken, by pid {os.getpid()}" in r.stderr and "nothing was started" in r.stderr
    assert "pid " not in r.stdout  # no service was started against whatever held it
