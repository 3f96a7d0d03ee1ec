"""``wander up`` and ``wander run``: a whole local stack, or one service."""

from __future__ import annotations

from wander.consoles.cli.common import add_common, config_from_args, port_number, subject_arg
from wander.consoles.services import SERVICES
from wander.defaults import DEFAULT_ROUTER_PORT as DEFAULT_PORT
from wander.params import H_MAX


def add_parsers(sub) -> None:
    _up_parser(sub)
    _run_parser(sub)


def _up_parser(sub) -> None:
    p = sub.add_parser("up", help="start the whole local stack (mock drivers), each service its own process")
    p.add_argument("--profile", choices=["sim", "robot", "lab"], default="sim",
                   help="sim: everything with mock drivers; robot: the secured router, bridges, controller "
                        "(needs --config with TLS, users and access control, or --insecure); lab: optimizer, "
                        "recorder and the Foxglove bridge against the robot's router (--connect)")
    p.add_argument("--port", type=port_number, default=None,
                   help=f"router port on loopback (default {DEFAULT_PORT}; 0: one the system chooses, said at start); "
                        "a secured robot profile takes its "
                        "ports from zenoh.listen")
    p.add_argument("--insecure", action="store_true",
                   help="robot profile without TLS or access control, its router on loopback only (a bench "
                        "with no network)")
    p.add_argument("--path", help="the simulated person's path (built-in name or JSON file)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.add_argument("--foxglove", action="store_true",
                   help="also run the Foxglove live bridge (ws://127.0.0.1:8765; the lab profile runs it anyway)")
    p.add_argument("--tune", metavar="SUBJECT", type=subject_arg, help="also run the optimizer and the simulated subject, and tune SUBJECT "
                   f"in a {H_MAX}-comparison session; stops when it is done")
    add_common(p)
    p.set_defaults(fn=cmd_up)


def cmd_up(args) -> int:
    from wander.consoles.launcher import up

    cfg = config_from_args(args)
    if args.tune:  # checked before anything starts, as the tuning session will
        from wander.bus.messages import ProfileRequest
        from wander.consoles.failures import validated

        validated(ProfileRequest, {"subject": "--tune"}, subject=args.tune)
    return up(cfg, args)


def _run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one service against any Zenoh endpoint")
    p.add_argument("service", choices=sorted(SERVICES))
    add_common(p)
    p.set_defaults(fn=cmd_run)


def cmd_run(args) -> int:
    from wander.bus.runtime import setup_logging
    from wander.consoles.services import service_class

    cfg = config_from_args(args)
    setup_logging(cfg.log_level)
    return service_class(args.service)(cfg).run()
