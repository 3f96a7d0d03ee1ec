"""The base of every configuration section, and the rules shared by several."""

from __future__ import annotations

import re

from pydantic import BaseModel, ConfigDict

_ROBOT_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


# A field's ``json_schema_extra``: its value is a secret (a password, a
# token, where a private key is). ``redacted`` hides it from everything the
# stack writes down: recordings' metadata, status, logs, exports.
SECRET = {"secret": True}
# A path to a file whose contents are secret (a private key, a users file):
# redacted in data like a secret; the file itself is checked where it is
# read (warn_if_readable), not the configuration that names it.
SECRET_FILE = {"secret": "file"}
REDACTED = "<redacted>"


def fitted(lo: float, hi: float, why: str) -> dict:
    """A field's ``json_schema_extra``: a free parameter of the simulated
    person or base that ``wander study --calibrate`` fits, within the range
    [lo, hi] we state as physically plausible, for the reason ``why``."""
    return {"fitted": {"plausible": [lo, hi], "why": why}}


class Section(BaseModel):
    """Unknown fields are errors (a misspelt setting is never silently
    ignored), and NaN or infinity is never a valid value."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def validate_robot_id(robot_id: str) -> str:
    if not _ROBOT_ID.match(robot_id):
        raise ValueError(
            f"robot_id {robot_id!r} must be 1-64 characters of letters, digits, '_' or '-'"
        )
    return robot_id


# Robot ids that start with this are replays' (``wander replay``): no
# control-loop service starts under one, and a replay publishes under no other.
REPLAY_ID_PREFIX = "replay"


def is_replay_id(robot_id: str) -> bool:
    return robot_id.startswith(REPLAY_ID_PREFIX)


def secret_kind(info) -> bool | str | None:
    """A field's SECRET mark: True (its value), "file" (SECRET_FILE), None."""
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    return extra.get("secret")


def redacted(model: BaseModel) -> dict:
    """The model as JSON-ready data with every secret field's value (see
    SECRET) replaced by REDACTED; None and empty values stay as they are."""
    out = {}
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        if secret_kind(info) and value not in (None, "", []):
            out[name] = REDACTED
        elif isinstance(value, BaseModel):
            out[name] = redacted(value)
        else:
            out[name] = type(model).__pydantic_serializer__.to_python(model, mode="json", include={name})[name]
    return out
