"""Reading recordings back: the wrench and odometry streams of an MCAP file,
split into trials by the /events marks (their metrics: wander.evaluation.recordings)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from wander.recorder.mcap_log import EVENTS_TOPIC
from wander.recorder.mcap_scan import Scanned, scan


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


def _documents(datas: list[bytes]) -> list:
    """Each message's JSON, parsed as one array (one call of the C scanner
    instead of one per message); a message that is no JSON document is
    found by parsing them one by one, and raises as it would alone."""
    try:
        docs = json.loads(b"[" + b",".join(datas) + b"]")
    except ValueError:
        docs = None
    if docs is None or len(docs) != len(datas):  # a broken or a multi-value message
        docs = [json.loads(d) for d in datas]
    return docs


def load(path: Path) -> dict:
    """{"meta": session metadata, "events": [...], "wrench": (t, 6 cols), "odom": (t, x, y, yaw, vx, vy, ax, ay)}"""
    found = Scanned()
    data: dict[str, list[bytes]] = {"wrench": [], "odom": [], "events": [], "": []}
    log_ns: dict[str, list[int]] = {"wrench": [], "odom": [], "events": [], "": []}
    kind: dict[int, str] = {}
    # In file order, then a stable sort by log time: the order a log-time
    # merge gives (mcap_scan: the library's reader costs most of the time).
    for cid, log_time, payload in scan(Path(path).read_bytes(), found):
        k = kind.get(cid)
        if k is None:
            topic = found.topics.get(cid, "")
            k = ("wrench" if topic.endswith("/sensor/wrench") else "odom" if topic.endswith("/base/odom")
                 else "events" if topic == EVENTS_TOPIC else "")
            if cid in found.topics:  # a channel is known before its messages (the format's rule); else ask again
                kind[cid] = k
        data[k].append(payload)
        log_ns[k].append(log_time)
    out = arrays([wrench_row(d) for d in _documents(data["wrench"])], [odom_row(d) for d in _documents(data["odom"])])
    for name in ("wrench", "odom"):
        ns = log_ns[name]
        if any(b < a for a, b in zip(ns, ns[1:])):
            out[name] = out[name][np.argsort(np.array(ns, dtype=np.int64), kind="stable")]
    return {"meta": dict(found.metadata.get("session", {})), "events": _documents(data["events"]), **out}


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
