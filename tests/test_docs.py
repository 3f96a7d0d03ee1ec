"""README a guide, docs/ the manual (issue 30, item 8): README's length; every
`wander` command and flag, `make` target, setting, WANDER_* variable, repository
path and relative link that README.md or docs/ names exists; every TOML example
is a valid configuration; every measured table in docs/results/ says its date,
machine, commit and command; the generated tables are what the code generates
now.

    .venv/bin/python tests/test_docs.py --write     # rewrite the generated tables in docs/
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import sys
import tomllib
import types
import typing
from pathlib import Path

import annotated_types
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 250


def doc_files() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


# ------------------------------------------------------------------ markdown

FENCE = re.compile(r"^```([\w+-]*)[^\n]*\n(.*?)^```[ \t]*$", re.M | re.S)
INLINE = re.compile(r"`([^`]+)`")


def fences(text: str) -> list[tuple[str, str]]:
    """The fenced code blocks: (language, body)."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(text)]


def prose(text: str) -> str:
    """The text with its fenced code blocks blanked (line numbers kept)."""
    return FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)


def inline_code(text: str) -> list[str]:
    """The inline code spans outside fenced blocks, whitespace made single
    spaces (a span may wrap across lines; never across a paragraph)."""
    return [" ".join(s.split()) for s in INLINE.findall(prose(text)) if "\n\n" not in s]


SHELL = {"", "sh", "bash", "shell", "console", "text"}


def code_lines(text: str) -> list[str]:
    """The logical lines of the shell-like code blocks: backslash continuations
    joined, comments dropped."""
    out = []
    for lang, body in fences(text):
        if lang not in SHELL:
            continue
        for line in body.replace("\\\n", " ").splitlines():
            line = " ".join(re.sub(r"(^|\s)#.*", "", line).split())
            if line:
                out.append(line)
    return out


GENERATED = re.compile(r"<!-- generated: ([\w ]+) -->\n.*?\n<!-- end generated: \1 -->", re.S)


def written(path: Path) -> str:
    """A doc's text less its generated blocks (test_generated_references_are_current
    checks those), so what the checks below find is what a person wrote."""
    return GENERATED.sub("", path.read_text())


def named(text: str) -> list[str]:
    """Everything that may name a command: code lines and inline code."""
    return code_lines(text) + inline_code(text)


# ------------------------------------------------------------------ 1. README is a guide

def test_readme_is_at_most_250_lines():
    n = README.read_text().count("\n")
    assert n <= MAX_README_LINES, f"README.md has {n} lines; at most {MAX_README_LINES}: move text to docs/"


# ------------------------------------------------------------------ 2. commands

WANDER = re.compile(r"(?:^|(?<=[\s(]))wander[ \t]+(?=[a-z-])(.*)")
MAKE = re.compile(r"(?:^|(?<=[\s(]))make[ \t]+([a-z][\w-]*)")
FLAG = re.compile(r"--?[A-Za-z][\w-]*(?:=.*)?")
WORD = re.compile(r"[a-z][a-z0-9_-]*")


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser] | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return None


def _tokens(rest: str) -> list[str]:
    rest = re.split(r"\s(?:\||>>?|&&|;|2>)(?:\s|$)", rest, maxsplit=1)[0]
    try:
        tokens = shlex.split(rest)
    except ValueError:
        tokens = rest.split()
    return [t.strip("[]") for t in tokens if t.strip("[]")]


def command_problems(parser: argparse.ArgumentParser, tokens: list[str]) -> list[str]:
    """What in ``wander TOKENS`` the parser does not know: a subcommand, a flag
    of it, a value out of a flag's or a positional's choices. Placeholders
    (FILE, SUBJECT, <...>, ...) are not checked."""
    path, p, i = ["wander"], parser, 0
    while (subs := _subcommands(p)) is not None and i < len(tokens) and not tokens[i].startswith("-"):
        if tokens[i] not in subs:
            return [f"`{' '.join(path)}` has no subcommand {tokens[i]!r}"]
        p = subs[tokens[i]]
        path.append(tokens[i])
        i += 1
    if any(a.nargs == argparse.REMAINDER for a in p._actions):
        return []  # it takes any arguments (netft-sim)
    where = " ".join(path)
    options = {o: a for a in p._actions for o in a.option_strings}
    rest, problems = tokens[i:], []
    positional = [a for a in p._actions if not a.option_strings and a.choices
                  and not isinstance(a, argparse._SubParsersAction)]
    if positional and rest and WORD.fullmatch(rest[0]) and rest[0] not in positional[0].choices:
        problems.append(f"`{where}` takes no {rest[0]!r} (one of {', '.join(map(str, positional[0].choices))})")
    for j, t in enumerate(rest):
        if not FLAG.fullmatch(t):
            continue
        flag = t.split("=", 1)[0]
        action = options.get(flag)
        if action is None:
            problems.append(f"`{where}` has no option {flag}")
            continue
        if action.choices and "=" not in t:
            values = []
            for v in rest[j + 1:]:
                if v.startswith("-") or not WORD.fullmatch(v):
                    break
                values.append(v)
                if action.nargs not in ("+", "*"):
                    break
            problems += [f"`{where} {flag}` takes no {v!r}" for v in values if v not in action.choices]
    return problems


def test_every_wander_command_and_flag_the_docs_name_exists():
    from wander.consoles.cli import build_parser

    parser = build_parser()
    problems, seen = [], 0
    for path in doc_files():
        for line in named(written(path)):
            m = WANDER.search(line)
            if m is None:
                continue
            seen += 1
            problems += [f"{rel(path)}: `{line}`: {p}" for p in command_problems(parser, _tokens(m.group(1)))]
    assert seen > 100, f"only {seen} wander commands found: is the extraction broken?"
    assert not problems, "\n".join(problems)


def test_every_make_target_the_docs_name_exists():
    targets = set(re.findall(r"^([A-Za-z][\w-]*):", (ROOT / "Makefile").read_text(), re.M))
    problems = [f"{rel(path)}: `{line}`: no make target {m.group(1)!r}"
                for path in doc_files() for line in named(written(path))
                for m in [MAKE.search(line)] if m and m.group(1) not in targets]
    assert not problems, "\n".join(problems)


def test_the_extraction_sees_what_it_should():
    from wander.consoles.cli import build_parser

    parser = build_parser()
    text = ("```sh\nwander bench pbo --seeds 40 \\\n  --oracle exact wrong20  # a comment --nope\n```\n"
            "and `wander up --profile\nlab` then `docker-compose run --rm console wander status`.\n")
    lines = [WANDER.search(x).group(1) for x in named(text)]
    assert lines == ["bench pbo --seeds 40 --oracle exact wrong20", "up --profile lab", "status"]
    assert all(command_problems(parser, _tokens(x)) == [] for x in lines)
    assert command_problems(parser, _tokens("bench pbo --sedes 4")) == ["`wander bench pbo` has no option --sedes"]
    assert command_problems(parser, _tokens("up --profile moon"))
    assert command_problems(parser, _tokens("estopp"))
    assert command_problems(parser, _tokens("run routr"))
    assert command_problems(parser, _tokens("metrics FILE.mcap [--by-condition] [--json]")) == []


# ------------------------------------------------------------------ 3. settings

FILE_EXT = {"py", "json", "jsonl", "toml", "md", "png", "mcap", "csv", "txt", "pem", "key", "yml", "yaml", "sh",
            "parquet"}


def _section_of(annotation) -> type[BaseModel] | None:
    for t in (annotation, *typing.get_args(annotation)):
        if isinstance(t, type) and issubclass(t, BaseModel):
            return t
    return None


def _sections() -> list[str]:
    from wander.config import WanderConfig

    return [n for n, info in WanderConfig.model_fields.items() if _section_of(info.annotation)]


def setting_exists(parts: list[str]) -> bool:
    from wander.config import WanderConfig

    model: type[BaseModel] | None = WanderConfig
    for k, part in enumerate(parts):
        info = model.model_fields.get(part)
        if info is None:
            return False
        model = _section_of(info.annotation)
        if model is None:  # a value: only a table (dict) has keys below it
            return k == len(parts) - 1 or typing.get_origin(info.annotation) is dict
    return True


def setting_names(text: str) -> list[str]:
    """Dotted names that start with a configuration section (`recorder.queue`,
    `[zenoh.security]`, `--set console.host=...`), in code: Python module
    names (wander.bus), file names (console.py) and Foxglove's schema names
    (foxglove.PoseInFrame) are not settings."""
    pattern = re.compile(rf"(?<![\w./-])(?:{'|'.join(_sections())})(?:\.\w+)+")
    out = []
    for chunk in inline_code(text) + [body for _, body in fences(text)]:
        for name in pattern.findall(chunk):
            parts = name.split(".")
            if parts[-1] in FILE_EXT or (parts[0] == "foxglove" and parts[1][:1].isupper()):
                continue
            out.append(name)
    return out


def test_every_setting_the_docs_name_exists():
    problems, seen = [], 0
    for path in doc_files():
        for name in setting_names(written(path)):
            seen += 1
            if not setting_exists(name.split(".")):
                problems.append(f"{rel(path)}: `{name}` is no setting")
    assert seen > 40, f"only {seen} settings found: is the extraction broken?"
    assert not problems, "\n".join(problems)


REFUSED_EXAMPLE = re.compile(r"```\n\$ [^\n]*\nwander: unknown environment variable.*?```", re.S)


def test_every_wander_variable_the_docs_name_is_a_setting():
    from wander.config import ENV_RESERVED, env_names

    fields, sections = env_names()
    known = set(fields) | set(sections) | set(ENV_RESERVED)
    problems = [f"{rel(path)}: {name} is no setting"
                for path in doc_files()
                for name in sorted(set(re.findall(r"\bWANDER_[A-Z0-9_]*[A-Z0-9]",
                                                  REFUSED_EXAMPLE.sub("", path.read_text()))))
                if name not in known]
    assert not problems, "\n".join(problems)


def test_every_toml_example_is_a_valid_configuration():
    from wander.config import load_config

    problems, seen = [], 0
    for path in doc_files():
        for lang, body in fences(path.read_text()):
            if lang != "toml":
                continue
            seen += 1
            try:
                load_config(env={}, overrides=tomllib.loads(body))
            except Exception as exc:  # noqa: BLE001 - any failure is the finding, said with its file
                problems.append(f"{rel(path)}: {body.splitlines()[0]}: {exc}")
    assert seen >= 4 and not problems, "\n".join(problems)


# ------------------------------------------------------------------ 4. paths and links

REPO_PATH = re.compile(r"(?:tests|shared|services|consoles|evaluation|deploy|docs|\.ci)/[\w./*-]*")
# Folders deploy/make-config.sh makes, not kept in the repository.
MADE_BY_MAKE_CONFIG = {"deploy/ca/", "deploy/lab-lab1/"}


def test_every_repository_path_the_docs_name_exists():
    problems = []
    for path in doc_files():
        for span in inline_code(written(path)):
            if not REPO_PATH.fullmatch(span) or span in MADE_BY_MAKE_CONFIG:
                continue
            found = list(ROOT.glob(span)) if "*" in span else [ROOT / span] if (ROOT / span).exists() else []
            if not found:
                problems.append(f"{rel(path)}: `{span}` does not exist")
    assert not problems, "\n".join(problems)


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    out, counts = set(), {}
    for m in re.finditer(r"^#{1,6}\s+(.*?)\s*#*$", prose(path.read_text()), re.M):
        s = slug(m.group(1))
        n = counts.get(s, 0)
        counts[s] = n + 1
        out.add(s if n == 0 else f"{s}-{n}")
    return out


def test_every_relative_link_points_to_a_file_and_heading_that_exist():
    problems = []
    for path in doc_files():
        text = INLINE.sub("", prose(written(path)))
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target):
                continue  # https:, mailto:
            file, _, anchor = target.partition("#")
            dest = (path.parent / file).resolve() if file else path
            if not dest.exists():
                problems.append(f"{rel(path)}: ({target}): no such file")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                problems.append(f"{rel(path)}: ({target}): no such heading in {rel(dest)}")
    assert not problems, "\n".join(problems)


# ------------------------------------------------------------------ 5. measured results

MEASURED = re.compile(r"^Measured: .*\b\d{4}-\d\d-\d\d\b.*\bcommit [0-9a-f]{7,40}\b.*\bcommand", re.M)


def test_every_table_of_measured_results_says_its_date_machine_commit_and_command():
    problems = []
    for path in sorted((DOCS / "results").glob("*.md")):
        lines = prose(path.read_text()).splitlines()
        since, i = 0, 0  # since: the line after the last heading or table
        while i < len(lines):
            if lines[i].startswith("#"):
                since = i + 1
            elif lines[i].startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
                if not MEASURED.search("\n".join(lines[since:i])):
                    problems.append(f"{rel(path)}:{i + 1}: a table with no 'Measured: DATE, MACHINE, commit X; "
                                    f"command: ...' line above it")
                while i < len(lines) and lines[i].startswith("|"):
                    i += 1
                since = i
                continue
            i += 1
    assert not problems, "\n".join(problems)


# ------------------------------------------------------------------ 6. generated references

def _type_name(t) -> str:
    if t is type(None):
        return "None"
    if isinstance(t, type) and issubclass(t, BaseModel):
        return "section"
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is typing.Literal:
        return " / ".join(json.dumps(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in sorted(args, key=lambda a: a is type(None)))
    if origin is list:
        return f"list of {_type_name(args[0])}"
    if origin is tuple:
        return "(" + ", ".join("..." if a is Ellipsis else _type_name(a) for a in args) + ")"
    if origin is dict:
        return f"table of {_type_name(args[0])} to {_type_name(args[1])}"
    return getattr(t, "__name__", str(t))


def _allowed(info) -> str:
    out = []
    for m in info.metadata:
        for cls, op, attr in ((annotated_types.Gt, ">", "gt"), (annotated_types.Ge, ">=", "ge"),
                              (annotated_types.Lt, "<", "lt"), (annotated_types.Le, "<=", "le")):
            if isinstance(m, cls):
                out.append(f"{op} {getattr(m, attr)}")
        if isinstance(m, annotated_types.MinLen):
            out.append(f"at least {m.min_length} characters")
        if isinstance(m, annotated_types.MaxLen):
            out.append(f"at most {m.max_length} characters")
        if getattr(m, "pattern", None):
            out.append(f"matches `{m.pattern}`")
    return ", ".join(out)


def _value(v) -> str:
    if v is None:
        return "None"
    if isinstance(v, BaseModel):
        v = v.model_dump(mode="json")
    return json.dumps(v, ensure_ascii=False)


def _cell(s: str) -> str:
    """One table cell: one line, pipes escaped, reST's ``code`` as Markdown's."""
    return " ".join(s.split()).replace("|", "\\|").replace("``", "`")


def _description(info) -> str:
    from wander.config.section import secret_kind

    text = info.description or ""
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    kind = secret_kind(info)
    if kind is True:
        text += "; secret: hidden (`<redacted>`) in everything the stack writes down"
    elif kind == "file":
        text += "; names a secret file: its path is hidden (`<redacted>`) the same way"
    if "fitted" in extra:
        lo, hi = extra["fitted"]["plausible"]
        text += f"; fitted by `wander study --calibrate`, plausible {lo:g} to {hi:g}"
    return _cell(text.lstrip("; "))


def _rows(model: type[BaseModel], value, prefix: str) -> list[str]:
    from pydantic_core import PydanticUndefined

    rows = []
    for name, info in model.model_fields.items():
        dotted = f"{prefix}{name}"
        sub = _section_of(info.annotation)
        here = getattr(value, name) if value is not None else (
            None if info.default is PydanticUndefined else info.default)
        if sub is not None:
            doc = _cell(sub.__dict__.get("__doc__") or "")
            desc = "; ".join(x for x in (_description(info), doc) if x)
            unset = " (unset by default)" if here is None else ""
            rows.append(f"| `{dotted}` | {_cell(_type_name(info.annotation))}{unset} | | | {desc} |")
            rows += _rows(sub, here, dotted + ".")
        else:
            default = "required" if value is None and info.is_required() else f"`{_cell(_value(here))}`"
            rows.append(f"| `{dotted}` | {_cell(_type_name(info.annotation))} | {default} | "
                        f"{_cell(_allowed(info))} | {_description(info)} |")
    return rows


def config_reference() -> str:
    """Every setting of WanderConfig, a table per section: its dotted name,
    type, default, allowed values and description."""
    from wander.config import WanderConfig

    header = ["| setting | type | default | allowed | description |", "|---|---|---|---|---|"]
    cfg = WanderConfig()
    top = {n: i for n, i in WanderConfig.model_fields.items() if _section_of(i.annotation) is None}
    out = ["#### Top level", "", *header]
    out += [r for r in _rows(WanderConfig, cfg, "") if r.split("`")[1] in top]
    for name, info in WanderConfig.model_fields.items():
        sub = _section_of(info.annotation)
        if sub is None:
            continue
        out += ["", f"#### `{name}`", ""]
        doc = sub.__dict__.get("__doc__")
        if doc:
            out += [_cell(doc), ""]
        out += [*header, *_rows(sub, getattr(cfg, name), name + ".")]
    return "\n".join(out)


def generated() -> dict[str, tuple[Path, typing.Callable[[], str]]]:
    """Each generated block: the file it is in and the function that writes it."""
    from wander.bus.contract import markdown_table as key_table
    from wander.bus.security import identity_table, markdown_table as access_table
    from wander.optimizer.preference_optimizer import hyperparameter_table

    reference = DOCS / "reference.md"
    return {"config": (reference, config_reference), "key table": (reference, key_table),
            "identity table": (reference, identity_table), "access table": (reference, access_table),
            "hyperparameters": (DOCS / "tuning.md", hyperparameter_table)}


def _block(name: str) -> re.Pattern:
    n = re.escape(name)
    return re.compile(rf"(<!-- generated: {n} -->\n)(.*?)(\n<!-- end generated: {n} -->)", re.S)


def test_generated_references_are_current():
    stale = []
    for name, (path, make) in generated().items():
        found = _block(name).findall(path.read_text())
        assert len(found) == 1, f"{rel(path)} needs one <!-- generated: {name} --> block, has {len(found)}"
        if found[0][1] != make():
            stale.append(f"{rel(path)}: the generated {name} is not current")
    assert not stale, "\n".join(stale) + "\nregenerate: .venv/bin/python tests/test_docs.py --write"


def test_the_config_reference_names_every_setting():
    from wander.config import env_names

    reference = (DOCS / "reference.md").read_text()
    fields, sections = env_names()
    for env in fields + sections:
        dotted = env[len("WANDER_"):].lower().replace("__", ".")
        assert re.search(rf"(^#### |\| )`{re.escape(dotted)}`", reference, re.I | re.M), dotted


def write() -> list[str]:
    changed = []
    for name, (path, make) in generated().items():
        text = path.read_text()
        new = _block(name).sub(lambda m: m.group(1) + make() + m.group(3), text)
        if new != text:
            path.write_text(new)
            changed.append(f"{rel(path)}: {name}")
    return changed


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: .venv/bin/python tests/test_docs.py --write   (rewrites the generated tables in docs/)")
    print("\n".join(write()) or "every generated table is current")
