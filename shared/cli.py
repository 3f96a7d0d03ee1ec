"""The ``wander`` command line."""

from __future__ import annotations

import argparse
import json
import sys
import time

from wander.config import ConfigError, WanderConfig, load_config
from wander.services import SERVICES

DEFAULT_PORT = 7447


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


def config_from_args(args: argparse.Namespace, default_connect: bool = False) -> WanderConfig:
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
    cfg = load_config(args.config, overrides=over)
    if default_connect and not cfg.zenoh.connect and not cfg.zenoh.multicast_scouting:
        cfg.zenoh.connect = [f"tcp/127.0.0.1:{DEFAULT_PORT}"]
    return cfg


# ----- commands ---------------------------------------------------------------------------
def cmd_run(args) -> int:
    from wander.runtime import setup_logging
    from wander.services import service_class

    cfg = config_from_args(args)
    setup_logging(cfg.log_level)
    return service_class(args.service)(cfg).run()


def cmd_up(args) -> int:
    from wander.launcher import up

    cfg = config_from_args(args)
    return up(cfg, args)


def _console(args):
    from wander.keys import Keys
    from wander.session import open_session

    cfg = config_from_args(args, default_connect=True)
    return open_session(cfg.zenoh), Keys(cfg.robot_id)


def _print(msg) -> None:
    print(json.dumps(msg.model_dump(), indent=2))


def _consoled(fn):
    """Run a console command with a session, turning refusals into exit 1."""
    def wrapper(args) -> int:
        from wander.errors import RequestRejected
        from wander.session import Unreachable

        session, keys = _console(args)
        try:
            return fn(args, session, keys)
        except RequestRejected as exc:
            print(f"refused: {exc.reason}", file=sys.stderr)
            return 1
        except Unreachable as exc:
            print(f"unreachable: {exc}", file=sys.stderr)
            return 1
        finally:
            session.close()
    return wrapper


@_consoled
def cmd_estop(args, session, keys) -> int:
    from wander.messages import EStop, EStopRelease, SafetyState
    from wander.session import CONTROL, request

    if args.release:
        _print(request(session, keys.estop_release, EStopRelease(source=args.source, reason=args.reason), SafetyState))
        return 0
    pub = session.declare_publisher(keys.estop, **CONTROL)
    pub.put(EStop(stamp=time.time(), engaged=True, source=args.source, reason=args.reason).to_bytes())
    time.sleep(0.2)  # let the sample leave before the session closes
    print("e-stop engaged; release with: wander estop --release")
    return 0


@_consoled
def cmd_params(args, session, keys) -> int:
    from wander.messages import AdmittanceParams, ParamsRequest
    from wander.session import request

    if args.M is None and args.D is None:
        _print(request(session, keys.params_get, None, AdmittanceParams))
        return 0
    if args.M is None or args.D is None:
        print("give both --M and --D", file=sys.stderr)
        return 2
    req = ParamsRequest(M=args.M, D=args.D, Jz=args.Jz, Dz=args.Dz, eta=args.eta)
    _print(request(session, keys.params_set, req, AdmittanceParams))
    return 0


@_consoled
def cmd_tare(args, session, keys) -> int:
    from wander.messages import TareReply, TareRequest
    from wander.session import request

    _print(request(session, keys.tare, TareRequest(samples=args.samples), TareReply, timeout_s=10.0))
    return 0


@_consoled
def cmd_status(args, session, keys) -> int:
    from wander.messages import AdmittanceParams, SafetyState
    from wander.session import request

    _print(request(session, keys.safety_get, None, SafetyState))
    _print(request(session, keys.params_get, None, AdmittanceParams))
    alive = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in session.liveliness().get(keys.alive(), timeout=1.0) if r.ok)
    print("services alive:", ", ".join(alive) or "none")
    return 0


def cmd_bench(args) -> int:
    from wander.bench_loop import bench_loop

    cfg = config_from_args(args)
    result = bench_loop(cfg, seconds=args.seconds, rate_hz=args.rate, progress=not args.json)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>16}: {v}")
    return 0


def cmd_keys(args) -> int:
    from wander.keys import markdown_table

    print(markdown_table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wander", description="WANDER control stack: services, consoles and benchmarks.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("up", help="start the whole local stack (mock drivers), each service its own process")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"router port on 127.0.0.1 (default {DEFAULT_PORT})")
    p.add_argument("--path", help="the simulated person's path (built-in name or JSON file)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: until Ctrl-C)")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    add_common(p)
    p.set_defaults(fn=cmd_up)

    p = sub.add_parser("run", help="run one service against any Zenoh endpoint")
    p.add_argument("service", choices=sorted(SERVICES))
    add_common(p)
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("estop", help="engage the e-stop (or release it with --release)")
    p.add_argument("--release", action="store_true", help="explicitly release the latched e-stop")
    p.add_argument("--reason", default="operator", help="why (logged with the event)")
    p.add_argument("--source", default="console", help="who (logged with the event)")
    add_common(p)
    p.set_defaults(fn=cmd_estop)

    p = sub.add_parser("params", help="show the admittance parameters, or set them with --M and --D")
    for name in ("M", "D", "Jz", "Dz", "eta"):
        p.add_argument(f"--{name}", type=float)
    add_common(p)
    p.set_defaults(fn=cmd_params)

    p = sub.add_parser("tare", help="re-zero the FT sensor (the person must be at rest)")
    p.add_argument("--samples", type=int, default=300)
    add_common(p)
    p.set_defaults(fn=cmd_tare)

    p = sub.add_parser("status", help="safety state, parameters and live services")
    add_common(p)
    p.set_defaults(fn=cmd_status)

    p = sub.add_parser("bench", help="benchmarks that print numbers")
    bsub = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bsub.add_parser("loop", help="wrench -> command latency of the three-process loop over Zenoh")
    b.add_argument("--seconds", type=float, default=30.0)
    b.add_argument("--rate", type=float, default=1000.0, help="sensor rate in Hz")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    add_common(b)
    b.set_defaults(fn=cmd_bench)

    p = sub.add_parser("keys", help="print the key-expression table (Markdown)")
    p.set_defaults(fn=cmd_keys)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except ConfigError as exc:
        print(f"wander: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
