"""The base of every configuration section, and the rules shared by several."""

from __future__ import annotations

import re

from pydantic import BaseModel, ConfigDict

_ROBOT_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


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
