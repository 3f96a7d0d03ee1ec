"""A service that cannot start says why and exits non-zero: real processes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from wander.processes import CLI_MODULE

pytestmark = pytest.mark.integration

# The abort depended on timing at interpreter exit; side by side (on a busy
# machine) nearly every process of the old runtime aborted.
SIDE_BY_SIDE = 4


def test_a_service_whose_setup_raises_logs_the_error_and_exits_1(tmp_path):
    # A topic Zenoh refuses as a key: the base bridge's setup raises after its
    # first inputs' threads are running (the case that aborted, exit 134).
    cmd = [sys.executable, "-m", CLI_MODULE, "run", "base_bridge",
           "--set", "base_bridge.driver=ros2", "--set", "base_bridge.ros2.odom_topic=robot//odom"]
    logs = [open(tmp_path / f"{i}.log", "w+") for i in range(SIDE_BY_SIDE)]
    procs = [subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env={"PATH": "/usr/bin:/bin"}) for f in logs]
    try:
        codes = [p.wait(timeout=60) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for code, f in zip(codes, logs):
        f.seek(0)
        out = f.read()
        f.close()
        assert code == 1, out
        assert "base_bridge cannot start" in out and "robot//odom" in out and "FATAL" not in out, out
