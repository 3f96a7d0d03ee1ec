"""Names that become file names: a subject's id is part of the tuning
sessions', profiles', protocol logs' and recordings' paths, so it is checked
once, here, by one rule, wherever it comes from (a console's flag, a page,
a query): no separator, no ``..``, no NUL, no leading dot, bounded length."""

from __future__ import annotations

import re

SUBJECT_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
SUBJECT_RULE = "1-64 letters, digits, '_', '.' or '-', starting with a letter or a digit"
_SUBJECT = re.compile(SUBJECT_PATTERN)


def check_subject(name) -> str:
    """``name`` when it is a valid subject id; ValueError saying the rule otherwise."""
    if not isinstance(name, str) or not _SUBJECT.fullmatch(name):
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise ValueError(f"subject {shown} is not a valid subject id: {SUBJECT_RULE}")
    return name
