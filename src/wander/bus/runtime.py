"""The service runtime: a Zenoh session, a liveliness token, its inputs
(wander.bus.inputs: drained on the service's own threads, bounded, counted),
Diagnostics at ~1 Hz, timed loops, and a clean shutdown on SIGINT/SIGTERM.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import statistics
import threading
import time
from collections import defaultdict, deque
from typing import Callable

import zenoh

from wander.config import WanderConfig
from wander.config.section import REPLAY_ID_PREFIX, is_replay_id
from wander.ready import announce
from wander.bus.inputs import Counters, Inputs, Queue, guarded_thread
from wander.bus.contract import Keys, label_of
from wander.bus.messages import Diagnostics, LoopTiming, Message, ServiceValues
from wander.bus.session import QOS, open_session

JOIN_TIMEOUT_S = 1.0
# A periodic loop failing on every call for this long takes the process down.
LOOP_FAILING_S = 2.0



# glibc's malloc: allocations from this size up are mapped and unmapped one by
# one. Without a fixed threshold glibc raises it after each large free, and a
# burst of big payloads (Zenoh defragments each in a buffer of its size) would
# stay in the heap for good.
MMAP_THRESHOLD_BYTES = 256 << 10
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def _libc():
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:
        return None  # not glibc: its own policy applies


def return_large_buffers_to_the_system() -> None:
    """Before any thread starts: large buffers go back to the system when freed."""
    libc = _libc()
    if libc is not None and hasattr(libc, "mallopt"):
        libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        libc.mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD_BYTES)


def trim_free_memory() -> None:
    """Hand the free pages of every malloc arena back to the system. Zenoh's
    threads reassemble a large message from many 64 KiB batches, each below
    the mmap threshold; freed, they would stay in those threads' arenas."""
    libc = _libc()
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


# A warning repeated within this window is counted, not printed; the count
# is said with the next one after it (a flood of wrench_timeout lines hid a
# session's progress).
REPEAT_WINDOW_S = 1.0


class RepeatSummary(logging.Filter):
    """Print a warning once per REPEAT_WINDOW_S per (logger, message
    template); the next one printed says how many were held back."""

    def __init__(self) -> None:
        super().__init__()
        self._last: dict[tuple[str, str], float] = {}
        self._held: dict[tuple[str, str], int] = defaultdict(int)
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or record.levelno >= logging.CRITICAL:
            return True
        key = (record.name, str(record.msg))
        now = record.created
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < REPEAT_WINDOW_S:
                self._held[key] += 1
                return False
            self._last[key] = now
            held = self._held.pop(key, 0)
        if held:
            record.msg = f"{record.msg} (and {held} more like it in the last {now - last:.0f} s)"
        return True


def setup_logging(level: str) -> None:
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        format="%(asctime)s.%(msecs)03d %(levelname)-7s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, RepeatSummary) for f in handler.filters):
            handler.addFilter(RepeatSummary())


def _as_dict(values: ServiceValues | dict) -> dict:
    return values.model_dump() if isinstance(values, ServiceValues) else values


class Timing:
    """Rolling loop period and work duration, for Diagnostics."""

    def __init__(self, window: int = 2000) -> None:
        self.periods: deque[float] = deque(maxlen=window)
        self.work: deque[float] = deque(maxlen=window)
        self._last_start: float | None = None

    def record(self, start: float, end: float) -> None:
        if self._last_start is not None:
            self.periods.append(start - self._last_start)
        self._last_start = start
        self.work.append(end - start)

    def summary(self) -> LoopTiming:
        periods, work = list(self.periods), list(self.work)
        if not work:
            return LoopTiming()
        return LoopTiming(
            period_ms_mean=1e3 * statistics.fmean(periods) if periods else 0.0,
            period_ms_max=1e3 * max(periods) if periods else 0.0,
            work_us_median=1e6 * statistics.median(work),
            work_us_max=1e6 * max(work),
        )


class Publisher:
    """A publisher on one channel. On a key of the contract its QoS is the
    channel's unless given, and it sends only the channel's declared message
    (a wrong one is a bug, raised at the first put, before it reaches the
    bus); a foreign key (a driver's wire format) takes its QoS explicitly."""

    def __init__(self, service: "Service", key: str, label: str | None = None, qos: dict | None = None):
        spec = service.keys.spec(key)
        if qos is None:
            if spec is None:
                raise ValueError(f"{key} is not a channel of the contract: give its QoS")
            qos = QOS[spec.qos]
        self._pub = service.session.declare_publisher(key, **qos)
        self._counters = service.counters
        self._label = label or label_of(key, spec)
        self._model = None if spec is None else spec.model
        self._checked: type | None = None
        self.key = key

    def put(self, msg: Message) -> None:
        if type(msg) is not self._checked:  # once per type: this runs at 1 kHz
            if self._model is not None and not isinstance(msg, self._model):
                raise TypeError(f"{self.key} carries {self._model.__name__}, not {type(msg).__name__}")
            self._checked = type(msg)
        self._pub.put(msg.to_bytes())
        self._counters.add("published", self._label)

    def put_bytes(self, payload: bytes, attachment: bytes | None = None) -> None:
        """A payload in a foreign encoding (a driver's wire format)."""
        self._pub.put(payload, attachment=attachment)
        self._counters.add("published", self._label)

    @property
    def has_subscribers(self) -> bool:
        return bool(self._pub.matching_status.matching)

    def undeclare(self) -> None:
        self._pub.undeclare()


ROUTER_BELOW_LOOP = 1  # the router's SCHED_FIFO priority: this much below the control loop's


class Service:
    """Base of every node. Subclasses implement ``setup()`` (declare inputs,
    outputs and loops) and may override ``teardown()`` and ``values()``."""

    name = "service"
    control_loop = False  # on the wrench -> command -> base path (cpu_wakeup_latency_us)
    # The router: the lab's e-stop and every console's query pass through it. With a
    # realtime_priority, it runs under SCHED_FIFO just below the control loop.
    routes_traffic = False
    # Zenoh's runtime for this process (the ZENOH_RUNTIME variable, unless it is
    # set already); None keeps Zenoh's defaults.
    zenoh_runtime: str | None = None

    def __init__(self, cfg: WanderConfig):
        self.cfg = cfg
        self.keys = Keys(cfg.robot_id)
        self.log = logging.getLogger(f"wander.{self.name}")
        self.counters = Counters()
        self.timings: dict[str, Timing] = {}
        self.stop = threading.Event()
        self.session: zenoh.Session | None = None
        self.inputs: Inputs | None = None
        self._threads: list[threading.Thread] = []
        self._entities: list = []
        self._started = time.monotonic()
        self._diag_seq = 0
        self._set_up = False  # teardown() only undoes a setup() that finished

    # ----- declaring ----------------------------------------------------------
    def publisher(self, key: str, label: str | None = None, qos: dict | None = None) -> Publisher:
        """Its label: the channel's (the Keys attribute's name) unless given."""
        pub = Publisher(self, key, label, qos)
        self._entities.append(pub)
        return pub

    def token(self, key: str) -> None:
        """A liveliness token on ``key``, held while the service runs."""
        self._entities.append(self.session.liveliness().declare_token(key))

    def timing(self, label: str) -> Timing:
        return self.timings.setdefault(label, Timing())

    def thread(self, target: Callable[[], None], name: str) -> None:
        """Run ``target`` on a thread of this service; if it ever raises, the process exits."""
        self._threads.append(guarded_thread(target, f"{self.name}-{name}", self.log))

    def subscribe(self, key: str, handler: Callable[..., None], **how) -> None:
        """See Inputs.subscribe."""
        self.inputs.subscribe(key, handler, **how)

    def tap(self, key_expr: str, label: str, handler: Callable[[str, bytes, int], None], queue: Queue) -> None:
        """See Inputs.tap."""
        self.inputs.tap(key_expr, label, handler, queue)

    def serve(self, key: str, handler: Callable[..., Message], **how) -> None:
        """See Inputs.serve."""
        self.inputs.serve(key, handler, **how)

    def every(self, period_s: float, fn: Callable[[], None], label: str) -> None:
        """Call ``fn`` every ``period_s`` on absolute deadlines (no drift). A
        loop that falls far behind skips ahead instead of bursting. A failing
        call is logged once with its traceback, then counted once a second; a
        loop that has failed on every call for LOOP_FAILING_S dies, and with
        it the process."""
        timing = self.timing(label)

        def loop() -> None:
            next_t = time.monotonic()
            failing_since: float | None = None
            failures, last_report = 0, 0.0
            while not self.stop.is_set():
                start = time.monotonic()
                try:
                    fn()
                    failing_since = None
                except Exception:
                    failures += 1
                    if failing_since is None:
                        failing_since = start
                        self.log.exception("loop %s failed", label)
                    elif start - failing_since > LOOP_FAILING_S:
                        raise
                    elif start - last_report >= 1.0:
                        last_report = start
                        self.log.error("loop %s failed %d times so far", label, failures)
                end = time.monotonic()
                timing.record(start, end)
                next_t += period_s
                if end - next_t > 5 * period_s:
                    next_t = end
                delay = next_t - time.monotonic()
                if delay > 0:
                    self.stop.wait(delay)

        self.thread(loop, label)

    # ----- lifecycle -----------------------------------------------------------
    def setup(self) -> None:
        raise NotImplementedError

    def teardown(self) -> None:
        """Called after the inputs stop, before the session closes, if setup() finished."""

    def ready_facts(self) -> dict:
        """What this service bound (ports the system chose), told to whoever
        started it once the service is alive (``wander.ready``)."""
        return {}

    def values(self) -> ServiceValues | dict:
        """Service-specific figures for Diagnostics (a ServiceValues model
        where others read them)."""
        return {}

    def diagnostics(self) -> Diagnostics:
        self._diag_seq += 1
        return Diagnostics(
            stamp=time.time(),
            seq=self._diag_seq,
            service=self.name,
            uptime_s=time.monotonic() - self._started,
            loops={k: t.summary() for k, t in list(self.timings.items())},
            values=_as_dict(self.values()),
            **self.counters.snapshot(),
        )

    def _open_session(self) -> bool:
        """Open the session. A client (the lab side) waits for its router,
        retrying, since Zenoh clients give up at once; False if stopped first."""
        if self.zenoh_runtime:
            os.environ.setdefault("ZENOH_RUNTIME", self.zenoh_runtime)  # read once, at the first session
        warned = False
        while True:
            try:
                self.session = open_session(self.cfg.zenoh, self.keys)
                self.inputs = Inputs(self.session, self.keys, self.counters, self.log, self.name, spawn=self.thread)
                return True
            except zenoh.ZError as exc:
                if self.cfg.zenoh.mode != "client":
                    raise
                if not warned:
                    self.log.warning("cannot reach the router (%s); retrying every second", exc)
                    warned = True
                if self.stop.wait(1.0):
                    return False

    def start(self) -> None:
        if not self._open_session():
            return
        diag = self.publisher(self.keys.diagnostics(self.name))
        self.setup()
        self._set_up = True

        def diagnose() -> None:
            diag.put(self.diagnostics())
            trim_free_memory()  # off every hot path, once a period

        self.every(self.cfg.diagnostics_period_s, diagnose, "diagnostics")
        # Declared last: "alive" means every input, output and queryable is in place.
        self.token(self.keys.alive(self.name))
        announce({"service": self.name, "pid": os.getpid(), **self.ready_facts()})
        self.log.info("%s up: robot %s, zenoh %s", self.name, self.cfg.robot_id, self._where())

    def _where(self) -> str:
        z = self.cfg.zenoh
        parts = [z.mode]
        if z.connect:
            parts.append("connect " + ",".join(z.connect))
        if z.listen:
            parts.append("listen " + ",".join(z.listen))
        return ", ".join(parts)

    def shutdown(self) -> None:
        self.stop.set()
        # Inputs (and the liveliness token) first, outputs once every thread has
        # finished: a sample being handled as the stop comes still publishes its
        # result into a declared publisher.
        outputs = [e for e in self._entities if isinstance(e, (Publisher, zenoh.Publisher))]
        tokens = [e for e in self._entities if not isinstance(e, (Publisher, zenoh.Publisher))]
        self._undeclare(tokens)
        if self.inputs is not None:
            self.inputs.close()
        for t in self._threads:
            t.join(JOIN_TIMEOUT_S)
        self._undeclare(outputs)
        try:
            if self._set_up:
                self.teardown()
        finally:
            if self.session is not None:
                self.session.close()
        self.log.info("%s stopped", self.name)

    @staticmethod
    def _undeclare(entities: list) -> None:
        for ent in reversed(entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001 - closing: an entity already gone is fine
                pass

    def _set_priority(self) -> None:
        """Before any thread starts, so that every thread (Zenoh's included) inherits it.

        The router too, one priority below the loop: normally scheduled, it
        was starved on a busy computer (the test's robot beside a second
        running stack on 2 cores, a recording streaming to the lab) until no console's query and
        no lab e-stop got through it for 40 s, while the loop ran on. Below
        the loop, the loop still preempts it; with the loop at priority 1
        there is no room below, and the router stays normally scheduled."""
        prio = self.cfg.realtime_priority
        if prio is None or not (self.control_loop or self.routes_traffic):
            return
        if not self.control_loop:
            prio -= ROUTER_BELOW_LOOP
            if prio < 1:
                self.log.warning("realtime_priority %d leaves no SCHED_FIFO priority below the loop; the router "
                                 "runs normally scheduled", self.cfg.realtime_priority)
                return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            self.log.info("running under SCHED_FIFO priority %d", prio)
        except (PermissionError, OSError) as exc:
            self.log.warning("cannot run under SCHED_FIFO priority %d (%s); normal scheduling", prio, exc)

    def _hold_wakeup_latency(self) -> None:
        """The Linux PM QoS request holds while the file stays open: until this process exits."""
        us = self.cfg.cpu_wakeup_latency_us
        if us is None or not self.control_loop:
            return
        try:
            fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
            os.write(fd, us.to_bytes(4, "little", signed=True))
            self._pm_qos_fd = fd
            self.log.info("idle cores held to a %d us wake-up latency", us)
        except OSError as exc:
            self.log.warning("cannot hold the CPU wake-up latency at %d us (%s); default idle states", us, exc)

    def run(self) -> int:
        """Start, wait for SIGINT/SIGTERM, shut down. Returns the exit code."""
        if self.control_loop and is_replay_id(self.cfg.robot_id):
            # A replay publishes under such an id: a controller or a base there would act on it.
            self.log.error("%s refuses to start under robot id %r: ids starting with %r are replays' (wander "
                           "replay); give this robot another id", self.name, self.cfg.robot_id, REPLAY_ID_PREFIX)
            return 2
        return_large_buffers_to_the_system()
        self._set_priority()
        self._hold_wakeup_latency()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop.set())
        try:
            self.start()
        except Exception as exc:
            # Stop what setup() had started first: Zenoh threads still running
            # at interpreter exit abort the process ("FATAL: exception not
            # rethrown", exit 134) instead of reporting the error.
            self.log.error("%s cannot start: %s", self.name, exc, exc_info=True)
            self.shutdown()
            return 1
        if self.session is None:
            return 0
        try:
            while not self.stop.wait(0.2):
                pass
        finally:
            self.shutdown()
        return 0
