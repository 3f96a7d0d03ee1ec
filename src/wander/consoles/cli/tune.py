"""``wander tune`` and ``wander profiles``: the tuning console, the subjects' stored profiles."""

from __future__ import annotations

import sys

from wander.consoles.cli.common import _consoled, _print, add_common, subject_arg
from wander.consoles.failures import UsageError
from wander.params import H_MAX


def add_parsers(sub) -> None:
    _tune_parser(sub)
    _profiles_parser(sub)


def _tune_parser(sub) -> None:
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


def _profiles_parser(sub) -> None:
    p = sub.add_parser("profiles", help="list subject profiles, or --apply SUBJECT's parameters to the robot")
    p.add_argument("--apply", metavar="SUBJECT", type=subject_arg)
    add_common(p)
    p.set_defaults(fn=cmd_profiles)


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
