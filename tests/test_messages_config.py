"""Message models, configuration validation and the command line."""

import os
import subprocess
import sys

import pytest
from pydantic import ValidationError

from wander.consoles.cli import build_parser
from wander.config import ConfigError, load_config
from wander.bus.messages import ALL_MESSAGES, Odometry, Vector3, VelocityCommand, Wrench


def test_round_trip_and_schema():
    w = Wrench(stamp=1.7e9, seq=3, force=Vector3(x=1.5), torque=Vector3(z=-0.2), saturated=True)
    assert Wrench.from_bytes(w.to_bytes()) == w
    for model in ALL_MESSAGES:
        schema = model.schema_json()
        assert schema["type"] == "object" and schema["title"] == model.__name__


@pytest.mark.parametrize(
    "payload",
    [
        b"{not json",
        b'{"stamp": 1.7e9, "seq": 1, "force": {"x": NaN}, "torque": {}}',
        b'{"stamp": 1.7e9, "seq": 1, "force": {"x": Infinity}, "torque": {}}',
        b'{"stamp": "soon", "seq": 1, "force": {}, "torque": {}}',
        b'{"stamp": 1.7e9, "seq": -1, "force": {}, "torque": {}}',
        b'{"stamp": 1.7e9, "seq": 1, "force": {}, "torque": {}, "extra": 1}',
        b'{"stamp": 0, "seq": 1, "force": {}, "torque": {}}',
        b"",
    ],
)
def test_malformed_wrenches_do_not_parse(payload):
    with pytest.raises(ValidationError):
        Wrench.from_bytes(payload)


def test_nan_is_rejected_in_commands_too():
    with pytest.raises(ValidationError):
        VelocityCommand(stamp=1.7e9, seq=1, vx=float("nan"), vy=0, wz=0)
    with pytest.raises(ValidationError):
        Odometry(stamp=1.7e9, seq=1, x=float("inf"), y=0, yaw=0, vx=0, vy=0, wz=0)
    # the constructor without pydantic's __init__ (the loops' rate) validates the same
    with pytest.raises(ValidationError):
        VelocityCommand.new(stamp=1.7e9, seq=1, vx=float("nan"), vy=0, wz=0)
    with pytest.raises(ValidationError):
        Odometry.new(stamp=1.7e9, seq=1, x=0, y=0, yaw=0, vx=0, vy=0, wz=0, extra=1)


def test_the_wire_bytes_are_pydantics_own_json():
    # to_bytes skips model_dump_json's str round trip: the bytes must be the same
    w = Wrench(stamp=1.7e9 + 0.001, seq=3, force=Vector3(x=1e-7, y=-2.5), torque=Vector3(z=123456.789))
    o = Odometry.new(stamp=1.7e9, seq=1, x=0.1, y=-3e-12, yaw=3.141592653589793, vx=0.5, vy=0, wz=1e5 / 3e3)
    c = VelocityCommand.new(stamp=1.7e9, seq=2, wrench_seq=None, vx=0.1, vy=0.2, wz=0.0, stopping=True)
    for m in (w, o, c):
        assert m.to_bytes() == m.model_dump_json().encode()
        assert type(m).from_bytes(m.to_bytes()) == m
    assert o == Odometry(stamp=1.7e9, seq=1, x=0.1, y=-3e-12, yaw=3.141592653589793, vx=0.5, vy=0, wz=1e5 / 3e3)


def test_config_layers_file_env_overrides(tmp_path):
    f = tmp_path / "lab.toml"
    f.write_text('robot_id = "lab2"\n[admittance.limits]\nv_xy_max = 0.8\n')
    cfg = load_config(f, env={"WANDER_ADMITTANCE__LIMITS__W_MAX": "0.5", "WANDER_ZENOH__CONNECT": '["tcp/1.2.3.4:7447"]'})
    assert cfg.robot_id == "lab2"
    assert cfg.admittance.limits.v_xy_max == 0.8 and cfg.admittance.limits.w_max == 0.5
    assert cfg.zenoh.connect == ["tcp/1.2.3.4:7447"]
    cfg = load_config(f, env={}, overrides={"admittance": {"limits": {"v_xy_max": 0.3}}})
    assert cfg.admittance.limits.v_xy_max == 0.3


def test_a_bad_value_names_the_field_and_its_range():
    with pytest.raises(ConfigError) as exc:
        load_config(env={"WANDER_ADMITTANCE__LIMITS__V_XY_MAX": "5"})
    msg = str(exc.value)
    assert "admittance.limits.v_xy_max" in msg and "5" in msg and "value <= 3.0" in msg
    with pytest.raises(ConfigError, match="initial.M = 5.0 is outside bounds.M"):
        load_config(env={"WANDER_ADMITTANCE__INITIAL__M": "5"})
    with pytest.raises(ConfigError, match="robot_id"):
        load_config(env={"WANDER_ROBOT_ID": "bad/id"})


def test_bad_config_exits_non_zero_with_the_message():
    env = dict(os.environ, WANDER_ADMITTANCE__WRENCH_TIMEOUT_MS="0")
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "run", "admittance"], env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert "admittance.wrench_timeout_ms" in r.stderr and "2.0 <= value <= 1000.0" in r.stderr


@pytest.mark.parametrize("name,closest", [
    ("WANDER_BASE_DRIVER", "WANDER_BASE_BRIDGE__DRIVER"),          # README's and compose's names until now
    ("WANDER_SENSOR_DRIVER", "WANDER_SENSOR_BRIDGE__DRIVER"),
    ("WANDER_NETFT_HOST", "WANDER_SENSOR_BRIDGE__NETFT__HOST"),
    ("WANDER_ROBOT_ROUTER", "WANDER_ZENOH__CONNECT"),
    ("WANDER_ADMITTANCE__LIMITS__V_XY_MAXX", "WANDER_ADMITTANCE__LIMITS__V_XY_MAX"),  # a typo must not keep 1 m/s
])
def test_an_unknown_variable_is_refused_naming_the_closest_setting(name, closest):
    with pytest.raises(ConfigError) as exc:
        load_config(env={name: "1"})
    assert str(exc.value) == f"unknown environment variable {name} (did you mean {closest}?)"


def test_every_setting_and_section_has_its_variable():
    env = {"WANDER_BASE_BRIDGE__DRIVER": "ros2", "WANDER_BASE_BRIDGE__ROS2__DISTRO": "humble",
           "WANDER_ZENOH__TLS": '{"root_ca": "ca.pem"}', "WANDER_CONFIG_JSON": "{}"}
    cfg = load_config(env=env)
    assert cfg.base_bridge.ros2.distro == "humble" and cfg.zenoh.tls.root_ca == "ca.pem"


def test_an_unknown_variable_is_one_line_and_exit_2_for_a_service():
    env = dict(os.environ, WANDER_BASE_DRIVER="ros2")
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "run", "base_bridge"], env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.splitlines() == [
        "wander: unknown environment variable WANDER_BASE_DRIVER (did you mean WANDER_BASE_BRIDGE__DRIVER?)"]


def test_a_console_says_so_and_works_whatever_is_exported():
    # The e-stop console above all: a stray variable must not stop it.
    env = dict(os.environ, WANDER_BASE_DRIVER="ros2")
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "estop", "--connect", "tcp/127.0.0.1:1"],
                       env=env, capture_output=True, text=True, timeout=30)
    lines = r.stderr.splitlines()
    assert lines[0] == ("wander: unknown environment variable WANDER_BASE_DRIVER (did you mean "
                        "WANDER_BASE_BRIDGE__DRIVER?); ignored by this console")
    assert r.returncode == 1 and lines[1].startswith("unreachable: no Zenoh router answers at tcp/127.0.0.1:1")


def _subcommands(parser, prefix=()):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from _subcommands(sub, prefix + (name,))


def test_every_subcommand_has_help():
    commands = list(_subcommands(build_parser()))
    assert ("up",) in commands and ("run",) in commands and ("bench", "loop") in commands
    for cmd in commands:
        r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", *cmd, "--help"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, (cmd, r.stderr)
        assert "usage: wander" in r.stdout


def test_optimizer_variables_and_bounds_must_agree():
    cfg = load_config(env={}, overrides={"optimizer": {"variables": ["M", "D", "eta"],
                                                        "bounds": [[10, 100], [40, 200], [0.3, 1.0]]}})
    assert cfg.optimizer.variables == ["M", "D", "eta"]
    with pytest.raises(ConfigError, match="one \\(low, high\\) per variable"):
        load_config(env={}, overrides={"optimizer": {"variables": ["M", "D", "eta"]}})
    with pytest.raises(ConfigError, match="must include M and D"):
        load_config(env={}, overrides={"optimizer": {"variables": ["M", "eta"]}})
