"""A 10 s network partition between the robot and the lab (two Linux network
namespaces joined by a veth pair) during a tuning session: the control loop
on the robot carries on, the session resumes when the link returns, and no
answer is lost or applied twice. Needs root (CI runs as root)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

from conftest import two_hosts
from wander.config import load_config
from wander.processes import ROBOT_RT_PRIORITY, spawn_service, stop_processes, with_zenoh

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2"),
]

ROBOT_IP, LAB_IP = "10.77.0.1", "10.77.0.2"


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True)


# Run in the lab's namespace: a client of the robot's router that waits for
# the named services' liveliness tokens (none: for the router itself).
WAIT_ALIVE = """
import sys
from wander.bus.contract import Keys
from wander.bus.session import open_session_within, wait_alive
from wander.config import WanderConfig
cfg = WanderConfig.model_validate_json(sys.argv[1])
session = open_session_within(cfg.zenoh, 60.0)
wait_alive(session, Keys(cfg.robot_id).alive(), sys.argv[2:], 60.0)
session.close()
"""


def client_of(cfg, endpoint):
    return with_zenoh(cfg, mode="client", connect=[endpoint], listen=[])


def until_alive(in_ns, cfg, services) -> None:
    """Start-up on a busy machine takes seconds: wait for it, never a fixed sleep."""
    subprocess.run([*in_ns, sys.executable, "-c", WAIT_ALIVE, cfg.model_dump_json(), *services], check=True,
                   timeout=90)


@pytest.fixture
def netns():
    with two_hosts("w", ROBOT_IP, LAB_IP) as (robot, lab, robot_dev):
        yield {"robot": robot, "lab": lab, "robot_dev": robot_dev}


def _answers_so_far(tmp_path) -> int:
    """Answers in the optimizer's session log (the lab's data folder) so far."""
    count = 0
    for log in (tmp_path / "lab" / "sessions").glob("*.jsonl"):
        for line in log.read_text().splitlines():
            try:
                count += json.loads(line).get("type") == "answer"
            except ValueError:  # a line being written
                pass
    return count


def test_partition_during_a_tuning_session(netns, tmp_path):
    port = 7447
    base = load_config(env={}, overrides={
        "sensor_bridge": {"person": {"path": "tuning"}},
        "optimizer": {"data_dir": str(tmp_path / "lab"), "trial_s": 0.6, "settle_s": 0.0, "min_trial_s": 0.5},
        "recorder": {"folder": str(tmp_path / "rec"), "keys": ["admittance/cmd_vel"]},
        # the robot's loop as the robot runs it (wander up --profile robot):
        # on a busy machine the 1 kHz claim below is the scheduler's otherwise
        "realtime_priority": ROBOT_RT_PRIORITY})
    in_robot, in_lab = ("ip", "netns", "exec", netns["robot"]), ("ip", "netns", "exec", netns["lab"])
    endpoint = f"tcp/{ROBOT_IP}:{port}"
    log = open(tmp_path / "services.log", "w")
    procs = []
    try:
        router = with_zenoh(base, mode="router", listen=[endpoint], connect=[], lease_ms=1000)
        procs.append(spawn_service("router", router, log, in_robot))
        until_alive(in_lab, client_of(base, endpoint), ())  # the router answers from the lab
        peer = with_zenoh(base, mode="peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"])
        for name in ("base_bridge", "admittance", "sensor_bridge", "recorder"):
            procs.append(spawn_service(name, peer, log, in_robot))
        client = with_zenoh(base, mode="client", connect=[endpoint], listen=[], lease_ms=1000)
        procs.append(spawn_service("optimizer", client, log, in_lab))
        until_alive(in_lab, client, ("base_bridge", "admittance", "sensor_bridge", "recorder", "optimizer"))
        answers = ["B", "A", "B", "same", "B", "A", "B", "A", "B"]
        (tmp_path / "answers.txt").write_text("\n".join(answers) + "\n")
        env = dict(os.environ, WANDER_CONFIG_JSON=client.model_dump_json())
        console = subprocess.Popen([*in_lab, sys.executable, "-m", "wander.consoles.cli", "tune", "--subject", "p1",
                                    "--mass", "70", "--max-evals", "10", "--answers", str(tmp_path / "answers.txt"),
                                    "--png", str(tmp_path / "s.png")], stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, env=env)
        procs.append(console)
        # Cut once the session is under way (its first answer recorded), not
        # after a fixed sleep: on a busy machine the console took longer than
        # 4 s to start, met the link already down, and rightly said so.
        first_answer = time.monotonic() + 60.0
        while not _answers_so_far(tmp_path) and console.poll() is None and time.monotonic() < first_answer:
            time.sleep(0.1)
        assert _answers_so_far(tmp_path), "the tuning session never got its first answer"
        t_cut = time.time()
        sh("ip", "-n", netns["robot"], "link", "set", netns["robot_dev"], "down")
        time.sleep(10.0)
        sh("ip", "-n", netns["robot"], "link", "set", netns["robot_dev"], "up")
        t_heal = time.time()
        out, _ = console.communicate(timeout=120)
        assert console.returncode == 0, out
    finally:
        stop_processes(procs, grace_s=5.0)
        log.close()
    # no answer lost or applied twice
    (session_log,) = (tmp_path / "lab" / "sessions").glob("*.jsonl")
    events = [json.loads(line) for line in session_log.read_text().splitlines()]
    given = [e for e in events if e["type"] == "answer"]
    assert [e["pi"] for e in given] == [{"A": 1, "same": 0, "B": -1}[a] for a in answers]
    assert len({e["answer_id"] for e in given}) == len(given)
    assert any(e["time"] > t_heal for e in given)  # the session went on after the link returned
    # the control loop on the robot carried on through the partition
    (rec,) = (tmp_path / "rec").glob("*.mcap")
    with open(rec, "rb") as fh:
        # The commands' own stamps (the controller's clock, under SCHED_FIFO), not when the recorder, a
        # normally scheduled process, received them: on a busy machine the recorder lags, the loop does not.
        stamps = sorted(m.publish_time / 1e9 for _, _, m in make_reader(fh).iter_messages())
    during = [t for t in stamps if t_cut + 0.5 < t < t_heal - 0.5]
    gaps = [b - a for a, b in zip(during, during[1:])]
    print(f"\npartition of {t_heal - t_cut:.1f} s: {len(during)} commands on the robot meanwhile "
          f"(max gap {1e3 * max(gaps):.1f} ms); {len(given)} answers, none lost or doubled; "
          f"retries seen by the console: {out.count('retrying')}")
    assert len(during) > 0.8 * 1000 * (t_heal - t_cut - 1.0)
    assert max(gaps) < 0.05
