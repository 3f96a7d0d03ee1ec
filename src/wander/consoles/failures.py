"""The consoles' one error path: a user's mistake is one line that says what
to do, and an exit code; a traceback only with ``--log-level debug``.

Every command raises (or lets through) what went wrong; ``explain`` turns
it into the line the person reads. Nothing here imports more than it needs
at the moment of the error, so that a console starts at once.
"""

from __future__ import annotations

import contextlib
import struct
from pathlib import Path

# Exit codes: 1 the action failed, 2 the command was wrong, 130 Ctrl-C (128 + SIGINT).
FAILED, USAGE, INTERRUPTED = 1, 2, 130

START_THE_STACK = "start it with `wander up`, or pass --connect ENDPOINT"
MCAP_MAGIC = b"\x89MCAP0\r\n"  # how every MCAP file begins and ends (MCAP specification, "Magic")


class UserError(Exception):
    """A mistake or a state the person can mend; the message says how."""

    def __init__(self, message: str, code: int = FAILED):
        super().__init__(message)
        self.code = code


class UsageError(UserError):
    """A command given wrongly: said with the subcommand's usage, exit 2."""

    def __init__(self, message: str):
        super().__init__(message, USAGE)


def validated(model, flags: dict[str, str], **fields):
    """``model(**fields)``, or a UsageError naming each bad field by its flag."""
    from pydantic import ValidationError

    try:
        return model(**fields)
    except ValidationError as exc:
        raise UsageError(invalid_values(exc, flags)) from None


def invalid_values(exc, flags: dict[str, str] | None = None) -> str:
    """A pydantic ValidationError as the field, the value and what is allowed,
    each field named by the flag that set it."""
    flags = flags or {}
    said = []
    for err in exc.errors():
        field = ".".join(str(p) for p in err.get("loc", ())) or "value"
        name = flags.get(field, field)
        said.append(f"{name} = {err.get('input')!r}: {_allowed(err)}")
    return "; ".join(said)


def _allowed(err: dict) -> str:
    ctx, kind = err.get("ctx") or {}, err.get("type", "")
    if kind == "string_pattern_mismatch":
        return f"not a valid id (letters, digits and {_pattern_extras(ctx.get('pattern', ''))} only)"
    if kind == "finite_number":
        return "must be a finite number"
    bound = {"greater_than_equal": ">=", "less_than_equal": "<=", "greater_than": ">", "less_than": "<"}
    if kind in bound:
        value = next(iter(ctx.values()), "")
        return f"must be {bound[kind]} {value}"
    return err.get("msg", "invalid")


def _pattern_extras(pattern: str) -> str:
    inside = pattern[pattern.find("[") + 1:pattern.find("]")] if "[" in pattern else ""
    extras = inside.replace("A-Z", "").replace("a-z", "").replace("0-9", "")
    return " ".join(extras) if extras else "nothing else"


@contextlib.contextmanager
def reading_file(path: Path | str):
    """A text file a command was given, or a UsageError naming it and why not."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    yield text


def check_recording(path: Path | str) -> None:
    """A recording that is there and whole, or a UserError saying what to do."""
    from wander.recorder.mcap_log import is_complete

    if not Path(path).is_file():
        raise UsageError(f"no such file {path}")
    with open(path, "rb") as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise UsageError(f"{path} is not an MCAP recording (it does not begin as one)")
    if not is_complete(Path(path)):
        raise UserError(f"{path} is truncated (no summary at its end: it was not closed, or was cut; if it is "
                        f"still being recorded, stop the recording first); repair it with `wander recover {path}`")


@contextlib.contextmanager
def reading_recording(path: Path | str):
    """Reading an MCAP recording: a missing, truncated or corrupt file is a
    UserError naming the file and, where it helps, the repair."""
    from mcap.exceptions import McapError

    check_recording(path)
    try:
        yield
    except (McapError, struct.error, EOFError) as exc:
        raise UserError(f"{path} is corrupt ({type(exc).__name__}); repair it with `wander recover {path}`") from exc


def explain(exc: BaseException) -> tuple[str, int] | None:
    """The one line and the exit code for what a person can mend, or None
    for what is a bug."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", INTERRUPTED
    if isinstance(exc, UserError):
        return str(exc), exc.code
    kind = type(exc).__name__
    module = type(exc).__module__
    if kind == "ConfigError" and module.startswith("wander.config"):
        return f"wander: {exc}", USAGE
    if kind == "ValidationError" and module.startswith("pydantic"):
        return f"invalid: {invalid_values(exc)}", USAGE
    if kind == "Unreachable" and module.startswith("wander.bus"):
        return f"unreachable: {exc}", FAILED
    if kind == "RequestRejected" and module.startswith("wander.bus"):
        return f"refused: {exc}", FAILED
    if kind == "ZError" and module.startswith("zenoh"):
        return f"Zenoh: {_zenoh_words(exc)}", FAILED
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)) and exc.filename:
        return f"cannot open {exc.filename}: {exc.strerror}", USAGE
    return None


def no_session(zenoh_cfg, exc: BaseException) -> UserError:
    """A Zenoh session that would not open, in words: where it tried, and what to do."""
    where = ", ".join(zenoh_cfg.connect) or "the network (no --connect, no scouting)"
    return UserError(f"unreachable: no Zenoh router answers at {where} ({_zenoh_words(exc)}); {START_THE_STACK}")


def _zenoh_words(exc: BaseException) -> str:
    """Zenoh's message without the Rust source location it ends with."""
    return str(exc).split(" at /")[0].rstrip("! ")
