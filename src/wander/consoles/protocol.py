"""The evaluation protocol on the robot (Section IV-A, evaluation phase):
``wander protocol``, a console for the lab workstation.

For one subject it runs LT1 (M = 10, D = 120), LT2 (M = 33, D = 72.6) and the
subject's PBO parameters in a counterbalanced order (the six orders of three
conditions, cycled over the subjects in the order they are run), each a
trial on the predefined path: the parameters go on the robot through the
controller, the recorder records the trial (one file per condition, with
condition_start / condition_stop marks), and the subject's NASA-TLX (six
subscales, 0-100) is entered at the console afterwards and stored with the
session in ``<data_dir>/protocol/<subject>-<time>.json``. ``wander report``
turns a folder of those into the study report.

Nothing entered is lost: every step (the order, each condition's parameters
and recording, each NASA-TLX set) is appended to
``<subject>-<time>.jsonl`` and fsync'ed as it happens, like a tuning
session's log; the ``.json`` summary is written at the end. Ctrl-C stops the
recording the protocol started and says what was kept. The recorder records
from its start-up by default (``recorder.autostart``): the protocol stops
that recording (its file is complete and kept) and records each condition in
a file of its own.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Callable

from wander.names import check_subject
from wander.bus.errors import RequestRejected
from wander.bus.messages import AdmittanceParams, Mark, ParamsRequest, ProfileList, RecordStart, RecordStatus
from wander.bus.session import request
from wander.params import CONDITIONS, ORDERS, TLX

TLX_PROMPTS = {
    "mental": "Mental demand: how mentally demanding was the task?",
    "physical": "Physical demand: how physically demanding was the task?",
    "temporal": "Temporal demand: how hurried or rushed was the pace?",
    "performance": "Performance: how unsuccessful were you (0 perfect, 100 failure)?",
    "effort": "Effort: how hard did you have to work?",
    "frustration": "Frustration: how insecure, irritated or stressed were you?",
}


def ask_tlx(read: Callable[[str], str], write: Callable[[str], None]) -> dict[str, int]:
    """The six subscales, each re-asked until it is a whole number 0-100."""
    out = {}
    for key in TLX:
        while True:
            raw = read(f"  {TLX_PROMPTS[key]} [0-100]: ").strip()
            if raw.isdigit() and 0 <= int(raw) <= 100:
                out[key] = int(raw)
                break
            write(f"  {raw!r} is not a whole number from 0 to 100")
    return out


def next_order_index(folder: Path) -> int:
    """Subjects run so far: the next one takes the next counterbalanced order."""
    return len(list(folder.glob("*.json"))) if folder.exists() else 0


def pbo_from_profiles(session, keys, subject: str) -> tuple[float, float]:
    plist = request(session, keys.profiles_list, None, ProfileList)
    for p in plist.profiles:
        if p.subject == subject:
            return p.params.M, p.params.D
    raise RequestRejected(f"no PBO profile for {subject!r}: tune them first (wander tune) or pass --pbo M D")


def _append(path: Path, event: dict) -> None:
    with open(path, "a") as fh:
        fh.write(json.dumps({"time": time.time(), **event}) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _take_recorder(session, keys, write: Callable[[str], None]) -> None:
    """The recorder free for the protocol's own files: a recording already
    running (the recorder's start-up one) is stopped, complete and kept."""
    st = request(session, keys.record_status, None, RecordStatus)
    if st.recording:
        done = request(session, keys.record_stop, None, RecordStatus)
        write(f"the recorder's running recording {done.name} was stopped (kept: {', '.join(done.files)}); "
              "each condition is recorded in its own file")


def run_protocol(session, keys, subject: str, body_mass_kg: float, height_m: float, pbo: tuple[float, float],
                 folder: Path, order_index: int | None, trial: Callable[[str], None],
                 tlx: Callable[[str], dict[str, int]], write: Callable[[str], None] = print) -> Path:
    check_subject(subject)  # it names the protocol's log file
    folder.mkdir(parents=True, exist_ok=True)
    index = next_order_index(folder) if order_index is None else order_index
    order = ORDERS[index % len(ORDERS)]
    write(f"subject {subject}: order {' -> '.join(order)} (counterbalancing index {index})")
    stem = f"{subject}-{time.strftime('%Y%m%d-%H%M%S')}"
    log = folder / f"{stem}.jsonl"
    record = {"subject": subject, "body_mass_kg": body_mass_kg, "height_m": height_m, "order": list(order),
              "order_index": index, "pbo": list(pbo), "conditions": {}, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    _append(log, {"type": "start", **{k: v for k, v in record.items() if k != "conditions"}})
    _take_recorder(session, keys, write)
    recording = None  # the recording this protocol started and has not stopped
    cond = None
    try:
        for cond in order:
            m, d = pbo if cond == "PBO" else CONDITIONS[cond]
            applied = request(session, keys.params_set, ParamsRequest(M=m, D=d), AdmittanceParams, timeout_s=5.0)
            st = request(session, keys.record_start,
                         RecordStart(name=f"{subject}-{cond}-{time.strftime('%Y%m%d-%H%M%S')}", subject=subject,
                                     condition=cond, metadata={"order": ",".join(order)}), RecordStatus)
            recording = st
            request(session, keys.record_mark, Mark(kind="condition_start", detail={"condition": cond, "M": m, "D": d}),
                    RecordStatus)
            _append(log, {"type": "condition_start", "condition": cond, "params": applied.model_dump(),
                          "recordings": st.files})
            write(f"[{cond}] M = {applied.M:.2f} kg, D = {applied.D:.2f} N s/m on the robot; recording {st.files[0]}")
            trial(cond)
            request(session, keys.record_mark, Mark(kind="condition_stop", detail={"condition": cond}), RecordStatus)
            _append(log, {"type": "condition_stop", "condition": cond})
            scores = tlx(cond)
            _append(log, {"type": "nasa_tlx", "condition": cond, "tlx": scores})
            request(session, keys.record_mark, Mark(kind="nasa_tlx", detail={"condition": cond, **scores}), RecordStatus)
            done = request(session, keys.record_stop, None, RecordStatus)
            recording = None
            _append(log, {"type": "condition_done", "condition": cond, "recordings": done.files})
            record["conditions"][cond] = {"params": applied.model_dump(), "recordings": done.files, "tlx": scores}
    except KeyboardInterrupt:
        stopped = ""
        if recording is not None:
            try:
                done = request(session, keys.record_stop, None, RecordStatus)
                stopped = f"; the {cond} recording was stopped ({', '.join(done.files)})"
            except Exception as exc:  # noqa: BLE001 - said, and the rest is still kept
                stopped = f"; the {cond} recording could NOT be stopped ({exc}): run wander record stop"
        _append(log, {"type": "interrupted", "condition": cond})
        kept = ", ".join(f"{c} (recording and NASA-TLX)" for c in record["conditions"]) or "no complete condition"
        write(f"\ninterrupted during {cond}: kept {kept} in {log}{stopped}")
        raise
    path = folder / f"{stem}.json"
    path.write_text(json.dumps(record, indent=2))
    _append(log, {"type": "finished", "summary": str(path)})
    write(f"stored {path} (every step also in {log})")
    return path


def study_from_protocols(folder: Path) -> dict:
    """The lab's protocol files in the shape ``study_report`` reads; every
    metric is recomputed from the recordings the files name."""
    from wander.evaluation.recordings import file_metrics
    from wander.evaluation.report import trial_problem

    subjects, files, dates = [], [], []
    for k, path in enumerate(sorted(Path(folder).glob("*.json")), 1):
        rec = json.loads(path.read_text())
        files.append(str(path))
        dates.append(rec.get("started", "-")[:10])
        metrics = {}
        for cond, c in rec["conditions"].items():
            rows = {r["condition"]: r for f in c["recordings"] for r in file_metrics(f, by_condition=True)}
            row = rows.get(cond) or next(iter(rows.values()))
            metrics[cond] = {**row, "excluded": trial_problem(row)}
        first = rec["conditions"][rec["order"][0]]["recordings"][0]
        subjects.append({
            "subject": k, "name": rec["subject"], "height_cm": round(100 * rec["height_m"]),
            "weight_kg": rec["body_mass_kg"], "paper_pbo": [float("nan"), float("nan")],
            "tuning": {"best": rec["pbo"]},
            "evaluation": {"order": rec["order"], "tlx": {c: v["tlx"] for c, v in rec["conditions"].items()},
                           "recording": first, "metrics": metrics},
        })
    return {"config": {"kind": "lab", "files": files, "dates": sorted(set(dates))}, "subjects": subjects}
