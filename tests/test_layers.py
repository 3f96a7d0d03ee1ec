"""The layering contract (pyproject.toml, [tool.importlinter]) holds on
src/, and it would catch a pure core importing zenoh or a lower layer
importing a higher one (shown on a copy of src/ with one import planted)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"
SRC = ROOT / "src"


def lint(src: Path) -> subprocess.CompletedProcess:
    code = f"from importlinter.cli import lint_imports; raise SystemExit(lint_imports(config_filename={str(PYPROJECT)!r}))"
    env = dict(os.environ, PYTHONPATH=str(src))  # this tree is found before the installed one
    return subprocess.run([sys.executable, "-c", code], cwd=src, env=env, capture_output=True, text=True,
                          timeout=120)


def test_the_layering_contract_holds():
    out = lint(SRC)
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
    staged = tmp_path / "src"
    shutil.copytree(SRC, staged, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    path = staged / "wander" / module
    path.write_text(path.read_text() + f"\n{line}\n")
    out = lint(staged)
    assert out.returncode != 0
    assert "BROKEN" in out.stdout and broken in out.stdout


# --- one way to listen (wander.bus.inputs) ---------------------------------------------------------------
# The runtime's input module declares every subscriber and queryable; the
# runtime alone holds a service's entities and threads.
INPUTS_MODULE = SRC / "wander" / "bus" / "inputs.py"
RUNTIME_MODULE = SRC / "wander" / "bus" / "runtime.py"
DECLARING = {"declare_subscriber", "declare_queryable"}
PRIVATE = {"_entities", "_thread"}


def our_sources() -> list[Path]:
    """Every module of the package, deploy's checks,
    and the tests' recording bus. Tests that play a foreign party (an
    attacker's probe, a ROS node, a service that never answers) use Zenoh as
    that party would, and are not ours to route through the runtime."""
    files = set(SRC.rglob("*.py"))
    return sorted(files | set((ROOT / "deploy").rglob("*.py")) | {ROOT / "tests" / "conftest.py"})


def reaching_past_the_runtime(path: Path) -> list[str]:
    """``file:line name`` of each Zenoh input declared, or runtime private used, outside the runtime."""
    import ast

    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Attribute):
            if node.attr in DECLARING and path != INPUTS_MODULE:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.attr}")
            elif node.attr in PRIVATE and path not in (INPUTS_MODULE, RUNTIME_MODULE):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.attr}")
    return found


def test_only_the_runtime_declares_zenoh_inputs_or_holds_a_services_threads():
    found = [hit for path in our_sources() for hit in reaching_past_the_runtime(path)]
    assert not found, "use wander.bus.inputs (Inputs / Service.subscribe, tap, serve, mailbox, liveliness):\n" + \
        "\n".join(found)


@pytest.mark.parametrize("line, name", [("session.declare_subscriber(key, print)", "declare_subscriber"),
                                        ("self.session.declare_queryable(key)", "declare_queryable"),
                                        ("self._entities.append(sub)", "_entities"),
                                        ("self._thread(run, 'rx')", "_thread")])
def test_a_subscriber_declared_by_hand_is_caught(tmp_path, line, name, monkeypatch):
    fake_root = tmp_path / "repo"
    planted = fake_root / "src" / "wander" / "x" / "node.py"
    planted.parent.mkdir(parents=True)
    planted.write_text(f"def setup(self, session, key, run, sub):\n    {line}\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake_root)
    assert reaching_past_the_runtime(planted) == [f"src/wander/x/node.py:2 {name}"]
