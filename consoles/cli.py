"""The ``wander`` command line."""

from __future__ import annotations

from wander.consoles import quiet_start  # first: a Ctrl-C while starting is one line

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

# Pydantic looks for plugins among every installed package's entry points the
# first time a model is built: a quarter of a second of a console's start on a
# busy machine (measured), for plugins this stack does not use. Its services,
# started through this command line, inherit the setting.
os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")

# Only what the parser needs is imported here: `wander --help`, and a mistyped
# flag, answer before the configuration's models or numpy are loaded.
from wander.consoles.failures import UsageError, explain
from wander.consoles.services import SERVICES
from wander.defaults import DEFAULT_ROUTER_PORT as DEFAULT_PORT
from wander.defaults import TUNING_LAP_S
from wander.params import H_MAX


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


# ----- commands ---------------------------------------------------------------------------
def cmd_run(args) -> int:
    from wander.bus.runtime import setup_logging
    from wander.consoles.services import service_class

    cfg = config_from_args(args)
    setup_logging(cfg.log_level)
    return service_class(args.service)(cfg).run()


def cmd_up(args) -> int:
    from wander.consoles.launcher import up

    cfg = config_from_args(args)
    if args.tune:  # checked before anything starts, as the tuning session will
        from wander.bus.messages import ProfileRequest
        from wander.consoles.failures import validated

        validated(ProfileRequest, {"subject": "--tune"}, subject=args.tune)
    return up(cfg, args)


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0 (the system chooses) to 65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port (0 to 65535; 0: one the system chooses)")
    return port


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
    go to the one error path (wander.consoles.failures)."""
    def decorate(fn):
        def wrapper(args) -> int:
            cfg = args.console_cfg = console_config(args)
            if check is not None:
                check(args, cfg)
            import zenoh

            from wander.bus.keys import Keys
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


def cmd_bench(args) -> int:
    from wander.evaluation.bench.loop import bench_loop

    cfg = config_from_args(args)
    result = bench_loop(cfg, seconds=args.seconds, rate_hz=args.rate, progress=not args.json,
                        robot_tuning=not args.no_robot_tuning)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>16}: {v}")
    return 0


def cmd_bench_pbo(args) -> int:
    from wander.evaluation.bench.pbo import bench_pbo, glis_available, load_problems, more_answers_table, table

    from wander.evaluation.bench.cospar import VARIANTS as COSPAR_VARIANTS

    optimizers = list(args.optimizers) + [v for a in args.anchors for v in COSPAR_VARIANTS if a == "cospar"]
    if "glis" in optimizers and not glis_available():
        print("wander bench pbo: the reference 'glis' is not installed; install the benchmark extra "
              "(pip install -e '.[bench]') or pass --optimizers wander", file=sys.stderr)
        return 2
    problems = load_problems(args.problems)
    result = bench_pbo(problems, args.budgets, args.oracle, args.seeds, optimizers, workers=args.workers,
                       progress=True, problems_file=args.problems)
    if args.json:
        print(json.dumps(result))
    else:
        print(table(result["summary"]))
        print()
        print(more_answers_table(result["summary"]))
    return 0


def _check_tune(args, cfg) -> None:
    """Before any connection: the subject, body and budget as the optimizer
    will validate them, a readable answers file, a terminal for the interactive mode."""
    from wander.bus.messages import SessionStart
    from wander.consoles.failures import reading_file, validated
    from wander.consoles.tuning import parse_answers

    if args.abandon:
        return
    if not args.subject:
        raise UsageError("name the subject (--subject), or --abandon the open session")
    args.mass = args.mass if args.mass is not None else cfg.sensor_bridge.person.mass_kg
    args.height = args.height if args.height is not None else cfg.sensor_bridge.person.height_m
    validated(SessionStart, {"subject": "--subject", "body_mass_kg": "--mass", "height_m": "--height",
                             "max_evals": "--max-evals", "seed": "--seed"},
              subject=args.subject, body_mass_kg=args.mass, height_m=args.height, max_evals=args.max_evals,
              seed=args.seed)
    args.answer_list = None
    if args.answers:
        with reading_file(args.answers) as text:
            try:
                args.answer_list = parse_answers(text)
            except ValueError as exc:
                raise UsageError(f"--answers {args.answers}: {exc}") from None
    elif not args.simulated and not sys.stdin.isatty():
        raise UsageError("interactive mode needs a terminal; use --answers FILE or --simulated")


@_consoled("optimizer", check=_check_tune)
def cmd_tune(args, session, keys) -> int:
    from pathlib import Path

    from wander.consoles.tuning import TuningConsole, comparisons_table, kept_message, result_message

    cfg = args.console_cfg
    console = args.console = TuningConsole(session, keys, cfg, graded=getattr(args, "graded", False))
    if args.abandon:
        return _abandon(console, args.yes)
    st = console.start(args.subject, args.mass, args.height, args.max_evals, args.seed, not args.no_prior)
    try:
        if args.answer_list is not None:
            st = console.run_scripted(st, iter(args.answer_list))
        elif args.simulated:
            st = console.run_scripted(st, None)
        else:
            st = console.run_interactive(st)
    except KeyboardInterrupt:
        print("\n" + kept_message(console.last or st, args.subject))
        return 130
    if (args.answers or args.simulated) and st.iteration >= st.max_comparisons and not st.finished:
        st = console.finish()
    if st.answers and (args.answers or args.simulated or st.finished):
        print("\n" + comparisons_table(st) + "\n")
    if not st.finished:
        print(kept_message(st, args.subject))
        return 0
    png = console.picture(Path(args.png or f"{cfg.optimizer.data_dir}/surrogate-{st.session_id}.png"))
    for line in result_message(st, args.subject):
        print(line)
    print(f"surrogate picture: {png.resolve()}")
    return 0


def _abandon(console, yes: bool) -> int:
    st = console.status()
    if not st.session_id or st.finished or st.abandoned:
        print("no open tuning session to abandon")
        return 0
    what = f"session {st.session_id} for {st.subject} ({st.iteration} of {st.max_comparisons} answered)"
    if not yes:
        if not sys.stdin.isatty():
            print(f"wander tune --abandon: confirm with --yes to close {what} without a result", file=sys.stderr)
            return 2
        if input(f"abandon {what}? Nothing goes to the profile. Type the subject id to confirm: ").strip() != st.subject:
            print("not abandoned")
            return 1
    st = console.abandon()
    print(f"abandoned {what}: no result, the subject's profile is unchanged; the log is kept")
    return 0


def _check_profiles(args, cfg) -> None:
    from wander.bus.messages import ProfileRequest
    from wander.consoles.failures import validated

    args.request = validated(ProfileRequest, {"subject": "--apply"}, subject=args.apply) if args.apply else None


@_consoled("optimizer", check=_check_profiles)
def cmd_profiles(args, session, keys) -> int:
    from wander.bus.messages import AdmittanceParams, ProfileList
    from wander.bus.session import request

    if args.request is not None:
        _print(request(session, keys.profiles_apply, args.request, AdmittanceParams, timeout_s=6.0))
        return 0
    plist = request(session, keys.profiles_list, None, ProfileList)
    if not plist.profiles:
        print("no stored profiles")
    for p in plist.profiles:
        print(f"{p.subject:<16} {p.body_mass_kg:5.1f} kg {p.height_m:4.2f} m  M = {p.params.M:6.2f} kg  "
              f"D = {p.params.D:6.2f} N s/m  {p.date}  session {p.session_id}"
              + (f"  ({len(p.history)} results in its history)" if len(p.history) > 1 else ""))
    return 0


def cmd_bench_faults(args) -> int:
    import tempfile

    from wander.evaluation.bench.faults import FAULTS, bench_faults, table
    from wander.evaluation.bench.standstill import bench_standstill, row_names
    from wander.evaluation.bench.standstill import table as standstill_table

    standstill_names = row_names()
    unknown = [f for f in args.only or [] if f not in FAULTS and f not in standstill_names and f != "lab flood"]
    if unknown:
        print(f"wander bench faults: unknown fault {unknown[0]!r}; known: "
              f"{', '.join([*FAULTS, *standstill_names, 'lab flood'])}", file=sys.stderr)
        return 2
    from wander.consoles.lab_flood import LAB_FLOOD, bench_lab_flood
    from wander.consoles.lab_flood import table as flood_table

    cfg = config_from_args(args)
    only = [f for f in args.only or [] if f in FAULTS]
    rows = bench_faults(cfg, only, progress=True) if (only or not args.only) else []
    only_standstill = [f for f in args.only or [] if f in standstill_names]
    standstill = (bench_standstill(cfg, only_standstill, Path(tempfile.mkdtemp(prefix="wander-standstill-")))
                  if (only_standstill or not args.only) else [])
    flood = None
    if not args.only or LAB_FLOOD in args.only:
        if rows or standstill:
            # After a dozen stacks opened and closed in this process its
            # flood check has twice missed a service's liveliness token that
            # a fresh process sees: the flood runs in one of its own.
            env = dict(os.environ, WANDER_CONFIG_JSON=cfg.model_dump_json())
            r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "bench", "faults", "--only", LAB_FLOOD,
                                "--json"], env=env, stdout=subprocess.PIPE, text=True)
            if r.returncode != 0:
                print(f"wander bench faults: the lab flood failed (exit {r.returncode})", file=sys.stderr)
                return 1
            flood = json.loads(r.stdout)["lab_flood"]
        else:
            flood = bench_lab_flood(cfg, progress=True)
    if args.json:
        print(json.dumps({"faults": rows, "standstill": standstill, "lab_flood": flood}))
    else:
        print("\n\n".join(t for t in (rows and table(rows), standstill and standstill_table(standstill),
                                        flood and flood_table(flood)) if t))
    return 0


def cmd_bench_recorder(args) -> int:
    from wander.evaluation.bench.recorder import bench_recorder

    cfg = config_from_args(args)
    print(json.dumps(bench_recorder(cfg, args.seconds, progress=not args.json)))
    return 0


def cmd_bench_console(args) -> int:
    from wander.consoles.web.bench import bench_console, table

    cfg = config_from_args(args)
    r = bench_console(cfg, args.seconds, args.pages, args.slow_pages, progress=not args.json)
    print(json.dumps(r) if args.json else table(r))
    return 0


def cmd_bench_trials(args) -> int:
    from wander.evaluation.bench.trials import bench_trials, checks, table

    cfg = config_from_args(args)
    say = None if args.json else (lambda r: print(f"  {r['path']:<10} M = {r['M']:5.1f} D = {r['D']:5.1f}: "
                                                   f"push {r['push_n']:6.1f} N, {100 * r['at_limit']:.2f} % at a limit",
                                                   file=sys.stderr, flush=True))
    rows = bench_trials(cfg, args.paths, args.seconds, args.calibrated, progress=say)
    failed = checks(rows)
    if args.json:
        print(json.dumps({"rows": rows, "failed": failed}))
    else:
        print(table(rows))
        print("\n".join(f"NOT MET: {f}" for f in failed) or "tuning walk: under 1 % of samples at a limit for every "
              "set; the push per walking speed at the highest D at least twice the lowest's")
    return 1 if failed else 0


def cmd_bench_demo(args) -> int:
    from wander.evaluation.demo import bench_demo

    say = None if args.json else (lambda r: print(f"  seed {r['seed']}: result ({r['best'][0]:.1f}, {r['best'][1]:.1f})"
                                                   f", hidden optimum ({r['optimum'][0]:.1f}, {r['optimum'][1]:.1f})"
                                                   f": {r['error_box']:.3f} of the box", file=sys.stderr, flush=True))
    out = bench_demo(range(args.seeds), args.grid, args.workers, progress=say)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"make run's subject over {args.seeds} seeds: distance of the result from its hidden optimum "
              f"median {out['median']:.3f}, worst {out['worst']:.3f}, mean {out['mean']:.3f} of the box")
    return 0


def cmd_bench_cli(args) -> int:
    from wander.evaluation.bench.cli import bench_cli, table

    cfg = config_from_args(args)
    say = None if args.json else (lambda r: print(f"  {r['command']:<16} {r['load']:<9} {r['answered']}/{r['runs']} "
                                                   f"answered, p50 {r['p50_s'] or float('nan'):.3f} s", file=sys.stderr,
                                                   flush=True))
    rows = bench_cli(cfg, args.runs, robot_tuning=args.robot_tuning, progress=say)
    print(json.dumps(rows) if args.json else table(rows))
    return 0 if all(r["answered"] == r["runs"] for r in rows) else 1


def cmd_bench_prior(args) -> int:
    from wander.evaluation.bench.prior import bench_prior

    print(json.dumps(bench_prior(args.seeds, args.budget, args.target_gap)))
    return 0


def cmd_recover(args) -> int:
    from pathlib import Path

    from wander.recorder.mcap_log import is_complete, recover

    src = Path(args.file)
    if not src.exists():
        print(f"wander recover: no such file {src}", file=sys.stderr)
        return 2
    if is_complete(src) and not args.force:
        print(f"{src} is complete; nothing to recover (--force rewrites it anyway)")
        return 0
    dst = Path(args.output) if args.output else src.with_suffix(".recovered.mcap")
    kept = recover(src, dst)
    print(f"{dst}: {kept['messages']} messages on {kept['channels']} channels kept "
          f"(read {kept['bytes_read']} of {src.stat().st_size} bytes)")
    return 0


def _check_record(args, cfg) -> None:
    from wander.bus.messages import Mark, RecordStart
    from wander.consoles.failures import validated

    args.request = None
    if args.action == "start":
        args.request = validated(RecordStart, {"name": "--name", "subject": "--subject", "condition": "--condition"},
                                 name=args.name, subject=args.subject, condition=args.condition)
    elif args.action == "mark":
        args.request = validated(Mark, {"kind": "--kind"}, kind=args.kind or "mark", detail={"note": args.note or ""})


@_consoled("recorder", check=_check_record)
def cmd_record(args, session, keys) -> int:
    from wander.bus.messages import RecordStatus
    from wander.bus.session import request

    key = {"start": keys.record_start, "stop": keys.record_stop, "mark": keys.record_mark,
           "status": keys.record_status}[args.action]
    _print(request(session, key, args.request, RecordStatus))
    return 0


def cmd_metrics(args) -> int:
    if args.live:
        if args.files:
            raise UsageError("give recordings or --live, not both")
        return cmd_live_metrics(args)
    if not args.files:
        raise UsageError("give one or more FILE.mcap, or --live")
    from wander.consoles.failures import check_recording, reading_recording
    from wander.evaluation.metrics import Metrics, empty_because
    from wander.evaluation.recordings import file_metrics

    for f in args.files:  # every file checked before any is read
        check_recording(f)
    rows = []
    for f in args.files:
        with reading_recording(f):
            rows += file_metrics(f, args.by_condition, args.jerk_filter_hz)
    if args.json:
        print(json.dumps(rows))
        return 0

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    print(f"{'file':<36} {'condition':<10} {'E_L [N]':>9} {'E_A [Nm]':>9} {'J_mean':>9} {'dist [m]':>9} {'angle':>7}")
    for r in rows:
        why = empty_because(Metrics(**{k: r[k] for k in Metrics.__dataclass_fields__}))
        print(f"{Path(r['file']).name[-36:]:<36} {r['condition']:<10} {num(r['E_L'], '9.3f')} {num(r['E_A'], '9.3f')} "
              f"{num(r['J_mean'], '9.3f')} {r['distance_m']:9.2f} {r['angle_rad']:7.2f}" + (f"  ({why})" if why else ""))
    return 0


@_consoled()  # what it reads may be a replay, with no services alive under its id
def cmd_live_metrics(args, session, keys) -> int:
    from wander.consoles.live_metrics import live_windows

    heard_nothing = True
    if not args.json:
        print(f"metrics of the live bus under robot '{keys.robot_id}', {args.seconds:g} s windows "
              f"(Ctrl-C stops)", flush=True)
        print(f"{'window':>6} {'E_L [N]':>9} {'E_A [Nm]':>9} {'J_mean':>9} {'dist [m]':>9} {'angle':>7} "
              f"{'wrenches':>9} {'odoms':>6}", flush=True)
    try:
        for row in live_windows(session, keys, args.seconds, args.windows, args.jerk_filter_hz):
            heard = row["wrench_samples"] and row["odom_samples"]
            heard_nothing = heard_nothing and not heard
            if args.json:
                print(json.dumps(row), flush=True)
            elif not heard:
                print(f"{row['window']:>6} nothing heard: {row['wrench_samples']} wrenches, {row['odom_samples']} "
                      f"odometry samples (is the stack or a replay running under this robot id?)", flush=True)
            else:
                def num(v, fmt):
                    return "-" if v is None else format(v, fmt)
                print(f"{row['window']:>6} {num(row['E_L'], '9.3f')} {num(row['E_A'], '9.3f')} "
                      f"{num(row['J_mean'], '9.3f')} {row['distance_m']:9.2f} {row['angle_rad']:7.2f} "
                      f"{row['wrench_samples']:>9} {row['odom_samples']:>6}", flush=True)
    except KeyboardInterrupt:
        pass
    return 1 if heard_nothing else 0


def cmd_replay(args) -> int:
    import zenoh

    from wander.bus.keys import Keys
    from wander.bus.session import STATE, open_session
    from wander.config.section import is_replay_id
    from wander.consoles.failures import check_recording, no_session, reading_recording
    from wander.consoles.replay import DEFAULT_REPLAY_ID, ControlWatch, replay

    path = Path(args.file)
    if not args.rate > 0:
        raise UsageError(f"--rate {args.rate:g}: must be positive (1.0: as recorded)")
    target = Keys(args.robot_id or DEFAULT_REPLAY_ID)
    if not is_replay_id(target.robot_id):
        raise UsageError(f"--robot-id {target.robot_id!r}: a replay publishes only under a replay id, one starting "
                         f"with {DEFAULT_REPLAY_ID!r} (e.g. {DEFAULT_REPLAY_ID!r} or {DEFAULT_REPLAY_ID + '-2'!r}), "
                         "which no robot may use")
    check_recording(path)
    cfg = console_config(args)
    try:
        session = open_session(cfg.zenoh)
    except zenoh.ZError as exc:
        raise no_session(cfg.zenoh, exc) from None
    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    publishers: dict = {}
    watch = None
    try:
        watch = ControlWatch(session, target)
        if watch.live():
            print(f"wander replay: refused: {watch.describe()}", file=sys.stderr)
            return 1

        def publish(key: str, payload: bytes) -> None:
            pub = publishers.get(key)
            if pub is None:
                pub = publishers[key] = session.declare_publisher(key, **STATE)
            pub.put(payload)

        print(f"replaying {path} onto {target.prefix}/ at rate {args.rate:g}" + (", looping" if args.loop else "")
              + "; Ctrl-C stops", flush=True)
        with reading_recording(path):
            counts = replay(path, publish, target, args.rate, args.loop,
                            stop=lambda: stop["now"] or bool(watch.live()))
        if watch.live():
            print(f"wander replay: stopped after {counts['published']} messages: {watch.describe()}",
                  file=sys.stderr)
            return 1
        print(f"replayed {counts['published']} messages in {counts['seconds']:.1f} s ({counts['passes']} pass"
              f"{'es' if counts['passes'] != 1 else ''}; {counts['skipped']} not replayed: /events, commands, "
              "parameters, the safety state and the e-stop's keys, keys not ours)")
        return 0
    finally:
        if watch is not None:
            watch.close()
        for pub in publishers.values():
            pub.undeclare()
        session.close()


def cmd_export(args) -> int:
    from wander.consoles.failures import check_recording, reading_recording
    from wander.evaluation.export import export_csv, export_parquet

    path = Path(args.file)
    if not (args.csv or args.parquet):
        raise UsageError("say where: --csv DIR and/or --parquet DIR")
    check_recording(path)
    for folder, write in ((args.csv, export_csv), (args.parquet, export_parquet)):
        if folder:
            try:
                with reading_recording(path):
                    written = write(path, Path(folder))
            except ImportError as exc:
                print(f"wander export: {exc}", file=sys.stderr)
                return 2
            for out, rows in written:
                print(f"{out}: {rows} rows")
    return 0


def cmd_study(args) -> int:
    from wander.evaluation.study import StudyConfig, run_study

    cfg = config_from_args(args)
    subjects = tuple(args.subjects) if args.subjects else tuple(range(1, 13))
    from wander.evaluation.report import console_summary

    sc = StudyConfig(out_dir=args.out, subjects=subjects, seed=args.seed, comparisons=args.comparisons,
                     trial_s=args.trial_s, workers=args.workers, preferences=args.preferences,
                     error_rate=args.error_rate, robustness_repeats=args.robustness)
    if args.calibrate:
        from wander.evaluation.study_calibration import calibrate_study

        result = calibrate_study(args.out, args.workers)
        out = Path(args.out).resolve()
        print(f"{len(result['candidates'])} candidates in {result['wall_s']:.0f} s; fitted: "
              + ", ".join(f"{k} = {v:g}" for k, v in result["fitted"].items())
              + f" (objective {result['objective']:.3f}); report: {out / 'calibration.md'}")
        return 0
    if args.reuse:
        from wander.evaluation.study import add_robustness

        study = add_robustness(args.out, max(1, args.robustness), args.workers)
        print("\n".join(console_summary(study)))
        print(f"robustness sweep in {study['robustness_wall_s']:.1f} s; report: {Path(study['report']).resolve()}")
        return 0
    study = run_study(sc, cfg)
    print("\n".join(console_summary(study)))
    print(f"{len(study['subjects'])} subjects in {study['wall_s']:.1f} s ({study['cpu_s']:.1f} s of CPU over "
          f"{sc.workers} workers); report: {Path(study['report']).resolve()}")
    return 0


def _check_protocol(args, cfg) -> None:
    """Before any connection: the subject and body as a tuning session takes
    them, --pbo inside the bounds, a readable script or a terminal."""
    from wander.bus.messages import SessionStart
    from wander.consoles.failures import reading_file, validated

    validated(SessionStart, {"subject": "--subject", "body_mass_kg": "--mass", "height_m": "--height"},
              subject=args.subject, body_mass_kg=args.mass, height_m=args.height)
    if args.pbo:
        args.M, args.D, args.Jz, args.Dz, args.eta = *args.pbo, None, None, None
        _check_params(args, cfg, flag="--pbo ")
    args.script_doc = None
    if args.script:
        with reading_file(args.script) as text:
            try:
                args.script_doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise UsageError(f"--script {args.script}: not JSON ({exc})") from None
    elif not sys.stdin.isatty():
        raise UsageError("the interactive protocol needs a terminal; use --script FILE")


@_consoled("recorder", "admittance", check=_check_protocol)
def cmd_protocol(args, session, keys) -> int:
    from wander.consoles.protocol import ask_tlx, pbo_from_profiles, run_protocol

    cfg = args.console_cfg
    pbo = tuple(args.pbo) if args.pbo else pbo_from_profiles(session, keys, args.subject)
    script = args.script_doc

    def trial(cond):
        if script:
            time.sleep(float(script.get("trial_s", 5.0)))
        else:
            input(f"  [{cond}] walk the path; press Enter when the trial ends ")

    def tlx(cond):
        if script:
            return {k: int(v) for k, v in script["tlx"][cond].items()}
        print(f"  NASA-TLX after {cond}:")
        return ask_tlx(input, print)

    try:
        run_protocol(session, keys, args.subject, args.mass, args.height, pbo,
                     Path(cfg.optimizer.data_dir) / "protocol", args.order_index, trial, tlx)
    except KeyboardInterrupt:
        return 130  # run_protocol said what was kept
    return 0


def cmd_report(args) -> int:
    from wander.consoles.protocol import study_from_protocols
    from wander.evaluation.report import write_report

    study = study_from_protocols(Path(args.folder))
    if len(study["subjects"]) < 2:
        print(f"wander report: {args.folder} holds {len(study['subjects'])} protocol files; the tests need two or more",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"report: {write_report(study, out).resolve()}")
    return 0


def cmd_certs(args) -> int:
    from wander.consoles.certs import ca_private_dir, make_certs

    made = make_certs(Path(args.out), args.robot_host, args.workstation)
    print(f"made in {args.out}/ (hand out ca.pem to every host, and each host its own .pem and .key):")
    for path in made:
        print(f"  {path}")
    print(f"the CA's key is in {ca_private_dir(Path(args.out))}/ca.key: it signs new identities. Keep it on this "
          "computer only (or offline); never copy it to the robot or a workstation.")
    return 0


def cmd_foxglove_layout(args) -> int:
    from wander.consoles.foxglove_layout import layout_json

    text = layout_json(args.robot_id)
    if args.output:
        Path(args.output).write_text(text)
        print(f"{args.output}: the Foxglove layout for robot {args.robot_id!r} (Foxglove: Layouts, Import from file)")
    else:
        sys.stdout.write(text)
    return 0


def cmd_keys(args) -> int:
    from wander.bus.keys import markdown_table

    print(markdown_table())
    return 0


def subject_arg(value: str) -> str:
    """A subject id flag, checked by the one rule (it names files)."""
    from wander.names import check_subject

    try:
        return check_subject(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wander", description="WANDER control stack: services, consoles and benchmarks.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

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
    p.add_argument("--samples", type=int, default=None,
                   help="samples to average (default: the controller's admittance.tare_samples)")
    add_common(p)
    p.set_defaults(fn=cmd_tare)

    p = sub.add_parser("status", help="safety state, parameters and live services")
    add_common(p)
    p.set_defaults(fn=cmd_status)

    p = sub.add_parser("tune", help="the tuning console: a preference-based session for one subject")
    p.add_argument("--subject", type=subject_arg, help="subject id (letters, digits, _ . -)")
    p.add_argument("--mass", type=float, help="body mass in kg (default: the simulated person's)")
    p.add_argument("--height", type=float, help="height in m")
    p.add_argument("--max-evals", type=int, default=H_MAX + 1,
                   help=f"sets compared ({H_MAX + 1} = {H_MAX} comparisons, the paper's H_max)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-prior", action="store_true", help="do not start from the population's fit")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--answers", metavar="FILE", help="scripted: one answer per line (A, same, B; graded A+, B+)")
    mode.add_argument("--simulated", action="store_true", help="scripted: the simulated subject on the bus answers")
    p.add_argument("--graded", action="store_true",
                   help="five answers: [1] A much better [2] A better [3] same [4] B better [5] B much better")
    p.add_argument("--png", help="where to write the surrogate picture")
    p.add_argument("--abandon", action="store_true", help="close the open session without a result (asks to confirm)")
    p.add_argument("--yes", action="store_true", help="with --abandon: do not ask")
    add_common(p)
    p.set_defaults(fn=cmd_tune)

    p = sub.add_parser("profiles", help="list subject profiles, or --apply SUBJECT's parameters to the robot")
    p.add_argument("--apply", metavar="SUBJECT", type=subject_arg)
    add_common(p)
    p.set_defaults(fn=cmd_profiles)

    p = sub.add_parser("record", help="drive the recorder: start, stop, mark an event, status")
    p.add_argument("action", choices=["start", "stop", "mark", "status"])
    p.add_argument("--name", help="file name stem (start)")
    p.add_argument("--subject", type=subject_arg, help="subject id (start)")
    p.add_argument("--condition", help="condition, e.g. LT1 (start)")
    p.add_argument("--kind", help="event kind (mark), e.g. condition_start")
    p.add_argument("--note", help="free text (mark)")
    add_common(p)
    p.set_defaults(fn=cmd_record)

    p = sub.add_parser("recover", help="rewrite a truncated MCAP file into a valid one")
    p.add_argument("file")
    p.add_argument("-o", "--output", help="default: FILE.recovered.mcap")
    p.add_argument("--force", action="store_true", help="rewrite even a complete file")
    p.set_defaults(fn=cmd_recover)

    p = sub.add_parser("metrics", help="the paper's metrics (E_L, E_A, J_mean) of recordings")
    p.add_argument("files", nargs="*", metavar="FILE.mcap")
    p.add_argument("--live", action="store_true",
                   help="instead of files: the live bus (or a wander replay), window by window")
    p.add_argument("--seconds", type=float, default=10.0, help="with --live: each window's length")
    p.add_argument("--windows", type=int, default=0, help="with --live: stop after this many windows (0: Ctrl-C)")
    p.add_argument("--by-condition", action="store_true", help="one row per condition_start/stop span")
    p.add_argument("--jerk-filter-hz", type=float, help="low-pass the accelerations before differentiating")
    p.add_argument("--json", action="store_true")
    add_common(p)
    p.set_defaults(fn=cmd_metrics)

    p = sub.add_parser("replay", help="publish a recording back onto the bus, as it ran, under a replay robot id")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed (1.0: as recorded)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    add_common(p)
    p.set_defaults(fn=cmd_replay)
    for action in p._actions:
        if action.dest == "robot_id":
            action.help = "publish under wander/<robot-id>/ (default: replay; refused where a robot runs under it)"

    p = sub.add_parser("export", help="a recording as one CSV (or Parquet) file per channel, units in the header")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--csv", metavar="DIR", help="write DIR/<channel>.csv")
    p.add_argument("--parquet", metavar="DIR", help="write DIR/<channel>.parquet (needs pyarrow: the export extra)")
    p.set_defaults(fn=cmd_export)

    p = sub.add_parser("protocol", help="the evaluation protocol on the robot: LT1, LT2, PBO, recordings, NASA-TLX")
    p.add_argument("--subject", type=subject_arg, required=True)
    p.add_argument("--mass", type=float, required=True, help="body mass [kg]")
    p.add_argument("--height", type=float, required=True, help="height [m]")
    p.add_argument("--pbo", type=float, nargs=2, metavar=("M", "D"), help="default: the subject's stored profile")
    p.add_argument("--order-index", type=int, help="counterbalancing index (default: subjects run so far)")
    p.add_argument("--script", metavar="FILE", help="scripted: JSON with trial_s and tlx per condition")
    add_common(p)
    p.set_defaults(fn=cmd_protocol)

    p = sub.add_parser("report", help="the study report (statistics, figures) from a folder of protocol files")
    p.add_argument("folder", help="e.g. wander-data/protocol")
    p.add_argument("--out", default="report")
    p.set_defaults(fn=cmd_report)

    p = sub.add_parser("study", help="the paper's protocol on simulated subjects, in-process; MCAP recordings and a report")
    p.add_argument("--out", default="study", help="output folder")
    p.add_argument("--subjects", type=int, nargs="+", help="Table II subject numbers (default all 12)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--comparisons", type=int, default=H_MAX)
    p.add_argument("--trial-s", type=float, default=TUNING_LAP_S,
                   help=f"seconds on each set during tuning (default {TUNING_LAP_S:g}: one lap of the tuning walk)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--preferences", choices=("table2", "model"), default="table2",
                   help="table2: each subject's hidden optimum at its Table II set (the replay); "
                        "model: the invented comfort model")
    p.add_argument("--error-rate", type=float, default=0.1,
                   help="table2: share of close calls answered wrongly (0-0.5)")
    p.add_argument("--robustness", type=int, default=0, metavar="REPEATS",
                   help="table2: also tune each subject REPEATS times per rate of wrong answers on close calls "
                        "(0, 10, 20, 30 %%) against its measured grid, for the robustness table and figure")
    p.add_argument("--reuse", action="store_true",
                   help="table2: add the robustness sweep to the finished study in --out (its study.json), "
                        "without walking the trials again")
    p.add_argument("--calibrate", action="store_true",
                   help="fit the simulated person's and base's free parameters to Section V on half of Table II's "
                        "subjects and report the other half (calibration.md and .json in --out; about 10 minutes)")
    add_common(p)
    p.set_defaults(fn=cmd_study)

    p = sub.add_parser("bench", help="benchmarks that print numbers")
    bsub = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bsub.add_parser("loop", help="wrench -> command latency of the three-process loop over Zenoh")
    b.add_argument("--seconds", type=float, default=30.0)
    b.add_argument("--rate", type=float, default=1000.0, help="sensor rate in Hz")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--no-robot-tuning", action="store_true",
                   help="leave scheduling and idle states as configured (default: the robot profile's "
                        "SCHED_FIFO priority 10 and polling idle cores, where the configuration names none)")
    add_common(b)
    b.set_defaults(fn=cmd_bench)

    b = bsub.add_parser("pbo", help="the preference optimizer against the reference glis on test problems")
    from wander.evaluation.bench.oracle_names import ORACLES as PBO_ORACLES
    b.add_argument("--seeds", type=int, default=40, help="seeds per problem, budget and oracle (0 to N-1)")
    b.add_argument("--budgets", type=int, nargs="+", default=[H_MAX + 1, 2 * H_MAX + 1],
                   help="evaluations per run")
    b.add_argument("--oracle", nargs="+", choices=list(PBO_ORACLES), default=["exact", "wrong10", "wrong20", "wrong20-ties", "wrong30"],
                   help="exact; wrongP: a share P %% of answers on random pairs wrong (probit); -ties: close calls answered 0")
    b.add_argument("--problems", metavar="FILE.py", help="a file defining PROBLEMS (name, bounds, f)")
    b.add_argument("--optimizers", nargs="+", choices=["wander", "glis"], default=["wander", "glis"])
    b.add_argument("--anchors", nargs="+", choices=["cospar"], default=[],
                   help="also run the anchors in the same harness: cospar (its three variants, "
                        "this project's re-implementation)")
    b.add_argument("--workers", type=int, default=2, help="parallel processes")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(fn=cmd_bench_pbo)

    b = bsub.add_parser("faults", help="the fault table on the simulated stack: standstill, steps, drops, recovery; "
                                       "a base that does not obey, or whose odometry lies")
    b.add_argument("--only", action="append", metavar="FAULT", help="run only this fault (repeatable)")
    b.add_argument("--json", action="store_true", help="every row as JSON")
    add_common(b)
    b.set_defaults(fn=cmd_bench_faults)

    b = bsub.add_parser("recorder", help="recorder throughput with no drops, and its CPU share at 1 kHz")
    b.add_argument("--seconds", type=float, default=10.0, help="the CPU measurement window")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_recorder)

    b = bsub.add_parser("console", help="the browser console: bus-to-page latency and its CPU share at 1 kHz wrench")
    b.add_argument("--seconds", type=float, default=20.0, help="the measurement window")
    b.add_argument("--pages", type=int, default=1, help="pages reading every frame")
    b.add_argument("--slow-pages", type=int, default=1, help="pages reading a frame every 0.5 s")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_console)

    b = bsub.add_parser("trials", help="how much a trial tells: push, J_mean and time at a limit per path and set")
    b.add_argument("--paths", nargs="+", default=["tuning", "evaluation"], help="built-in path names or JSON files")
    b.add_argument("--seconds", type=float, default=30.0, help="walked with each set")
    b.add_argument("--calibrated", action="store_true",
                   help="the sensor's noise averaged to the loop's rate, as the study has it (default: the live "
                        "stack's noise per sample); the person and base are the same either way")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_trials)

    b = bsub.add_parser("demo", help="does make run's simulated subject find its hidden optimum? (in-process)")
    b.add_argument("--seeds", type=int, default=10, help="subject seeds 0..N-1")
    b.add_argument("--grid", type=int, default=6, help="trials per axis for the subject's hidden cost")
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--json", action="store_true")
    b.set_defaults(fn=cmd_bench_demo)

    b = bsub.add_parser("cli", help="Enter to effect of --help, status, estop and estop --release, idle and with "
                                     "two CPU hogs (a stack of its own)")
    b.add_argument("--runs", type=int, default=20, help="runs of each command under each load")
    b.add_argument("--robot-tuning", action="store_true",
                   help="the stack under the robot profile's real-time settings (default: as wander up runs it)")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_cli)

    b = bsub.add_parser("prior", help="does the population prior reach the same gap in fewer comparisons?")
    b.add_argument("--seeds", type=int, default=5)
    b.add_argument("--budget", type=int, default=H_MAX + 1)
    b.add_argument("--target-gap", type=float, default=0.05)
    b.set_defaults(fn=cmd_bench_prior)

    p = sub.add_parser("netft-sim", help="a simulated ATI Net F/T device (UDP RDT + HTTP config), for tests and demos",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER, help="see wander netft-sim --help")

    p = sub.add_parser("certs", help="make a lab CA, a robot certificate and workstation certificates (openssl)")
    p.add_argument("--out", default="certs")
    p.add_argument("--robot-host", action="append", default=[], help="the robot's address or name (repeatable)")
    p.add_argument("--workstation", action="append", default=[], help="a workstation identity (repeatable)")
    p.set_defaults(fn=cmd_certs)

    p = sub.add_parser("foxglove-layout", help="the Foxglove layout (|F| and speed, path, safety, parameters) for a robot id")
    p.add_argument("--robot-id", default="wander1")
    p.add_argument("-o", "--output", metavar="FILE", help="write it there (default: print it)")
    p.set_defaults(fn=cmd_foxglove_layout)

    p = sub.add_parser("keys", help="print the key-expression table (Markdown)")
    p.set_defaults(fn=cmd_keys)
    _name_each_parser(parser)
    return parser


def _name_each_parser(parser: argparse.ArgumentParser) -> None:
    """Each subcommand's parser in its own namespace (``command_parser``), so
    that a mistake found later is said with that subcommand's usage."""
    parser.set_defaults(command_parser=parser)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _name_each_parser(sub)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    quiet_start.release()  # from here a Ctrl-C is a KeyboardInterrupt, said by _failed
    if argv[:1] == ["netft-sim"]:  # its own parser, with its own --help
        from wander.evaluation.devices.netft_sim import main as netft_sim

        return netft_sim(argv[1:])
    args, extra = build_parser().parse_known_args(argv)
    if extra:
        _unrecognized(args.command_parser, extra)
    if args.fn is not cmd_run and args.fn is not cmd_up:
        # A console's output piped into head: end quietly, as any shell tool does.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    try:
        return args.fn(args)
    except (Exception, KeyboardInterrupt) as exc:  # noqa: BLE001 - every failure of a command is said in one line and an exit code
        return _failed(args, exc)


def _unrecognized(parser: argparse.ArgumentParser, extra: list[str]) -> None:
    """An unknown flag, said by the subcommand it was given to (its usage,
    and the flag it most likely meant), exit 2."""
    import difflib

    known = [o for a in parser._actions for o in a.option_strings]
    guess = difflib.get_close_matches(extra[0].split("=")[0], known, n=1)
    parser.error(f"unrecognized arguments: {' '.join(extra)}" + (f" (did you mean {guess[0]}?)" if guess else ""))


def _failed(args, exc: BaseException) -> int:
    """The one error path: a person's mistake is one line and an exit code;
    a bug in a console says so (its traceback with --log-level debug); a
    service's bug keeps its traceback, for its log."""
    if isinstance(exc, KeyboardInterrupt):
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while closing: no traceback either
    try:
        return _say(args, exc)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _say(args, exc: BaseException) -> int:
    import traceback

    from wander.consoles.failures import FAILED

    said = explain(exc)
    debug = "debug" in (getattr(args, "log_level", None), os.environ.get("WANDER_LOG_LEVEL"))
    if said is None and args.fn in (cmd_run, cmd_up):
        raise exc
    if debug:
        traceback.print_exception(exc)
    if said is None:
        print(f"wander {args.command}: internal error ({type(exc).__name__}: {exc}); please report it (for its "
              "traceback run it again with WANDER_LOG_LEVEL=debug)", file=sys.stderr)
        return FAILED
    line, code = said
    if isinstance(exc, UsageError):
        args.command_parser.error(line)  # the subcommand's usage, then the line; exit 2
    if not (isinstance(exc, KeyboardInterrupt) and args.fn is cmd_run):  # a service stopped while starting: quiet
        print(line, file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
