"""What every command group shares: the configuration flags and how a
command turns them into its configuration, the argparse types, and the
one-shot console's session (``_consoled``).

Only what a parser needs is imported at module level: the configuration's
models, numpy and Zenoh load inside the functions that use them."""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys

from wander.defaults import DEFAULT_ROUTER_PORT as DEFAULT_PORT


def _set_path(data: dict, dotted: str, raw: str) -> None:
    node = data
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    try:
        node[parts[-1]] = json.loads(raw)
    except json.JSONDecodeError:
        node[parts[-1]] = raw


def add_common(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("configuration (file < environment WANDER_* < these flags)")
    g.add_argument("--config", metavar="FILE", help="a TOML configuration file (also WANDER_CONFIG)")
    g.add_argument("--robot-id", help="robot namespace: keys are wander/<robot-id>/...")
    g.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable)")
    g.add_argument("--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint to listen on (repeatable)")
    g.add_argument("--mode", choices=["peer", "client", "router"], help="Zenoh mode")
    g.add_argument("--multicast", action="store_true", default=None, help="enable multicast scouting")
    g.add_argument("--log-level", choices=["debug", "info", "warning", "error"])
    g.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override any setting, e.g. --set admittance.limits.v_xy_max=0.8 (repeatable)")


def config_from_args(args: argparse.Namespace, default_connect: bool = False, env: dict | None = None):
    from wander.config import ConfigError, load_config

    over: dict = {}
    if args.robot_id:
        over["robot_id"] = args.robot_id
    if args.log_level:
        over["log_level"] = args.log_level
    z = over.setdefault("zenoh", {})
    if args.connect:
        z["connect"] = args.connect
    if args.listen:
        z["listen"] = args.listen
    if args.mode:
        z["mode"] = args.mode
    if args.multicast:
        z["multicast_scouting"] = True
    for item in args.set:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected SECTION.FIELD=VALUE")
        key, _, raw = item.partition("=")
        _set_path(over, key.strip(), raw.strip())
    cfg = load_config(args.config, env=env, overrides=over)
    if default_connect and not cfg.zenoh.connect and not cfg.zenoh.multicast_scouting:
        cfg.zenoh.connect = [f"tcp/127.0.0.1:{DEFAULT_PORT}"]
    return cfg


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0 (the system chooses) to 65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port (0 to 65535; 0: one the system chooses)")
    return port


def subject_arg(value: str) -> str:
    """A subject id flag, checked by the one rule (it names files)."""
    from wander.names import check_subject

    try:
        return check_subject(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def console_config(args):
    """A one-shot console is a Zenoh client of the router unless the
    configuration says otherwise: a fresh peer session sends before its
    routes exist; a client's router already has them."""
    # A console must work whatever is exported (the e-stop above all): an
    # unknown WANDER_* variable is said and left out; services refuse it.
    from wander.config import without_unknown_env

    env, unknown = without_unknown_env(os.environ)
    for line in unknown:
        print(f"wander: {line}; ignored by this console", file=sys.stderr)
    cfg = config_from_args(args, default_connect=True, env=env)
    if "mode" not in cfg.zenoh.model_fields_set:
        cfg.zenoh.mode = "client"
    if cfg.zenoh.mode == "client":
        # A robot's configuration names its router's listeners; a console
        # started with it (on the robot) connects, it does not listen.
        cfg.zenoh.listen = []
    return cfg


# How long a one-shot console waits for the services it needs.
WAIT_FOR_SERVICES_S = 3.0


def _print(msg) -> None:
    print(json.dumps(msg.model_dump(), indent=2))


def _consoled(*needs: str, check=None):
    """Run a console command with a session, once the services it ``needs``
    are alive. ``check(args, cfg)`` validates the arguments first: a mistake
    is said before any connection is tried. Refusals and unreachable services
    go to the one error path (wander.consoles.failures). The command keeps
    its name and module (functools.wraps): it is its group's handler."""
    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(args) -> int:
            cfg = args.console_cfg = console_config(args)
            if check is not None:
                check(args, cfg)
            import zenoh

            from wander.bus.contract import Keys
            from wander.bus.session import open_session
            from wander.consoles.failures import no_session
            from wander.consoles.robot import wait_for_services

            keys = Keys(cfg.robot_id)
            try:
                session = open_session(cfg.zenoh)
            except zenoh.ZError as exc:
                raise no_session(cfg.zenoh, exc) from None
            try:
                if needs:
                    wait_for_services(session, keys, needs, WAIT_FOR_SERVICES_S)
                return fn(args, session, keys)
            finally:
                session.close()
        return wrapper
    return decorate
