"""docker-compose.yml and the README, checked statically against the code."""

import re
import tomllib
from pathlib import Path

import yaml

from wander.config import ENV_RESERVED, env_names, load_config

from wander.consoles.cli import build_parser
from wander.bus.keys import markdown_table
from wander.consoles.services import SERVICES

ROOT = Path(__file__).resolve().parents[1]


def test_compose_parses_and_every_command_exists_in_the_cli():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    ours = {name: s for name, s in services.items() if s.get("image", "").startswith("wander")}
    assert set(ours) >= {"sensor_bridge", "admittance", "base_bridge"}
    parser = build_parser()
    for name, svc in ours.items():
        cmd = svc["command"]
        assert cmd[:2] == ["wander", "run"] and cmd[2] in SERVICES, name
        parser.parse_args(cmd[1:])  # exits on an unknown command
        assert "tcp/router:7447" in svc["environment"]["WANDER_ZENOH__CONNECT"]
    assert "router" in services


def test_compose_profiles_mirror_wander_up():
    from wander.processes import PROFILES

    services = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    for profile, names in PROFILES.items():
        in_compose = {n for n, s in services.items() if profile in s.get("profiles", []) and n != "router"}
        assert in_compose == set(names), profile
    assert "lab" not in services["router"]["profiles"]  # the lab reaches the robot only through its router


def test_readme_key_table_matches_the_keys_module():
    readme = (ROOT / "README.md").read_text()
    assert markdown_table() in readme, "regenerate the table with `wander keys`"


def test_readme_names_the_two_commands_ci_uses():
    readme = (ROOT / "README.md").read_text()
    assert "make run" in readme and "make test" in readme
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_readme_hyperparameter_table_matches_the_optimizer():
    from wander.optimizer.preference_optimizer import hyperparameter_table

    assert hyperparameter_table() in (ROOT / "README.md").read_text()


def test_every_wander_variable_compose_or_the_readme_names_is_a_setting():
    # The compose variables were names of their own (WANDER_BASE_DRIVER...), which broke every
    # `wander` command once exported as README said.
    fields, sections = env_names()
    compose = (ROOT / "docker-compose.yml").read_text()
    # all but the example of a refused one
    readme = re.sub(r"```\n\$ [^\n]*\nwander: unknown environment variable.*?```", "",
                    (ROOT / "README.md").read_text(), flags=re.S)
    from_host = set(re.findall(r"\$\{(\w+)", compose))
    assert from_host >= {"WANDER_BASE_BRIDGE__DRIVER", "WANDER_SENSOR_BRIDGE__DRIVER", "WANDER_ZENOH__CONNECT"}
    named = from_host | set(re.findall(r"\bWANDER_[A-Z0-9_]*[A-Z0-9]", compose + readme))
    unknown = named - set(fields) - set(sections) - set(ENV_RESERVED)
    assert not unknown, f"not settings: {sorted(unknown)}"


def test_readme_wiring_configs_are_valid():
    blocks = readme_wiring()
    assert set(blocks) == {"beside", "clients"}
    for name, (toml, commands) in blocks.items():
        cfg = load_config(env={}, overrides=tomllib.loads(toml))
        assert cfg.base_bridge.driver == "ros2" and cfg.zenoh.connect == ["tcp/127.0.0.1:7447"], name
        assert commands and all(c.startswith("wander ") for c in commands), name


def readme_wiring() -> dict[str, tuple[str, list[str]]]:
    """README's "Wiring beside the ROS side's router" examples: per marker, the
    TOML file and the wander commands that follow it."""
    readme = (ROOT / "README.md").read_text()
    found = re.findall(r"<!-- wiring: (\w+) -->\n```toml\n(.*?)```\n```sh\n(.*?)```", readme, re.S)
    return {name: (toml, [line for line in sh.splitlines() if line.startswith("wander ")])
            for name, toml, sh in found}
