"""Recordings: ``wander record``, ``recover``, ``metrics`` (of files, or ``--live``), ``replay``, ``export``."""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path

from wander.consoles.cli.common import _consoled, _print, add_common, console_config, subject_arg
from wander.consoles.failures import UsageError


def add_parsers(sub) -> None:
    _record_parser(sub)
    _recover_parser(sub)
    _metrics_parser(sub)
    _replay_parser(sub)
    _export_parser(sub)


def _record_parser(sub) -> None:
    p = sub.add_parser("record", help="drive the recorder: start, stop, mark an event, status")
    p.add_argument("action", choices=["start", "stop", "mark", "status"])
    p.add_argument("--name", help="file name stem (start)")
    p.add_argument("--subject", type=subject_arg, help="subject id (start)")
    p.add_argument("--condition", help="condition, e.g. LT1 (start)")
    p.add_argument("--kind", help="event kind (mark), e.g. condition_start")
    p.add_argument("--note", help="free text (mark)")
    add_common(p)
    p.set_defaults(fn=cmd_record)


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


def _recover_parser(sub) -> None:
    p = sub.add_parser("recover", help="rewrite a truncated MCAP file into a valid one")
    p.add_argument("file")
    p.add_argument("-o", "--output", help="default: FILE.recovered.mcap")
    p.add_argument("--force", action="store_true", help="rewrite even a complete file")
    p.set_defaults(fn=cmd_recover)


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


def _metrics_parser(sub) -> None:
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


def _replay_parser(sub) -> None:
    p = sub.add_parser("replay", help="publish a recording back onto the bus, as it ran, under a replay robot id")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed (1.0: as recorded)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    add_common(p)
    p.set_defaults(fn=cmd_replay)
    for action in p._actions:
        if action.dest == "robot_id":
            action.help = "publish under wander/<robot-id>/ (default: replay; refused where a robot runs under it)"


def cmd_replay(args) -> int:
    import zenoh

    from wander.bus.contract import Keys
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


def _export_parser(sub) -> None:
    p = sub.add_parser("export", help="a recording as one CSV (or Parquet) file per channel, units in the header")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--csv", metavar="DIR", help="write DIR/<channel>.csv")
    p.add_argument("--parquet", metavar="DIR", help="write DIR/<channel>.parquet (needs pyarrow: the export extra)")
    p.set_defaults(fn=cmd_export)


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
