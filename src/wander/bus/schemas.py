"""What each bus channel is outside the bus, defined once: the topic, the
message model and the JSON Schema under which the recorder writes it to
MCAP and the Foxglove bridge serves it live, and each field's unit (the
bracketed end of its description, wander.bus.messages) for the exports.

A channel's topic is its full key (``wander/<robot_id>/<suffix>``), in
recordings and live alike, plus ``/events`` for the recorder's session events.
"""

from __future__ import annotations

import functools
import json
import re

from wander.bus import messages
from wander.bus.contract import KEY_TABLE

EVENTS_TOPIC = "/events"
EVENT_SCHEMA = {
    "title": "SessionEvent",
    "type": "object",
    "properties": {
        "stamp": {"type": "number", "description": "when, seconds since the Unix epoch [s]"},
        "kind": {"type": "string", "description": "the event: a mark's kind (e.g. condition_start), or one of the automatic ones of wander.recorder.rules (the e-stop and its release, each answer) [-]"},
        "detail": {"type": "object", "description": "what goes with it [-]"},
    },
}
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

_UNIT = re.compile(r"\[([^\[\]]+)\]\s*$")


def key_suffix(key: str, robot_prefix: str) -> str | None:
    """``<suffix>`` of ``wander/<id>/<suffix>``; None for a key not under the prefix."""
    return key[len(robot_prefix) + 1:] if key.startswith(robot_prefix + "/") else None


def model_for_suffix(suffix: str) -> type[messages.Message] | None:
    """The message model of a published key's suffix (by the key table; families match any member)."""
    parts = suffix.split("/")
    for spec in KEY_TABLE:
        if spec.kind != "pub":
            continue
        pattern = spec.suffix.split("/")
        if len(pattern) == len(parts) and all(p.startswith("{") or p == q for p, q in zip(pattern, parts)):
            return spec.model
    return None


def model_for_key(key: str, robot_prefix: str) -> type[messages.Message] | None:
    """The message model of one of our keys, or None."""
    suffix = key_suffix(key, robot_prefix)
    return None if suffix is None else model_for_suffix(suffix)


@functools.cache
def json_schema(model: type[messages.Message]) -> dict:
    """The model's JSON Schema (units in every description)."""
    return model.model_json_schema()


def channel_schema(key: str, robot_prefix: str) -> tuple[str, dict] | None:
    """(schema name, JSON Schema) of a channel: a bus key's model, the events' own; None if unknown."""
    if key == EVENTS_TOPIC:
        return "SessionEvent", EVENT_SCHEMA
    model = model_for_key(key, robot_prefix)
    return None if model is None else (model.__name__, json_schema(model))


def schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema).encode()


def unit_of(description: str | None) -> str | None:
    """The unit a description ends with (``"planar speed [m/s]"`` -> ``"m/s"``), or None."""
    m = _UNIT.search(description or "")
    return m.group(1) if m else None


def field_units(schema: dict) -> dict[str, str]:
    """Every leaf path of a JSON Schema (``force.x``) and its unit, following
    $refs; a map's values under ``name.*``. Paths without a stated unit are left out."""
    defs = schema.get("$defs", {})
    out: dict[str, str] = {}

    def resolve(node: dict) -> dict:
        while "$ref" in node:
            node = defs.get(node["$ref"].rsplit("/", 1)[-1], {})
        for alt in node.get("anyOf", []):  # "X | None": the X
            if alt.get("type") != "null":
                return resolve(alt)
        return node

    def walk(node: dict, path: str, unit: str | None, depth: int) -> None:
        target = resolve(node)
        unit = unit_of(node.get("description")) or unit_of(target.get("description")) or unit
        props = target.get("properties")
        if props and depth < 8:
            for name, sub in props.items():
                walk(sub, f"{path}.{name}" if path else name, None, depth + 1)
            return
        extra = target.get("additionalProperties")
        if isinstance(extra, dict) and depth < 8:
            walk(extra | ({"description": node["description"]} if "description" in node and
                          "description" not in extra else {}), f"{path}.*", unit, depth + 1)
        if unit is not None and path:
            out[path] = unit

    walk(schema, "", None, 0)
    return out


def leading_stamp(payload: bytes) -> float | None:
    """The top-level "stamp" of our messages, which is their first field,
    without parsing the whole document (this runs for every sample)."""
    if not payload.startswith(b'{"stamp":'):
        try:
            doc = json.loads(payload)
        except (json.JSONDecodeError, UnicodeDecodeError):
            return None
        stamp = doc.get("stamp") if isinstance(doc, dict) else None
        return float(stamp) if isinstance(stamp, (int, float)) else None
    end = payload.find(b",", 9)
    try:
        return float(payload[9:end if end > 0 else -1])
    except ValueError:
        return None
