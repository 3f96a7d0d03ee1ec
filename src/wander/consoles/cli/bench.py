"""``wander bench``: the benchmarks that print numbers, one sub-bench each."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from wander.consoles.cli.common import add_common, config_from_args
from wander.params import H_MAX


def add_parsers(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks that print numbers")
    bsub = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    _loop_parser(bsub)
    _pbo_parser(bsub)
    _faults_parser(bsub)
    _recorder_parser(bsub)
    _console_parser(bsub)
    _trials_parser(bsub)
    _demo_parser(bsub)
    _cli_parser(bsub)
    _prior_parser(bsub)


def _loop_parser(bsub) -> None:
    b = bsub.add_parser("loop", help="wrench -> command latency of the three-process loop over Zenoh")
    b.add_argument("--seconds", type=float, default=30.0)
    b.add_argument("--rate", type=float, default=1000.0, help="sensor rate in Hz")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--no-robot-tuning", action="store_true",
                   help="leave scheduling and idle states as configured (default: the robot profile's "
                        "SCHED_FIFO priority 10 and polling idle cores, where the configuration names none)")
    add_common(b)
    b.set_defaults(fn=cmd_bench)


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


def _pbo_parser(bsub) -> None:
    from wander.evaluation.bench.oracle_names import ORACLES as PBO_ORACLES

    b = bsub.add_parser("pbo", help="the preference optimizer against the reference glis on test problems")
    b.add_argument("--seeds", type=int, default=40, help="seeds per problem, budget and oracle (--first-seed to --first-seed + N - 1)")
    b.add_argument("--first-seed", type=int, default=0,
                   help="start the seeds here (--first-seed 40 --seeds 40: seeds 40 to 79, runs no rule was chosen on)")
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


def cmd_bench_pbo(args) -> int:
    from wander.evaluation.bench.pbo import bench_pbo, glis_available, load_problems, more_answers_table, seed_range, table

    from wander.evaluation.bench.cospar import VARIANTS as COSPAR_VARIANTS

    optimizers = list(args.optimizers) + [v for a in args.anchors for v in COSPAR_VARIANTS if a == "cospar"]
    if "glis" in optimizers and not glis_available():
        print("wander bench pbo: the reference 'glis' is not installed; install the benchmark extra "
              "(pip install -e '.[bench]') or pass --optimizers wander", file=sys.stderr)
        return 2
    try:
        seed_range(args.first_seed, args.seeds)  # refused before the problems' calibration starts
    except ValueError as exc:
        print(f"wander bench pbo: --first-seed and --seeds: {exc}", file=sys.stderr)
        return 2
    problems = load_problems(args.problems)
    result = bench_pbo(problems, args.budgets, args.oracle, args.seeds, optimizers, workers=args.workers,
                       progress=True, problems_file=args.problems, first_seed=args.first_seed)
    if args.json:
        print(json.dumps(result))
    else:
        print(table(result["summary"]))
        print()
        print(more_answers_table(result["summary"]))
    return 0


def _faults_parser(bsub) -> None:
    b = bsub.add_parser("faults", help="the fault table on the simulated stack: standstill, steps, drops, recovery; "
                                       "a base that does not obey, or whose odometry lies")
    b.add_argument("--only", action="append", metavar="FAULT", help="run only this fault (repeatable)")
    b.add_argument("--json", action="store_true", help="every row as JSON")
    add_common(b)
    b.set_defaults(fn=cmd_bench_faults)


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


def _recorder_parser(bsub) -> None:
    b = bsub.add_parser("recorder", help="recorder throughput with no drops, and its CPU share at 1 kHz")
    b.add_argument("--seconds", type=float, default=10.0, help="the CPU measurement window")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_recorder)


def cmd_bench_recorder(args) -> int:
    from wander.evaluation.bench.recorder import bench_recorder

    cfg = config_from_args(args)
    print(json.dumps(bench_recorder(cfg, args.seconds, progress=not args.json)))
    return 0


def _console_parser(bsub) -> None:
    b = bsub.add_parser("console", help="the browser console: bus-to-page latency and its CPU share at 1 kHz wrench")
    b.add_argument("--seconds", type=float, default=20.0, help="the measurement window")
    b.add_argument("--pages", type=int, default=1, help="pages reading every frame")
    b.add_argument("--slow-pages", type=int, default=1, help="pages reading a frame every 0.5 s")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_console)


def cmd_bench_console(args) -> int:
    from wander.consoles.web.bench import bench_console, table

    cfg = config_from_args(args)
    r = bench_console(cfg, args.seconds, args.pages, args.slow_pages, progress=not args.json)
    print(json.dumps(r) if args.json else table(r))
    return 0


def _trials_parser(bsub) -> None:
    b = bsub.add_parser("trials", help="how much a trial tells: push, J_mean and time at a limit per path and set")
    b.add_argument("--paths", nargs="+", default=["tuning", "evaluation"], help="built-in path names or JSON files")
    b.add_argument("--seconds", type=float, default=30.0, help="walked with each set")
    b.add_argument("--calibrated", action="store_true",
                   help="the sensor's noise averaged to the loop's rate, as the study has it (default: the live "
                        "stack's noise per sample); the person and base are the same either way")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_trials)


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


def _demo_parser(bsub) -> None:
    b = bsub.add_parser("demo", help="does make run's simulated subject find its hidden optimum? (in-process)")
    b.add_argument("--seeds", type=int, default=10, help="subject seeds 0..N-1")
    b.add_argument("--grid", type=int, default=6, help="trials per axis for the subject's hidden cost")
    from wander.evaluation.trial_windows import DEFAULT_WINDOWS, WINDOWS

    b.add_argument("--windows", choices=tuple(WINDOWS), default=DEFAULT_WINDOWS,
                   help="the session's trials judged on " + "; ".join(f"{k}: {v}" for k, v in WINDOWS.items()))
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--json", action="store_true")
    b.set_defaults(fn=cmd_bench_demo)


def cmd_bench_demo(args) -> int:
    from wander.evaluation.demo import bench_demo

    say = None if args.json else (lambda r: print(f"  seed {r['seed']}: result ({r['best'][0]:.1f}, {r['best'][1]:.1f})"
                                                   f", hidden optimum ({r['optimum'][0]:.1f}, {r['optimum'][1]:.1f})"
                                                   f": {r['error_box']:.3f} of the box", file=sys.stderr, flush=True))
    out = bench_demo(range(args.seeds), args.grid, args.workers, progress=say, windows=args.windows)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"make run's subject over {args.seeds} seeds ({args.windows} windows): distance of the result from its hidden optimum "
              f"median {out['median']:.3f}, worst {out['worst']:.3f}, mean {out['mean']:.3f} of the box")
    return 0


def _cli_parser(bsub) -> None:
    b = bsub.add_parser("cli", help="Enter to effect of --help, status, estop and estop --release, idle and with "
                                     "two CPU hogs (a stack of its own)")
    b.add_argument("--runs", type=int, default=20, help="runs of each command under each load")
    b.add_argument("--robot-tuning", action="store_true",
                   help="the stack under the robot profile's real-time settings (default: as wander up runs it)")
    b.add_argument("--json", action="store_true")
    add_common(b)
    b.set_defaults(fn=cmd_bench_cli)


def cmd_bench_cli(args) -> int:
    from wander.evaluation.bench.cli import bench_cli, table

    cfg = config_from_args(args)
    say = None if args.json else (lambda r: print(f"  {r['command']:<16} {r['load']:<9} {r['answered']}/{r['runs']} "
                                                   f"answered, p50 {r['p50_s'] or float('nan'):.3f} s", file=sys.stderr,
                                                   flush=True))
    rows = bench_cli(cfg, args.runs, robot_tuning=args.robot_tuning, progress=say)
    print(json.dumps(rows) if args.json else table(rows))
    return 0 if all(r["answered"] == r["runs"] for r in rows) else 1


def _prior_parser(bsub) -> None:
    b = bsub.add_parser("prior", help="does the population prior reach the same gap in fewer comparisons?")
    b.add_argument("--seeds", type=int, default=5)
    b.add_argument("--budget", type=int, default=H_MAX + 1)
    b.add_argument("--target-gap", type=float, default=0.05)
    b.set_defaults(fn=cmd_bench_prior)


def cmd_bench_prior(args) -> int:
    from wander.evaluation.bench.prior import bench_prior

    print(json.dumps(bench_prior(args.seeds, args.budget, args.target_gap)))
    return 0
