"""Every command of the ``wander`` command line answers --help, and each
command group's module (wander.consoles.cli.*) holds the handlers of the
parsers it adds: a parser beside its handler."""

from __future__ import annotations

import argparse
import inspect
import subprocess
import sys

from wander.consoles import cli
from wander.consoles.cli import build_parser

CLI = [sys.executable, "-m", "wander.consoles.cli"]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def command_paths(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """Every command and sub-command (``("bench", "pbo")``), depth first, as --help lists them."""
    for name, sub in _subparsers(parser).items():
        yield prefix + (name,)
        yield from command_paths(sub, prefix + (name,))


def test_the_walk_finds_every_command():
    paths = list(command_paths(build_parser()))
    assert [p[0] for p in paths if len(p) == 1] == [
        "up", "run", "estop", "params", "tare", "status", "tune", "profiles", "record", "recover", "metrics",
        "replay", "export", "protocol", "report", "study", "bench", "netft-sim", "certs", "foxglove-layout", "keys"]
    assert [p[1] for p in paths if p[0] == "bench" and len(p) == 2] == [
        "loop", "pbo", "faults", "recorder", "console", "trials", "demo", "cli", "prior"]


def test_every_command_answers_help():
    """``wander --help`` and each command's (netft-sim's own parser included):
    exit 0, the usage naming the command."""
    failures = []
    for path in [(), *command_paths(build_parser())]:
        r = subprocess.run([*CLI, *path, "--help"], capture_output=True, text=True, timeout=60)
        usage = "usage: " + " ".join(("wander", *path))  # netft-sim's own parser says so too
        if r.returncode != 0:
            failures.append(f"wander {' '.join(path)} --help: exit {r.returncode}: {r.stderr.strip()[-500:]}")
        elif not r.stdout.startswith(usage):
            failures.append(f"wander {' '.join(path)} --help: usage does not start {usage!r}: {r.stdout[:200]!r}")
    assert not failures, "\n".join(failures)


def test_a_mistyped_flag_is_said_by_its_command():
    r = subprocess.run([*CLI, "status", "--robot-idd", "x"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.startswith("usage: wander status")
    assert "unrecognized arguments: --robot-idd x (did you mean --robot-id?)" in r.stderr


def _handlers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, its handler) for every parser below ``parser`` that has one."""
    for name, sub in _subparsers(parser).items():
        fn = sub.get_default("fn")
        if fn is not None:
            yield path + (name,), fn
        yield from _handlers(sub, path + (name,))


def test_each_group_module_holds_its_parsers_handlers():
    names = []
    for group in cli.GROUPS:
        top = argparse.ArgumentParser(prog="wander")
        sub = top.add_subparsers(dest="command")
        group.add_parsers(sub)
        names += list(sub.choices)
        for path, fn in _handlers(top):
            handler = inspect.unwrap(fn)  # a console's session wrapper keeps its name and module
            assert handler.__module__ == group.__name__, (path, handler.__module__, group.__name__)
            assert getattr(group, handler.__name__) is fn, (path, handler.__name__)
    # The groups add every command, once each, in the order of the whole parser.
    assert names == list(_subparsers(build_parser()))


def test_the_handlers_main_tells_apart_are_the_parsers():
    # main and its error path treat a service (run) and a stack (up) apart from a console.
    parser = build_parser()
    assert parser.parse_args(["run", "admittance"]).fn is cli.cmd_run
    assert parser.parse_args(["up"]).fn is cli.cmd_up
    assert parser.parse_args(["tune"]).fn is cli.cmd_tune
