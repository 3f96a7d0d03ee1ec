"""One way to listen. Every Zenoh subscriber and queryable of the stack is
declared here, and every sample or query that arrives passes the same gate:
its size bound (the key's ``max_bytes``), its parse, its handler, and a
count of what was accepted and what was dropped and why.

Zenoh delivers into a channel (in Rust): a FIFO, which keeps every sample
and, when full, makes Zenoh's receive path wait; or a ring, which keeps the
newest and drops the oldest, so a slow reader never pushes back on a
publisher. A thread of ours drains it (or the caller does, from a mailbox),
so no Python code and no Zenoh call ever runs inside a Zenoh callback, and a
slow handler backs up only its own input.

    inputs.subscribe(keys.wrench, handler)           # each sample parsed, on a thread
    inputs.tap("wander/r1/**", label, handler)       # raw (key, payload), for wildcards
    inputs.serve(keys.params_set, handler)           # queries answered on a thread
    box = inputs.mailbox(keys.odom)                  # the caller takes what came
    inputs.liveliness(expr, handler)                 # tokens appearing and going

A channel of the contract (wander.bus.contract) brings its message models, its
size bound and its label (the Keys attribute's name); a foreign key (a ROS 2
topic) names its decoder.

A service gets one (``Service.inputs``) whose threads take the process down
if they ever die; a console, a bench or a test makes its own around a session
and closes it (``with Inputs(session, keys) as inputs:``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Callable, TypeVar

import zenoh
from pydantic import ValidationError

from wander.bus.errors import ErrorCode, InputRejected, RejectKind, RequestRejected
from wander.bus.contract import Keys, label_of
from wander.bus.messages import Message, Rejection

JOIN_TIMEOUT_S = 1.0
# Exit code of a process whose thread died: it must not live on saying it works.
THREAD_DIED_EXIT = 70
# Samples queued per input. The bound in bytes is this times the key's
# max_bytes (4 KiB for a control key: 1 MiB queued at the most); 256 samples
# are a quarter of a second of the 1 kHz wrench.
INPUT_CAPACITY = 256
QUERY_CAPACITY = 64

R = TypeVar("R", bound=Message)
# A decoder for a foreign encoding (ROS 2 CDR): (payload, attachment) -> the
# value its handler takes; any exception means an invalid sample.
Decoder = Callable[[bytes, bytes | None], object]


@dataclass(frozen=True)
class Fifo:
    """Every sample, in order; a full queue makes Zenoh's receive path wait
    (and, through BLOCK congestion control, the publisher)."""
    capacity: int = INPUT_CAPACITY


@dataclass(frozen=True)
class Latest:
    """The newest ``capacity`` samples; older ones are dropped when full.
    Drained in batches every ``poll_s``: waking once per sample (thousands a
    second with the stack running) would cost more than the samples."""
    capacity: int
    poll_s: float


Queue = Fifo | Latest
EVERY_SAMPLE = Fifo()  # the default queue: every sample, INPUT_CAPACITY of them


class Counters:
    """Per input label: received, accepted, dropped (invalid, stale), and the
    outputs' published; the last rejection's reason, for Diagnostics."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.received: dict[str, int] = defaultdict(int)
        self.dropped_invalid: dict[str, int] = defaultdict(int)
        self.dropped_stale: dict[str, int] = defaultdict(int)
        self.published: dict[str, int] = defaultdict(int)
        self.accepted: dict[str, int] = defaultdict(int)
        self.last_rejection = ""

    def add(self, table: str, label: str, settled: bool = False) -> None:
        """``settled``: also count the sample as received, under the same lock,
        so a snapshot never sees a sample received but not yet settled."""
        with self._lock:
            getattr(self, table)[label] += 1
            if settled:
                self.received[label] += 1

    def reject(self, label: str, kind: RejectKind, reason: str, settled: bool = False) -> None:
        table = "dropped_stale" if kind is RejectKind.STALE else "dropped_invalid"
        with self._lock:
            getattr(self, table)[label] += 1
            if settled:
                self.received[label] += 1
            self.last_rejection = f"{label}: {reason}"[:300]

    def snapshot(self) -> dict:
        with self._lock:
            return dict(
                received=dict(self.received),
                dropped_invalid=dict(self.dropped_invalid),
                dropped_stale=dict(self.dropped_stale),
                published=dict(self.published),
                accepted=dict(self.accepted),
                last_rejection=self.last_rejection,
            )


def first_error(exc: ValidationError) -> tuple[str | None, str]:
    """(the dotted field, "field: message") of a validation error's first problem."""
    first = exc.errors()[0]
    where = ".".join(str(p) for p in first["loc"]) or None
    return where, f"{where}: {first['msg']}" if where else first["msg"]


def guarded_thread(target: Callable[[], None], name: str, log: logging.Logger) -> threading.Thread:
    """A daemon thread whose death takes the process down: a process whose
    input or loop has stopped must not live on saying it works."""
    def guarded() -> None:
        try:
            target()
        except BaseException:  # any escape means the process no longer works
            log.critical("thread %s died; the process exits (code %d) so that it is seen and "
                         "restarted, and the others' watchdogs act", name, THREAD_DIED_EXIT, exc_info=True)
            logging.shutdown()
            os._exit(THREAD_DIED_EXIT)

    t = threading.Thread(target=guarded, name=name, daemon=True)
    t.start()
    return t


def _parser(model: type[Message] | Decoder | None) -> Callable:
    """sample -> the value a handler takes (raises ValidationError or InputRejected)."""
    if model is None:
        return lambda sample: sample.payload.to_bytes()
    if isinstance(model, type):
        return lambda sample: model.from_bytes(sample.payload.to_bytes())

    def decode(sample):
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        try:
            return model(sample.payload.to_bytes(), attachment)
        except InputRejected:
            raise
        except Exception as exc:  # noqa: BLE001 - a foreign encoding: any decoding failure is an invalid sample
            raise InputRejected(RejectKind.INVALID, f"cannot decode: {exc!r}") from None
    return decode


class _Gate:
    """The one path a sample takes: size bound, parse, handler, count. A
    handler's InputRejected, a validation error and a handler's bug are each
    counted and the sample dropped; nothing escapes to the draining thread."""

    def __init__(self, inputs: "Inputs", label: str, parse: Callable, handler: Callable, limit: int | None):
        """``limit``: the payload bound of every sample, or None for each
        key's own (a wildcard's samples come on many keys)."""
        self.inputs, self.label, self.parse, self.handler, self.limit = inputs, label, parse, handler, limit

    def __call__(self, sample) -> None:
        counters, label = self.inputs.counters, self.label
        received_ns = time.time_ns()  # as it left the channel, before the parse
        limit = self.limit if self.limit is not None else self.inputs._bound(str(sample.key_expr))
        if len(sample.payload) > limit:  # not even copied
            counters.reject(label, RejectKind.INVALID,
                            f"{sample.key_expr}: payload of {len(sample.payload)} bytes > {limit}", settled=True)
            return
        try:
            self.handler(sample, self.parse(sample), received_ns)
            counters.add("accepted", label, settled=True)
        except ValidationError as exc:
            counters.reject(label, RejectKind.INVALID, first_error(exc)[1], settled=True)
        except InputRejected as exc:
            counters.reject(label, exc.kind, exc.reason, settled=True)
        except Exception as exc:  # a bug must not kill the input thread: counted and logged
            counters.reject(label, RejectKind.INVALID, f"handler error: {exc!r}", settled=True)
            self.inputs.log.exception("handler for %s failed", label)


class Mailbox:
    """Samples that came on one key, parsed and counted, for a caller that
    takes them in its own loop (``take``) rather than on a thread."""

    def __init__(self, inputs: "Inputs", channel, label: str, model: type[Message], limit: int | None):
        self._channel = channel
        self._taken: list = []
        self._gate = _Gate(inputs, label, _parser(model), lambda _sample, msg, _ns: self._taken.append(msg), limit)

    def take(self) -> list:
        """What came since the last call, oldest first (parsed messages;
        invalid ones were counted and dropped)."""
        _pass_ready(self._channel, self._gate)
        out, self._taken = self._taken, []
        return out


def _pass_ready(channel, gate: Callable) -> bool:
    """Every sample already queued through the gate, without waiting; False
    once the channel is closed (its subscriber undeclared)."""
    while True:
        sample = None  # not kept alive while waiting: it may be a large payload
        try:
            sample = channel.try_recv()
        except Exception:  # noqa: BLE001 - the channel closed: the subscriber was undeclared
            return False
        if sample is None:
            return True
        gate(sample)


class Inputs:
    """A session's inputs: declared, drained, bounded and counted here, and
    undeclared together (``close``)."""

    def __init__(self, session: zenoh.Session, keys: Keys, counters: Counters | None = None,
                 log: logging.Logger | None = None, name: str = "inputs",
                 spawn: Callable[[Callable[[], None], str], None] | None = None):
        self.session, self.keys = session, keys
        self.counters = counters or Counters()
        self.log = log or logging.getLogger(f"wander.{name}")
        self.name = name
        self.stop = threading.Event()
        self._spawn = spawn
        self._entities: list = []
        self._threads: list[threading.Thread] = []
        self._bounds: dict[str, int] = {}

    def __enter__(self) -> "Inputs":
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    # ----- where samples go --------------------------------------------------------------
    def _thread(self, target: Callable[[], None], label: str) -> None:
        if self._spawn is not None:
            self._spawn(target, label)
        else:
            self._threads.append(guarded_thread(target, f"{self.name}-{label}", self.log))

    def _bound(self, key: str) -> int:
        limit = self._bounds.get(key)
        if limit is None:
            limit = self._bounds[key] = self.keys.max_bytes(key)
        return limit

    def _declare(self, key: str, queue: Queue):
        handler = (zenoh.handlers.FifoChannel(queue.capacity) if isinstance(queue, Fifo)
                   else zenoh.handlers.RingChannel(queue.capacity))
        sub = self.session.declare_subscriber(key, handler)
        self._entities.append(sub)
        return sub.handler

    def _drain(self, channel, gate: Callable, queue: Queue, label: str) -> None:
        if isinstance(queue, Fifo):
            def drain() -> None:
                while True:
                    sample = None  # not kept alive while waiting: it may be a large payload
                    try:
                        sample = channel.recv()
                    except Exception:  # noqa: BLE001 - the channel closed: the subscriber was undeclared
                        return
                    gate(sample)
        else:
            def drain() -> None:
                while not self.stop.wait(queue.poll_s) and _pass_ready(channel, gate):
                    pass
        self._thread(drain, label)

    # ----- declaring -----------------------------------------------------------------------
    def _fixed_limit(self, key: str) -> int | None:
        """The payload bound of every sample on ``key``; None for a wildcard,
        whose samples are each bounded by their own key's."""
        return None if any(c in key for c in "*$") else self._bound(key)

    def _contract(self, key: str, label: str | None, model, what: str = "model"):
        """(label, model, spec) of an input: the channel's own label and model
        unless given; a model given for a channel of the contract must be the
        one it declares."""
        spec = self.keys.spec(key)
        declared = None if spec is None else (spec.request if what == "request" else spec.model)
        if spec is not None and model is not None and model is not declared:
            raise ValueError(f"{key} carries {getattr(declared, '__name__', declared)}, not {model}")
        if spec is None and model is None and what == "model":
            raise ValueError(f"{key} is not a channel of the contract: give its model or decoder")
        return label or label_of(key, spec), model or declared, spec

    def subscribe(self, key: str, handler: Callable[..., None], *, model: type[Message] | Decoder | None = None,
                  label: str | None = None, queue: Queue = EVERY_SAMPLE, with_receipt: bool = False) -> None:
        """Parse every sample on ``key`` as its channel's message (or
        ``model``: a Decoder for a foreign encoding) and pass it to
        ``handler`` on a thread of its own, counted under the channel's
        label. ``with_receipt``: the handler also gets the wall time at which
        the sample left the channel, before it was parsed."""
        label, model, _spec = self._contract(key, label, model)
        if with_receipt:
            def handle(_sample, msg, received_ns):
                handler(msg, received_ns / 1e9)
        else:
            def handle(_sample, msg, _received_ns):
                handler(msg)
        gate = _Gate(self, label, _parser(model), handle, self._fixed_limit(key))
        self._drain(self._declare(key, queue), gate, queue, label)

    def tap(self, key_expr: str, label: str, handler: Callable[[str, bytes, int], None],
            queue: Queue = EVERY_SAMPLE) -> None:
        """Every sample on ``key_expr`` (a wildcard) unparsed: ``handler(key,
        payload, received_ns)``, each key bounded by its own ``max_bytes``."""
        def handle(sample, payload, received_ns):
            handler(str(sample.key_expr), payload, received_ns)
        self._drain(self._declare(key_expr, queue), _Gate(self, label, _parser(None), handle, None), queue, label)

    def mailbox(self, key: str, *, model: type[Message] | None = None, label: str | None = None,
                queue: Queue = EVERY_SAMPLE) -> Mailbox:
        """Samples on ``key`` parsed as its channel's message and kept for ``take()``."""
        label, model, _spec = self._contract(key, label, model)
        return Mailbox(self, self._declare(key, queue), label, model, self._fixed_limit(key))

    def liveliness(self, key_expr: str, handler: Callable[[str, bool], None], history: bool = True,
                   label: str = "liveliness") -> None:
        """``handler(key, alive)`` for each token on ``key_expr`` that appears
        (alive) or goes; with ``history``, the tokens already there first."""
        sub = self.session.liveliness().declare_subscriber(key_expr, zenoh.handlers.FifoChannel(QUERY_CAPACITY),
                                                           history=history)
        self._entities.append(sub)

        def handle(sample, _payload, _received_ns):
            handler(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
        gate = _Gate(self, label, lambda sample: None, handle, 1 << 30)
        self._drain(sub.handler, gate, Fifo(), label)

    def serve(self, key: str, handler: Callable[..., Message], *, label: str | None = None) -> None:
        """Answer queries on exactly ``key``. Where the channel declares a
        request, the payload is parsed as it (an empty payload is the model's
        defaults, where it has them) and ``handler(request)`` gets it;
        without one, ``handler()`` takes nothing. The handler returns the
        reply (the channel's declared one) or raises RequestRejected; that and
        a validation error become an error reply (``Rejection``) with the
        reason and its code."""
        label, request, spec = self._contract(key, label, None, what="request")
        reply_model = None if spec is None else spec.model
        qbl = self.session.declare_queryable(key, zenoh.handlers.FifoChannel(QUERY_CAPACITY))
        self._entities.append(qbl)
        max_bytes, counters = self._bound(key), self.counters

        def parse(payload: bytes | None):
            if payload:
                return request.from_bytes(payload)
            try:
                return request()
            except ValidationError:
                raise RequestRejected(f"a {request.__name__} payload is required",
                                      code=ErrorCode.INVALID_REQUEST) from None

        def answer(query) -> None:
            counters.add("received", label)
            try:
                if str(query.key_expr) != key:
                    # The second check behind the router's exact-key
                    # allow-list: "estop/*" must not reach estop/release.
                    raise RequestRejected(f"answers only a query on exactly {key}, not on {query.key_expr}",
                                          code=ErrorCode.FORBIDDEN)
                if query.payload is not None and len(query.payload) > max_bytes:
                    raise RequestRejected(f"payload of {len(query.payload)} bytes > {max_bytes}",
                                          code=ErrorCode.INVALID_REQUEST)
                payload = query.payload.to_bytes() if query.payload is not None else None
                reply = handler(parse(payload)) if request is not None else handler()
                if reply_model is not None and not isinstance(reply, reply_model):
                    raise TypeError(f"{key} replies {reply_model.__name__}, not {type(reply).__name__}")
                query.reply(key, reply.to_bytes())
            except RequestRejected as exc:
                counters.reject(label, RejectKind.INVALID, exc.reason)
                query.reply_err(Rejection(reason=exc.reason, field=exc.field, code=exc.code).to_bytes())
            except ValidationError as exc:
                where, reason = first_error(exc)
                counters.reject(label, RejectKind.INVALID, reason)
                query.reply_err(Rejection(reason=f"invalid request: {reason}", field=where,
                                          code=ErrorCode.INVALID_REQUEST).to_bytes())
            except Exception as exc:  # a bug answers an internal error, and is logged
                self.log.exception("query handler for %s failed", label)
                query.reply_err(Rejection(reason=f"internal error: {exc!r}", code=ErrorCode.INTERNAL).to_bytes())
            finally:
                query.drop()

        self._drain(qbl.handler, answer, Fifo(QUERY_CAPACITY), label)

    # ----- closing -------------------------------------------------------------------------
    def close(self) -> None:
        """Undeclare every input (their channels close, their threads end) and join them."""
        self.stop.set()
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001 - closing: an entity already gone is fine
                pass
        self._entities.clear()
        for t in self._threads:
            t.join(JOIN_TIMEOUT_S)

