"""The layering contract (pyproject.toml, [tool.importlinter]) holds, and it
would catch a pure core importing zenoh or a lower layer importing a higher one.

import-linter finds a package by walking its folder, but this project maps
folders to import names (shared/ is ``wander``, services/admittance/ is
``wander.admittance``...), so each check runs on a staged copy laid out as
the import names say.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"


def stage(dest: Path) -> Path:
    """A copy of the sources at dest/wander/..., as pyproject's package-dir maps them."""
    mapping = tomllib.loads(PYPROJECT.read_text())["tool"]["setuptools"]["package-dir"]
    for package in sorted(mapping, key=lambda p: p.count(".")):  # parents first
        target = dest.joinpath(*package.split("."))
        shutil.copytree(ROOT / mapping[package], target, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.json"))
    return dest


def lint(staged: Path) -> subprocess.CompletedProcess:
    code = f"from importlinter.cli import lint_imports; raise SystemExit(lint_imports(config_filename={str(PYPROJECT)!r}))"
    env = dict(os.environ, PYTHONPATH=str(staged))  # the staged copy is found before the installed one
    return subprocess.run([sys.executable, "-c", code], cwd=staged, env=env, capture_output=True, text=True,
                          timeout=120)


def test_the_layering_contract_holds(tmp_path):
    out = lint(stage(tmp_path))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout


@pytest.mark.parametrize("module, line, broken", [
    ("admittance/law.py", "import zenoh  # a core reaching for the bus", "wander.admittance.law -> zenoh"),
    ("bus/messages.py", "from wander.consoles import cli  # the bottom reaching up",
     "wander.bus.messages -> wander.consoles.cli"),
    ("base_bridge/node.py", "from wander.admittance import law  # services are independent",
     "wander.base_bridge.node -> wander.admittance.law"),
    ("base_bridge/watchdog.py", "from wander.base_bridge import node  # a core reaching for its shell",
     "wander.base_bridge.watchdog -> wander.base_bridge.node"),
])
def test_a_forbidden_import_breaks_it(tmp_path, module, line, broken):
    staged = stage(tmp_path)
    path = staged / "wander" / module
    path.write_text(path.read_text() + f"\n{line}\n")
    out = lint(staged)
    assert out.returncode != 0
    assert "BROKEN" in out.stdout and broken in out.stdout
