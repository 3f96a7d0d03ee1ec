"""The running robot's consoles: ``wander estop``, ``params``, ``tare``, ``status``."""

from __future__ import annotations

import sys

from wander.consoles.cli.common import _consoled, _print, add_common
from wander.consoles.failures import UsageError


def add_parsers(sub) -> None:
    _estop_parser(sub)
    _params_parser(sub)
    _tare_parser(sub)
    _status_parser(sub)


def _estop_parser(sub) -> None:
    p = sub.add_parser("estop", help="engage the e-stop (or release it with --release)")
    p.add_argument("--release", action="store_true", help="explicitly release the latched e-stop")
    p.add_argument("--reason", default="operator", help="why (logged with the event)")
    p.add_argument("--source", default="console", help="who (logged with the event)")
    add_common(p)
    p.set_defaults(fn=cmd_estop)


@_consoled()  # no wait: the e-stop goes out at once, and is confirmed or fails loudly
def cmd_estop(args, session, keys) -> int:
    from wander.consoles.robot import engage_estop, process_age_s, release_estop

    if args.release:
        outcome = release_estop(session, keys, args.source, args.reason)
    else:
        outcome = engage_estop(session, keys, args.source, args.reason)
    print(outcome.describe(process_age_s()), file=sys.stdout if outcome.ok else sys.stderr)
    if outcome.ok and not args.release:
        print("release with: wander estop --release")
    return 0 if outcome.ok else 1


# The admittance parameters' flags and units, in the order the controller takes them.
PARAM_UNITS = {"M": "kg", "D": "N s/m", "Jz": "kg m^2", "Dz": "N m s/rad", "eta": "(no unit)"}


def _params_parser(sub) -> None:
    p = sub.add_parser("params", help="show the admittance parameters, or set them with --M and --D")
    for name in ("M", "D", "Jz", "Dz", "eta"):
        p.add_argument(f"--{name}", type=float)
    add_common(p)
    p.set_defaults(fn=cmd_params)


def _check_params(args, cfg, flag: str = "--") -> None:
    """Before any connection: both of --M and --D, each value finite and
    inside the bounds of this console's configuration (Table I's box unless
    configured: wander.params); the controller checks its own again.
    ``flag``: how the person gave them (``--pbo `` for the protocol's pair)."""
    import math

    given = {n: getattr(args, n) for n in PARAM_UNITS if getattr(args, n) is not None}
    if given and (args.M is None or args.D is None):
        raise UsageError("give both --M and --D (Jz, Dz and eta follow Table I's rule when left out)")
    for name, value in given.items():
        bound = getattr(cfg.admittance.bounds, name)
        if not (math.isfinite(value) and bound.contains(value)):
            raise UsageError(f"{flag}{name} {value:g} is outside the allowed {bound.lo:g} to {bound.hi:g} "
                             f"{PARAM_UNITS[name]} (admittance.bounds.{name})")


@_consoled("admittance", check=_check_params)
def cmd_params(args, session, keys) -> int:
    from wander.bus.messages import AdmittanceParams, ParamsRequest
    from wander.bus.session import request

    if args.M is None:
        _print(request(session, keys.params_get, None, AdmittanceParams))
        return 0
    req = ParamsRequest(M=args.M, D=args.D, Jz=args.Jz, Dz=args.Dz, eta=args.eta)
    _print(request(session, keys.params_set, req, AdmittanceParams))
    return 0


def _tare_parser(sub) -> None:
    p = sub.add_parser("tare", help="re-zero the FT sensor (the person must be at rest)")
    p.add_argument("--samples", type=int, default=None,
                   help="samples to average (default: the controller's admittance.tare_samples)")
    add_common(p)
    p.set_defaults(fn=cmd_tare)


def _check_tare(args, cfg) -> None:
    from wander.bus.messages import TareRequest
    from wander.consoles.failures import validated

    args.request = validated(TareRequest, {"samples": "--samples"}, samples=args.samples)


@_consoled("admittance", check=_check_tare)
def cmd_tare(args, session, keys) -> int:
    from wander.bus.messages import TareReply
    from wander.bus.session import request

    _print(request(session, keys.tare, args.request, TareReply, timeout_s=10.0))
    return 0


def _status_parser(sub) -> None:
    p = sub.add_parser("status", help="safety state, parameters and live services")
    add_common(p)
    p.set_defaults(fn=cmd_status)


@_consoled("admittance", "base_bridge")
def cmd_status(args, session, keys) -> int:
    from wander.bus.messages import AdmittanceParams, BaseState, SafetyState
    from wander.bus.session import alive_services, request

    safety = request(session, keys.safety_get, None, SafetyState)
    base = request(session, keys.base_state_get, None, BaseState)
    _print(safety)
    _print(request(session, keys.params_get, None, AdmittanceParams))
    _print(base)
    print(f"safety: {safety.state}" + (f" - {safety.reason}" if safety.reason else ""))
    print(f"e-stop latches: controller {'ENGAGED' if safety.estop_latched else 'released'}, "
          f"base bridge {'ENGAGED' if base.estop_latched else 'released'}")
    if base.standstill_fault:
        hard = ("engaged" if base.hard_stop else "released" if base.hard_stop_available else
                "NOT AVAILABLE (configure base_bridge.ros2.hard_stop_topic)")
        print(f"!!! standstill check failed: {base.standstill_fault} - {base.standstill_detail}; hard stop "
              f"{hard}. Check the base; release (wander estop --release) once it stands still !!!", file=sys.stderr)
    if base.release_check:
        print(f"last release after a standstill fault: {base.release_check}")
    if safety.estop_latched != base.estop_latched:
        print("!!! the two latches disagree: run wander estop (to stop) or wander estop --release (to "
              "release both) !!!", file=sys.stderr)
    print("services alive:", ", ".join(sorted(alive_services(session, keys.alive()))) or "none")
    return 0
