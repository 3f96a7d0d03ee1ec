"""The evaluation: ``wander protocol`` on the robot, its ``report``, and the simulated ``study``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from wander.consoles.cli.common import _consoled, add_common, config_from_args, subject_arg
from wander.consoles.cli.robot import _check_params
from wander.consoles.failures import UsageError
from wander.defaults import TUNING_LAP_S
from wander.params import H_MAX


def add_parsers(sub) -> None:
    _protocol_parser(sub)
    _report_parser(sub)
    _study_parser(sub)


def _protocol_parser(sub) -> None:
    p = sub.add_parser("protocol", help="the evaluation protocol on the robot: LT1, LT2, PBO, recordings, NASA-TLX")
    p.add_argument("--subject", type=subject_arg, required=True)
    p.add_argument("--mass", type=float, required=True, help="body mass [kg]")
    p.add_argument("--height", type=float, required=True, help="height [m]")
    p.add_argument("--pbo", type=float, nargs=2, metavar=("M", "D"), help="default: the subject's stored profile")
    p.add_argument("--order-index", type=int, help="counterbalancing index (default: subjects run so far)")
    p.add_argument("--script", metavar="FILE", help="scripted: JSON with trial_s and tlx per condition")
    add_common(p)
    p.set_defaults(fn=cmd_protocol)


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


def _report_parser(sub) -> None:
    p = sub.add_parser("report", help="the study report (statistics, figures) from a folder of protocol files")
    p.add_argument("folder", help="e.g. wander-data/protocol")
    p.add_argument("--out", default="report")
    p.set_defaults(fn=cmd_report)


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


def _study_parser(sub) -> None:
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
                   help="fit the simulated person's and base's free parameters to Section V on each half of Table II's "
                        "subjects, report each fit on the other half, and fit on all twelve (calibration.md and "
                        ".json in --out; about 17 minutes)")
    add_common(p)
    p.set_defaults(fn=cmd_study)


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
