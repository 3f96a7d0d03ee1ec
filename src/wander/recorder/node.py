"""The recorder service: everything on the bus (by default) to MCAP.

It must never slow the control loop. Its subscriptions use Zenoh ring
channels, which drop the oldest sample when full instead of pushing back on
the publishers (a FIFO would block Zenoh's receive path and, through BLOCK
congestion control, the controller). Drops are found from gaps in each key's
``seq`` and reported in Diagnostics. At start it recovers files a crash left
unfinished.
"""

from __future__ import annotations

import json
import threading
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from wander.config.section import redacted
from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.messages import AdmittanceParams, Mark, RecordStart, RecordStatus
from wander.recorder.mcap_log import McapLog, is_complete, recover
from wander.recorder.rules import AutoEvents, GapCount
from wander.bus.inputs import Latest
from wander.bus.runtime import Service
from wander.bus.session import Unreachable, request


POLL_S = 0.02


def software_version() -> str:
    try:
        return version("wander")
    except PackageNotFoundError:
        return "unknown"


class RecorderNode(Service):
    name = "recorder"
    # One receive thread: no subscription here ever blocks (ring channels), and
    # Zenoh's default two hand ~2,200 samples a second back and forth, which
    # cost half as much again (0.09 against 0.06 of a core, measured).
    zenoh_runtime = "(rx: (worker_threads: 1))"

    def setup(self) -> None:
        rc = self.cfg.recorder
        self.folder = Path(rc.folder).expanduser()
        self.lock = threading.Lock()
        self.log_file: McapLog | None = None
        self.gaps = GapCount()  # lost samples: in the open (or last) recording, and since the start
        self.auto_events = AutoEvents(self.keys.estop, self.keys.estop_released, self.keys.session_state)
        self._recover_leftovers()
        for expr in rc.keys:
            self.tap(f"{self.keys.prefix}/{expr}", "bus", self._take, Latest(rc.queue, POLL_S))
        k = self.keys
        self.serve(k.record_start, self.on_start)
        self.serve(k.record_stop, self.on_stop)
        self.serve(k.record_mark, self.on_mark)
        self.serve(k.record_status, self._status)
        self.every(rc.flush_s, self._flush, "flush")
        if rc.autostart:
            self._start(RecordStart())

    # ----- files ----------------------------------------------------------------------
    def _recover_leftovers(self) -> None:
        if not self.folder.exists():
            return
        for path in sorted(self.folder.glob("*.mcap")):
            if path.name.endswith(".recovered.mcap") or is_complete(path):
                continue
            out = path.with_suffix(".recovered.mcap")
            kept = recover(path, out)
            path.rename(path.with_suffix(".mcap.damaged"))
            self.log.warning("recovered %s -> %s: %d messages kept", path.name, out.name, kept["messages"])

    def _start(self, req: RecordStart) -> None:
        name = req.name or time.strftime("%Y%m%d-%H%M%S")
        params = None
        try:
            params = request(self.session, self.keys.params_get, None, AdmittanceParams, timeout_s=0.5).model_dump()
        except (RequestRejected, Unreachable):
            pass  # recorded without; the params channel carries every change anyway
        meta = {
            "robot_id": self.cfg.robot_id, "subject": req.subject or "", "condition": req.condition or "",
            "parameters": json.dumps(params), "software_version": software_version(),
            "configuration": json.dumps(redacted(self.cfg)), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        } | req.metadata
        rc = self.cfg.recorder
        self.gaps.start_recording()
        self.log_file = McapLog(self.folder, name, self.keys.prefix, meta, rc.compression, rc.chunk_size,
                                int(rc.rotate_mb * 1e6) if rc.rotate_mb else None, rc.rotate_s)
        self.log.info("recording to %s", self.log_file.files[0])

    def _status(self) -> RecordStatus:
        with self.lock:
            f = self.log_file
            return RecordStatus(recording=f is not None, name=None if f is None else f.name,
                                files=[] if f is None else [str(p) for p in f.files],
                                messages=0 if f is None else f.messages,
                                dropped=0 if f is None else self.gaps.recording)

    # ----- input --------------------------------------------------------------------
    def _take(self, key: str, payload: bytes, received_ns: int) -> None:
        with self.lock:
            if self.log_file is None:
                return
            # gaps count while recording only: what a recording lacks
            # (a stream's start-up while idle was counted against the trial)
            self.gaps.see(key, payload)
            try:
                self.log_file.write(key, payload, received_ns)
            except ValueError as exc:
                raise InputRejected(RejectKind.INVALID, str(exc)) from None
            try:
                for kind, detail, stamp in self.auto_events.events(key, payload):
                    self.log_file.event(kind, detail, stamp)
            except Exception as exc:  # noqa: BLE001 - recorded as it came; only the event mark is lost
                self.counters.reject("events", RejectKind.INVALID, f"{key}: no event from it: {exc!r}")

    def _flush(self) -> None:
        with self.lock:
            if self.log_file is not None:
                self.log_file.flush()

    # ----- queries ---------------------------------------------------------------------
    def on_start(self, req: RecordStart) -> RecordStatus:
        with self.lock:
            if self.log_file is not None:
                raise RequestRejected(f"already recording {self.log_file.name}; stop it first")
            self._start(req)
        return self._status()

    def on_stop(self) -> RecordStatus:
        with self.lock:
            if self.log_file is None:
                raise RequestRejected("not recording")
            self.log_file.close()
            files = [str(p) for p in self.log_file.files]
            messages, name = self.log_file.messages, self.log_file.name
            self.log_file = None
        self.log.info("recording stopped: %s", ", ".join(files))
        return RecordStatus(recording=False, name=name, files=files, messages=messages,
                            dropped=self.gaps.recording)

    def on_mark(self, mark: Mark) -> RecordStatus:
        with self.lock:
            if self.log_file is None:
                raise RequestRejected("not recording: the event would be lost")
            self.log_file.event(mark.kind, mark.detail)
        return self._status()

    def values(self) -> dict:
        return {"received": self.counters.snapshot()["received"].get("bus", 0), "dropped": self.gaps.total,
                "messages": self.log_file.messages if self.log_file else 0}

    def teardown(self) -> None:
        with self.lock:
            if self.log_file is not None:
                self.log_file.close()
                self.log_file = None
