"""Configuration: defaults, overridden by a TOML file, then by environment
variables, then by command-line flags; validated whole at start.

Environment variables are ``WANDER_<SECTION>__<FIELD>`` (double underscore
between levels), e.g. ``WANDER_ADMITTANCE__LIMITS__V_XY_MAX=0.8`` or
``WANDER_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'``. Values are read as JSON
where they parse as JSON, otherwise as plain strings. ``WANDER_CONFIG`` names
a TOML file; ``WANDER_ROBOT_ID`` sets the robot id. ``WANDER_CONFIG_JSON``
carries a whole resolved configuration (how ``wander up`` hands its
configuration to the processes it starts); it is the first layer.
"""

from __future__ import annotations

import difflib
import json
import os
import tomllib
import typing
from pathlib import Path
from typing import Any, Literal, Mapping

import annotated_types
from pydantic import BaseModel, Field, ValidationError, field_validator, model_validator

from wander.config.admittance import AdmittanceConfig
from wander.config.base_bridge import BaseBridgeConfig
from wander.config.foxglove import FoxgloveConfig
from wander.config.console import ConsoleConfig
from wander.config.optimizer import OptimizerConfig
from wander.config.recorder import RecorderConfig
from wander.config.section import SECRET, SECRET_FILE, Section, secret_kind, validate_robot_id
from wander.config.sensor_bridge import SensorBridgeConfig
from wander.defaults import DEFAULT_ROUTER_PORT as DEFAULT_ROUTER_PORT  # re-exported
from wander.ready import READY_FILE_ENV

ENV_PREFIX = "WANDER_"
# Variables of ours that are not settings.
ENV_RESERVED = ("WANDER_CONFIG", "WANDER_CONFIG_JSON", READY_FILE_ENV)
# docker-compose.yml's own variables before they became settings: what each is now.
ENV_RENAMED = {
    "WANDER_BASE_DRIVER": "WANDER_BASE_BRIDGE__DRIVER",
    "WANDER_SENSOR_DRIVER": "WANDER_SENSOR_BRIDGE__DRIVER",
    "WANDER_NETFT_HOST": "WANDER_SENSOR_BRIDGE__NETFT__HOST",
    "WANDER_PERSON_PATH": "WANDER_SENSOR_BRIDGE__PERSON__PATH",
    "WANDER_ROBOT_ROUTER": "WANDER_ZENOH__CONNECT",
}


class TlsConfig(Section):
    """TLS on the links (``tls/host:port`` endpoints), mutual when ``mtls``."""

    root_ca: str = Field(description="the lab CA certificate (PEM)")
    cert: str | None = Field(None, description="this host's certificate (PEM)")
    key: str | None = Field(None, description="this host's private key (PEM)", json_schema_extra=SECRET_FILE)
    mtls: bool = True


class SecurityConfig(Section):
    """Access control on the robot's router, default deny. Identities are
    certificate common names (mutual TLS) or usernames (user/password)."""

    enabled: bool = False
    control: list[str] = Field(default_factory=list,
                               description="may set parameters, release the e-stop, run sessions and recordings")
    telemetry: list[str] = Field(default_factory=list, description="may subscribe to telemetry and engage the e-stop")
    users_file: str | None = Field(None, description="router: 'user:password' lines", json_schema_extra=SECRET_FILE)
    robot: list[str] = Field(default_factory=list,
                             description="the identity of the robot's own services (their username, and with TLS "
                                         "their certificate's common name): everything")
    replay: list[str] = Field(default_factory=list,
                              description="identities that may run wander replay here: telemetry under a replay "
                                          "robot id only")
    ros_side_keys: list[str] = Field(
        default_factory=list,
        description="key expressions a link without credentials (the ROS side's router's) may publish to the "
                    "robot's services: the base's odometry and the ROS graph; set by wander up --profile robot from "
                    "base_bridge.ros2")
    ros_side_commands: list[str] = Field(
        default_factory=list,
        description="key expressions such a link may receive but never publish: the base's commands and hard "
                    "stop; set with ros_side_keys")




class ZenohConfig(Section):
    mode: Literal["peer", "client", "router"] = "peer"
    connect: list[str] = Field(default_factory=list, description="endpoints to connect to, e.g. tcp/10.0.0.2:7447")
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast_scouting: bool = Field(False, description="off by default: a lab network names its endpoints")
    config_file: str | None = Field(None, description="a native Zenoh JSON5 configuration applied first")
    lease_ms: int | None = Field(None, ge=200, le=60_000,
                                 description="how soon a silent peer is declared gone (Zenoh default 10 s)")
    tls: TlsConfig | None = None
    user: str | None = Field(None, description="user/password authentication")
    password: str | None = Field(None, json_schema_extra=SECRET)
    security: SecurityConfig = Field(default_factory=SecurityConfig)


class WanderConfig(Section):
    robot_id: str = "wander1"
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    diagnostics_period_s: float = Field(1.0, ge=0.1, le=60.0)
    realtime_priority: int | None = Field(
        None, ge=1, le=99,
        description="run the control loop's services (sensor bridge, admittance, base bridge) under "
                    "SCHED_FIFO at this priority, and the router one below (from 2; needs root or CAP_SYS_NICE); the "
                    "robot profile uses 10")
    cpu_wakeup_latency_us: int | None = Field(
        None, ge=0, le=10_000,
        description="while a control-loop service runs, ask Linux (PM QoS, /dev/cpu_dma_latency) to keep idle "
                    "cores in states that wake within this many microseconds; 0 keeps them polling. Costs "
                    "power; for the robot's computer (needs root); the robot profile uses 0")
    zenoh: ZenohConfig = Field(default_factory=ZenohConfig)
    admittance: AdmittanceConfig = Field(default_factory=AdmittanceConfig)
    sensor_bridge: SensorBridgeConfig = Field(default_factory=SensorBridgeConfig)
    base_bridge: BaseBridgeConfig = Field(default_factory=BaseBridgeConfig)
    optimizer: OptimizerConfig = Field(default_factory=OptimizerConfig)
    recorder: RecorderConfig = Field(default_factory=RecorderConfig)
    foxglove: FoxgloveConfig = Field(default_factory=FoxgloveConfig)
    console: ConsoleConfig = Field(default_factory=ConsoleConfig)

    @field_validator("robot_id")
    @classmethod
    def _robot_id(cls, v: str) -> str:
        return validate_robot_id(v)

    @model_validator(mode="after")
    def _base_no_faster_than_the_controller(self):
        # The base bridge's limit is the second line: it must never allow more
        # than the controller's own.
        lim, bb = self.admittance.limits, self.base_bridge
        if bb.accel_xy_max > lim.a_xy_max:
            raise ValueError(f"base_bridge.accel_xy_max = {bb.accel_xy_max:g} is above "
                             f"admittance.limits.a_xy_max = {lim.a_xy_max:g}")
        if bb.accel_w_max > lim.alpha_max:
            raise ValueError(f"base_bridge.accel_w_max = {bb.accel_w_max:g} is above "
                             f"admittance.limits.alpha_max = {lim.alpha_max:g}")
        return self


class ConfigError(Exception):
    """A configuration that does not validate; the message names each field."""


def _deep_merge(base: dict, extra: Mapping) -> dict:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def _parse_env_value(raw: str) -> Any:
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def _section_of(annotation: Any) -> type[BaseModel] | None:
    """The section a field holds (directly or as ``Section | None``), or None for a value."""
    for t in (annotation, *typing.get_args(annotation)):
        if isinstance(t, type) and issubclass(t, BaseModel):
            return t
    return None


def env_names(model: type[BaseModel] | None = None, prefix: str = ENV_PREFIX) -> tuple[list[str], list[str]]:
    """The environment variables that name a setting: (fields, sections); a
    section takes a JSON object."""
    fields, sections = [], []
    for field, info in (model or WanderConfig).model_fields.items():
        name = prefix + field.upper()
        sub = _section_of(info.annotation)
        if sub is None:
            fields.append(name)
        else:
            sections.append(name)
            more_fields, more_sections = env_names(sub, name + "__")
            fields += more_fields
            sections += more_sections
    return fields, sections


def _check_env_name(name: str, fields: list[str], sections: list[str]) -> None:
    upper = name.upper()
    if upper in fields or upper in sections or name in ENV_RESERVED:
        return
    close = [ENV_RENAMED[upper]] if upper in ENV_RENAMED else difflib.get_close_matches(upper, fields, n=1)
    hint = f"did you mean {close[0]}?" if close else "settings are WANDER_<SECTION>__<FIELD>, e.g. WANDER_ROBOT_ID"
    raise ConfigError(f"unknown environment variable {name} ({hint})")


def without_unknown_env(env: Mapping[str, str]) -> tuple[dict, list[str]]:
    """``env`` less the WANDER_* variables that name no setting, and one line
    about each left out (for the consoles, which must work whatever is set)."""
    fields, sections = env_names()
    kept, dropped = {}, []
    for name, raw in env.items():
        try:
            if name.startswith(ENV_PREFIX):
                _check_env_name(name, fields, sections)
            kept[name] = raw
        except ConfigError as exc:
            dropped.append(str(exc))
    return kept, dropped


def env_overrides(env: Mapping[str, str]) -> dict:
    """The settings in ``env``. A WANDER_* variable that names none is a
    ConfigError naming the closest one: a misspelt limit must not leave the
    default in force."""
    out: dict = {}
    fields, sections = env_names()
    for name, raw in env.items():
        if not name.startswith(ENV_PREFIX):
            continue
        _check_env_name(name, fields, sections)
        if name in ENV_RESERVED:
            continue
        path = [p.lower() for p in name[len(ENV_PREFIX):].split("__")]
        node = out
        for p in path[:-1]:
            node = node.setdefault(p, {})
        node[path[-1]] = _parse_env_value(raw)
    return out


def _match_field_case(model: type[BaseModel], data: dict) -> dict:
    """Environment names are case-insensitive; field names (M, D) are not."""
    out = {}
    for key, value in data.items():
        names = {n.lower(): n for n in model.model_fields}
        name = names.get(key.lower(), key)
        info = model.model_fields.get(name)
        sub = info.annotation if info is not None else None
        if isinstance(value, dict) and isinstance(sub, type) and issubclass(sub, BaseModel):
            value = _match_field_case(sub, value)
        out[name] = value
    return out


def _field_info(model: type[BaseModel], loc: tuple) -> Any:
    """The FieldInfo at ``loc`` inside ``model``, or None."""
    info = None
    current: Any = model
    for part in loc:
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        info = current.model_fields.get(str(part))
        if info is None:
            return None
        current = info.annotation
    return info


def _allowed_range(info: Any) -> str:
    if info is None:
        return ""
    lo = hi = None
    lo_op, hi_op = "", ""
    for m in info.metadata:
        if isinstance(m, annotated_types.Ge):
            lo, lo_op = m.ge, "<="
        elif isinstance(m, annotated_types.Gt):
            lo, lo_op = m.gt, "<"
        elif isinstance(m, annotated_types.Le):
            hi, hi_op = m.le, "<="
        elif isinstance(m, annotated_types.Lt):
            hi, hi_op = m.lt, "<"
    if lo is None and hi is None:
        return ""
    left = f"{lo} {lo_op} " if lo is not None else ""
    right = f" {hi_op} {hi}" if hi is not None else ""
    return f" (allowed: {left}value{right})"


def format_validation_error(model: type[BaseModel], err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = tuple(p for p in e["loc"] if not isinstance(p, int))
        dotted = ".".join(str(p) for p in e["loc"]) or "<root>"
        got = e.get("input")
        got_s = "" if isinstance(got, dict) else f" = {got!r}"
        lines.append(f"  {dotted}{got_s}: {e['msg']}{_allowed_range(_field_info(model, loc))}")
    return "invalid configuration:\n" + "\n".join(lines)


def warn_if_readable(path: str | os.PathLike, why: str) -> bool:
    """Warn (on stderr) when a file that holds a secret can be read by its
    group or by everyone; True when it warned. Nothing on a file that is gone."""
    import stat
    import sys

    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    if not mode & (stat.S_IRWXG | stat.S_IRWXO):
        return False
    print(f"wander: warning: {path} is readable by others (mode {stat.filemode(mode)}) and {why}; "
          f"fix: chmod 600 {path}", file=sys.stderr)
    return True


def _holds_secret(model: type, data) -> bool:
    """Whether TOML data sets a field marked SECRET, anywhere in the model."""
    if not isinstance(data, dict):
        return False
    for name, value in data.items():
        info = model.model_fields.get(name)
        if info is None:
            continue
        if secret_kind(info) is True and value not in (None, ""):
            return True
        sub = info.annotation
        for candidate in getattr(sub, "__args__", (sub,)):
            if isinstance(candidate, type) and issubclass(candidate, Section) and _holds_secret(candidate, value):
                return True
    return False


def load_config(
    file: str | os.PathLike | None = None,
    env: Mapping[str, str] | None = None,
    overrides: Mapping | None = None,
) -> WanderConfig:
    env = os.environ if env is None else env
    data: dict = {}
    if env.get("WANDER_CONFIG_JSON"):
        try:
            data = json.loads(env["WANDER_CONFIG_JSON"])
        except json.JSONDecodeError as exc:
            raise ConfigError(f"WANDER_CONFIG_JSON is not valid JSON: {exc}") from None
    file = file or env.get("WANDER_CONFIG")
    if file:
        path = Path(file)
        try:
            from_file = tomllib.loads(path.read_text())
            if _holds_secret(WanderConfig, from_file):
                warn_if_readable(path, "it holds a password or a token")
            data = _deep_merge(data, from_file)
        except OSError as exc:
            raise ConfigError(f"cannot read configuration file {path}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"configuration file {path} is not valid TOML: {exc}") from None
    data = _deep_merge(data, _match_field_case(WanderConfig, env_overrides(env)))
    if overrides:
        data = _deep_merge(data, overrides)
    try:
        return WanderConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(WanderConfig, exc)) from None
