"""docker-compose.yml, the README and docs/, checked statically against the code."""

import re
import tomllib
from pathlib import Path

import pytest
import yaml

from wander.config import ENV_RESERVED, env_names, load_config

from wander.consoles.cli import build_parser
from wander.bus.contract import markdown_table
from wander.consoles.services import SERVICES

ROOT = Path(__file__).resolve().parents[1]


def compose_services() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]


def test_compose_parses_and_every_command_exists_in_the_cli():
    services = compose_services()
    ours = {name: s for name, s in services.items() if s.get("image") == "wander:latest"}
    assert set(ours) == set(services), "every service runs the project's image (eclipse/zenoh: deploy/zenohd.yml)"
    parser = build_parser()
    for name, svc in ours.items():
        cmd = svc["command"]
        assert cmd[0] == "wander", name
        parser.parse_args(cmd[1:])  # exits on an unknown command
        if name == "console":
            continue
        assert cmd[1] == "run" and cmd[2] in SERVICES, name
        env, profiles = svc["environment"], svc["profiles"]
        if profiles == ["sim"] and cmd[2] != "router":
            assert "tcp/router:7447" in env["WANDER_ZENOH__CONNECT"], name
        if profiles == ["robot"] and cmd[2] != "router":
            assert env["WANDER_CONFIG"] == "/etc/wander/services.toml", name
        if profiles == ["lab"]:
            assert env["WANDER_CONFIG"] == "/etc/wander/lab.toml", name


def by_profile(services: dict) -> dict[str, dict[str, str]]:
    """profile -> {compose service: the `wander run` service it runs}."""
    out: dict[str, dict[str, str]] = {}
    for name, svc in services.items():
        if svc["command"][:2] == ["wander", "run"]:
            for profile in svc.get("profiles", []):
                out.setdefault(profile, {})[name] = svc["command"][2]
    return out


def test_compose_profiles_mirror_wander_up():
    from wander.processes import PROFILES

    profiles = by_profile(compose_services())
    for profile, names in PROFILES.items():
        ran = [s for s in profiles[profile].values() if s != "router"]
        assert sorted(ran) == sorted(names), profile
    assert "router" in profiles["sim"].values() and "router" in profiles["robot"].values()
    assert "router" not in profiles["lab"].values()  # the lab reaches the robot only through its router


def test_the_robot_profile_runs_the_secured_router_on_the_hosts_network():
    services = compose_services()
    robot = {n: s for n, s in services.items() if "robot" in s.get("profiles", [])}
    for name, svc in robot.items():
        # the Net F/T's UDP, the ROS side's router on loopback, no bridge or NAT in the loop
        assert svc["network_mode"] == "host", name
        assert "ports" not in svc, name
        assert "${ROBOT_CONFIG_DIR:-./deploy/robot}:/etc/wander:ro" in svc["volumes"], name
    router = robot["robot_router"]
    assert router["command"] == ["wander", "run", "router", "--config", "/etc/wander/router.toml"]
    # under SCHED_FIFO one below the loop (runtime.ROUTER_BELOW_LOOP), as wander up --profile robot runs it
    assert "SYS_NICE" in router["cap_add"], router
    assert router["environment"]["WANDER_REALTIME_PRIORITY"] == "${WANDER_REALTIME_PRIORITY:-10}", router
    for name in ("robot_base_bridge", "robot_admittance", "robot_sensor_bridge"):
        svc = robot[name]
        assert "SYS_NICE" in svc["cap_add"] and "/dev/cpu_dma_latency:/dev/cpu_dma_latency" in svc["devices"], name
        assert svc["environment"]["WANDER_REALTIME_PRIORITY"] == "${WANDER_REALTIME_PRIORITY:-10}", name
        assert svc["environment"]["WANDER_CPU_WAKEUP_LATENCY_US"] == "${WANDER_CPU_WAKEUP_LATENCY_US:-0}", name
    assert services["router"]["ports"] == ["${ROUTER_PORT:-7447}:7447"]


def test_make_config_makes_a_robot_router_with_tls_only_towards_the_network(tmp_path):
    import subprocess
    import sys

    wander = Path(sys.executable).parent / "wander"
    subprocess.run([str(ROOT / "deploy" / "make-config.sh"), "--out", str(tmp_path), "--robot-host", "10.0.0.2",
                    "--control", "lab1", "--telemetry", "viewer"], check=True, capture_output=True,
                   env={"PATH": "/usr/bin:/bin", "WANDER_BIN": str(wander)})
    robot = tmp_path / "robot"
    assert sorted(p.name for p in (robot / "certs").iterdir()) == ["ca.pem", "robot.key", "robot.pem"]
    router = load_config(robot / "router.toml", env={})
    z = router.zenoh
    assert z.mode == "router" and z.security.enabled and z.tls is not None and z.tls.mtls
    assert z.security.control == ["lab1"] and z.security.telemetry == ["viewer"]
    assert z.security.users_file == "/etc/wander/users.txt"
    for endpoint in z.listen:
        assert endpoint.startswith("tls/") or endpoint.startswith("tcp/127.0.0.1:"), endpoint
    loopback = [e for e in z.listen if e.startswith("tcp/127.0.0.1:")]
    services = load_config(robot / "services.toml", env={}).zenoh
    assert services.mode == "client" and services.connect == loopback and services.user == "robot"
    users = dict(line.split(":", 1) for line in (robot / "users.txt").read_text().split())
    assert set(users) == {"robot", "lab1", "viewer"} and users["robot"] == services.password
    for w in ("lab1", "viewer"):
        for flavour in ("lab", "laptop"):
            lab = load_config(tmp_path / f"lab-{w}" / f"{flavour}.toml", env={}).zenoh
            assert lab.mode == "client" and lab.connect == ["tls/10.0.0.2:7447"], (w, flavour)
            assert lab.user == w and lab.password == users[w] and lab.tls.cert.endswith(f"/{w}.pem")
    # The CA's key is kept apart from everything handed out.
    assert {p.name for p in robot.rglob("*.key")} == {"robot.key"}
    handed_out = [robot, *tmp_path.glob("lab-*")]
    assert list(tmp_path.rglob("ca.key")) and not [k for d in handed_out for k in d.rglob("ca.key")]


def test_the_image_builds_from_a_wheelhouse_with_no_network():
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE_IMAGE=python:3\.11-slim\nFROM \$\{BASE_IMAGE\}$", dockerfile, re.M)
    installs = re.findall(r"pip install[^\n]*", dockerfile)
    assert installs and all("--no-index" in i for i in installs)
    makefile = (ROOT / "Makefile").read_text()
    image = re.search(r"^image:.*?(?=^\S)", makefile, re.M | re.S).group(0)
    assert "pip wheel" in image and "build --network none" in image and "-t wander:latest" in image
    assert "$(PY) deploy/compose_check.py" in makefile
    assert "make compose-test" in (ROOT / ".ci" / "run").read_text()


def test_the_docs_deploy_with_compose_as_the_compose_test_does():
    deployment = (ROOT / "docs" / "deployment.md").read_text()
    section = deployment.split("## Deploying with docker-compose", 1)[1].split("\n## ", 1)[0]
    check = (ROOT / "deploy" / "compose_check.py").read_text()
    for step in ("apt-get install", "dockerd", "debootstrap --variant=minbase --include=python3,python3-venv",
                 "docker import", "make image BASE_IMAGE=wander-base:bookworm", "deploy/make-config.sh",
                 "docker-compose --profile sim up -d", "--mode client --connect tcp/127.0.0.1:7447",
                 "wander estop", "wander estop --release", "wander status", "docker-compose --profile robot up -d",
                 "docker-compose --profile lab up -d", "docker-compose run --rm console", "make compose-test"):
        assert step in section, step
    for step in ("debootstrap", "--variant=minbase", "docker", "import", "make", "image", "make-config.sh",
                 '"--profile", "sim", "up", "-d"', '"--profile", "robot", "up", "-d"', '"estop"', '"--release"',
                 '"status"', '"--mode", "client", "--connect"'):
        assert step in check, step
    # compose's own variables are documented there, and none is a WANDER_* name (those are settings)
    own = set(re.findall(r"\$\{(\w+)", (ROOT / "docker-compose.yml").read_text())) - set(env_names()[0])
    assert own == {"ROUTER_PORT", "ROBOT_CONFIG_DIR", "LAB_CONFIG_DIR"}
    assert all(f"`{v}`" in section for v in own)


def test_the_docs_key_table_matches_the_keys_module():
    reference = (ROOT / "docs" / "reference.md").read_text()
    assert markdown_table() in reference, "regenerate the table: .venv/bin/python tests/test_docs.py --write"


def test_readme_names_the_two_commands_ci_uses():
    readme = (ROOT / "README.md").read_text()
    assert "make run" in readme and "make test" in readme
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_the_docs_hyperparameter_table_matches_the_optimizer():
    from wander.optimizer.preference_optimizer import hyperparameter_table

    assert hyperparameter_table() in (ROOT / "docs" / "tuning.md").read_text()


def test_every_wander_variable_compose_or_the_docs_name_is_a_setting():
    # The compose variables were names of their own (WANDER_BASE_DRIVER...), which broke every
    # `wander` command once exported as README said.
    fields, sections = env_names()
    compose = (ROOT / "docker-compose.yml").read_text()
    # all but the example of a refused one
    readme = re.sub(r"```\n\$ [^\n]*\nwander: unknown environment variable.*?```", "",
                    "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]),
                    flags=re.S)
    from_host = {v for v in re.findall(r"\$\{(\w+)", compose) if v.startswith("WANDER_")}
    # passed on from the host as they are (`NAME:` with no value)
    from_host |= {k for s in compose_services().values() for k, v in (s.get("environment") or {}).items()
                  if v is None}
    assert from_host >= {"WANDER_BASE_BRIDGE__DRIVER", "WANDER_SENSOR_BRIDGE__DRIVER", "WANDER_ZENOH__CONNECT"}
    named = from_host | set(re.findall(r"\bWANDER_[A-Z0-9_]*[A-Z0-9]", compose + readme))
    unknown = named - set(fields) - set(sections) - set(ENV_RESERVED)
    assert not unknown, f"not settings: {sorted(unknown)}"


def test_the_docs_wiring_configs_are_valid():
    blocks = readme_wiring()
    assert set(blocks) == {"beside", "clients"}
    for name, (toml, commands) in blocks.items():
        cfg = load_config(env={}, overrides=tomllib.loads(toml))
        assert cfg.base_bridge.driver == "ros2" and cfg.zenoh.connect == ["tcp/127.0.0.1:7447"], name
        assert commands and all(c.startswith("wander ") for c in commands), name


def readme_wiring() -> dict[str, tuple[str, list[str]]]:
    """The "Wiring beside the ROS side's router" examples of docs/operating.md:
    per marker, the TOML file and the wander commands that follow it."""
    operating = (ROOT / "docs" / "operating.md").read_text()
    found = re.findall(r"<!-- wiring: (\w+) -->\n```toml\n(.*?)```\n```sh\n(.*?)```", operating, re.S)
    return {name: (toml, [line for line in sh.splitlines() if line.startswith("wander ")])
            for name, toml, sh in found}


def compose_check_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("compose_check", ROOT / "deploy" / "compose_check.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# `docker network inspect bridge` on dockerd 20.10.24 (Debian's docker.io): after docker0 was
# deleted (a fresh machine), then with docker0 already addressed when the engine started.
FRESH_BRIDGE = {"IPAM": {"Driver": "default", "Options": None, "Config": [{"Subnet": "172.17.0.0/16"}]},
                "Options": {"com.docker.network.bridge.default_bridge": "true",
                            "com.docker.network.bridge.name": "docker0"}}
KNOWN_BRIDGE = {"IPAM": {"Driver": "default", "Options": None,
                         "Config": [{"Subnet": "172.17.0.0/16", "Gateway": "172.17.0.1"}]},
                "Options": {"com.docker.network.bridge.name": "docker0"}}


def test_the_compose_test_finds_the_hosts_bridge_address_on_a_fresh_engine_too():
    # CI's fresh machine: the record has no gateway, and an empty --robot-host failed make-config.sh.
    check = compose_check_module()
    addresses = {"docker0": "172.17.0.1"}
    assert check.bridge_address(FRESH_BRIDGE, addresses.get) == "172.17.0.1"
    assert check.bridge_address(KNOWN_BRIDGE, lambda name: None) == "172.17.0.1"
    with pytest.raises(check.Failed, match="docker0"):  # an address-less bridge fails it with the reason
        check.bridge_address(FRESH_BRIDGE, lambda name: None)
