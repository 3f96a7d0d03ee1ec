"""Reading recordings back: the wrench and odometry streams of an MCAP file,
split into trials by the /events marks (their metrics: wander.evaluation.recordings)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from wander.recorder.mcap_log import EVENTS_TOPIC


def wrench_row(d: dict) -> tuple:
    """A wrench message (its JSON) as a row of load()'s "wrench" array."""
    f, t = d["force"], d["torque"]
    return (d["stamp"], f["x"], f["y"], f["z"], t["x"], t["y"], t["z"])


def odom_row(d: dict) -> tuple:
    """An odometry message (its JSON) as a row of load()'s "odom" array."""
    return (d["stamp"], d["x"], d["y"], d["yaw"], d["vx"], d["vy"], d.get("ax", 0.0), d.get("ay", 0.0))


def arrays(wrench: list[tuple], odom: list[tuple]) -> dict:
    """Rows as load()'s arrays, empty ones shaped too."""
    return {"wrench": np.array(wrench).reshape(-1, 7), "odom": np.array(odom).reshape(-1, 8)}


def load(path: Path) -> dict:
    """{"meta": session metadata, "events": [...], "wrench": (t, 6 cols), "odom": (t, x, y, yaw, vx, vy, ax, ay)}"""
    wrench, odom, events, meta = [], [], [], {}
    wrench_ns, odom_ns = [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for rec in reader.iter_metadata():
            if rec.name == "session":
                meta = dict(rec.metadata)
        with open(path, "rb") as fh2:
            # In file order, then a stable sort by log time: the order the
            # reader's log-time merge gives, without its heap per message
            # (most of the reading time of a long recording).
            for _, channel, msg in make_reader(fh2).iter_messages(log_time_order=False):
                topic = channel.topic
                if topic.endswith("/sensor/wrench"):
                    wrench.append(wrench_row(json.loads(msg.data)))
                    wrench_ns.append(msg.log_time)
                elif topic.endswith("/base/odom"):
                    odom.append(odom_row(json.loads(msg.data)))
                    odom_ns.append(msg.log_time)
                elif topic == EVENTS_TOPIC:
                    events.append(json.loads(msg.data))
    out = arrays(wrench, odom)
    for name, ns in (("wrench", wrench_ns), ("odom", odom_ns)):
        if any(b < a for a, b in zip(ns, ns[1:])):
            out[name] = out[name][np.argsort(np.array(ns, dtype=np.int64), kind="stable")]
    return {"meta": meta, "events": events, **out}


def trials(rec: dict) -> list[tuple[str, float, float]]:
    """(condition, start, end) from condition_start/condition_stop marks; the
    whole file as the metadata's condition when there are none."""
    out, open_at = [], {}
    for ev in sorted(rec["events"], key=lambda e: e["stamp"]):
        cond = str(ev.get("detail", {}).get("condition", ""))
        if ev["kind"] == "condition_start":
            open_at[cond] = ev["stamp"]
        elif ev["kind"] == "condition_stop" and cond in open_at:
            out.append((cond, open_at.pop(cond), ev["stamp"]))
    if not out:
        o = rec["odom"]
        if len(o):
            out.append((rec["meta"].get("condition", "") or "all", float(o[0, 0]), float(o[-1, 0])))
    return out
