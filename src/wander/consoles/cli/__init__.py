"""The ``wander`` command line, by command group: each module below holds
its commands' parsers beside their handlers, and adds them (``add_parsers``)
in the order ``wander --help`` lists them.

    stack   up, run                                  robot   estop, params, tare, status
    tune    tune, profiles                           data    record, recover, metrics, replay, export
    study   protocol, report, study                  bench   bench and its sub-benches
    tools   netft-sim, certs, foxglove-layout, keys  common  the flags and helpers they share

Here: the parser they make up, ``main``, and the one error path."""

from __future__ import annotations

from wander.consoles import quiet_start  # first: a Ctrl-C while starting is one line

import argparse
import os
import signal
import sys

# Pydantic looks for plugins among every installed package's entry points the
# first time a model is built: a quarter of a second of a console's start on a
# busy machine (measured), for plugins this stack does not use. Its services,
# started through this command line, inherit the setting.
os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")

# Only what the parser needs is imported here and by the group modules at
# their top: `wander --help`, and a mistyped flag, answer before the
# configuration's models or numpy are loaded.
from wander.consoles.cli import bench, data, robot, stack, study, tools, tune
from wander.consoles.cli.common import add_common, config_from_args, console_config
from wander.consoles.cli.stack import cmd_run, cmd_up
from wander.consoles.cli.tune import cmd_tune
from wander.consoles.failures import UsageError, explain

__all__ = ["GROUPS", "add_common", "build_parser", "cmd_run", "cmd_tune", "cmd_up", "config_from_args",
           "console_config", "main"]

# The command groups, in the order their commands appear in `wander --help`.
GROUPS = (stack, robot, tune, data, study, bench, tools)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="wander", description="WANDER control stack: services, consoles and benchmarks.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.add_parsers(sub)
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
