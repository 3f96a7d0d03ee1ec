"""The browser console: ``wander run console``.

A service like the others on the bus (an operator identity, or a viewer's
with a read-only page), and an HTTP server (aiohttp) on a thread of its own
that serves the page and one WebSocket per page. What a page asks is done
with the terminal consoles' own functions (the confirmed e-stop of
``consoles.robot``, the tuning console's requests, the protocol runner), on
worker threads, never on the bus's input threads.

The bus never waits for a page: the 1 kHz wrench, the odometry and the
commands arrive in Zenoh ring channels (the oldest sample goes when the
console falls behind, as in the recorder), are reduced to one plot point per
frame (``console.frame_hz``), and each page has a short queue of frames of
its own that loses its oldest frame, counted, when the page reads slower.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import secrets
import tempfile
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from aiohttp import WSMsgType, web

from wander.bus.errors import RejectKind, RequestRejected
from wander.bus.messages import (
    AdmittanceParams,
    BaseState,
    Odometry,
    SafetyState,
    SessionState,
    SurrogateGrid,
    VelocityCommand,
    Wrench,
)
from wander.bus.inputs import Latest
from wander.bus.runtime import Service
from wander.bus.session import Unreachable, request
from wander.consoles.robot import engage_estop, read_latches, release_estop
from wander.consoles.tuning import TuningConsole
from wander.consoles.web import core
from wander.consoles.web.limits import (FLOOD_HOLD_S, PAGE_RATE_HZ, Coalesced, TokenBucket, allowed_hosts,
                                        host_allowed)
from wander.consoles.web.protocol_run import ProtocolRun

STATIC = Path(__file__).parent / "static"
# Samples a ring channel holds: half a second of the 1 kHz wrench, fifty
# times what arrives between two polls.
RING = 512
DRAIN_S = 0.01
SOURCE = "web console"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
ANSWER_TIMEOUT_S = 20.0
# The controller's safety state is published at 1 Hz and asked once a second:
# this long with neither, the page shows it unknown.
SAFETY_STALE_S = 3.0
# A page's requests running at once; past it, refused (a stuck button, a
# script), the e-stop always taken.
MAX_IN_FLIGHT = 4
# Across every page: the workers are three; more waiting is a queue.
MAX_IN_FLIGHT_ALL = 12
ESTOP_OPS = ("estop", "pause")
# The operator token, once shown in the URL, lives here (HttpOnly: no script reads it).
TOKEN_COOKIE = "wander_token"


def _protect(headers) -> None:
    """No other site may frame a page of the console or guess its types."""
    headers["X-Frame-Options"] = "DENY"
    headers["Content-Security-Policy"] = "frame-ancestors 'none'"
    headers["X-Content-Type-Options"] = "nosniff"
    headers["Referrer-Policy"] = "no-referrer"


class PageOut:
    """What goes to one page: replies and state (never dropped; state is
    whole, so only the newest matters) and a bounded queue of plot frames."""

    def __init__(self, frames: int):
        self.control: deque[str] = deque()
        self.frames: deque[str] = deque(maxlen=frames)
        self.dropped = 0
        self.in_flight = 0  # requests of this page still running
        self.over_rate = 0  # requests beyond the page's rate, not done
        self.over_rate_said = -1e9
        self.flooding_until = -1e9  # time.monotonic(): past its rate until then
        self.ready = asyncio.Event()

    def frame(self, text: str) -> None:
        if len(self.frames) == self.frames.maxlen:
            self.dropped += 1
        self.frames.append(text)
        self.ready.set()

    def say(self, text: str) -> None:
        self.control.append(text)
        self.ready.set()


class ConsoleNode(Service):
    name = "console"
    # As the recorder: one Zenoh receive thread is plenty for the telemetry it reads.
    zenoh_runtime = "(rx: (worker_threads: 1))"

    def setup(self) -> None:
        cc = self.cfg.console
        self.token_value = cc.token or secrets.token_urlsafe(12)
        self.lock = threading.Lock()
        self.decimator = core.PlotDecimator(history=int(cc.window_s * cc.frame_hz))
        self.safety: SafetyState | None = None
        self.safety_heard = 0.0
        self.base: BaseState | None = None
        self.params: AdmittanceParams | None = None
        self.session_state: SessionState | None = None
        self.estop_outcome: dict | None = None  # the last engage / release, as confirmed
        self.surrogate_k = -1  # the comparison the picture shows
        self.surrogate_session: str | None = None  # and its session
        self.surrogate_png: bytes | None = None
        self.surrogate_best: list[float] | None = None  # the picture's star: the optimizer's best when it was drawn
        self.state_version = 0
        self.frames_sent = self.frames_dropped = 0
        self.in_flight = 0  # requests of every page on the workers (the event loop's alone)
        self.pages: set[PageOut] = set()
        self.workers = ThreadPoolExecutor(max_workers=3, thread_name_prefix="console-work")
        # The e-stop never waits behind a tuning request, and many pages' e-stops
        # are one confirmed engage (Coalesced): no queue of them can build up.
        self.estop_worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-estop")
        self.estop_once = Coalesced(self.estop_worker.submit)
        self.allowed_hosts = allowed_hosts(cc)
        self._cookie = TOKEN_COOKIE  # named for the port once bound (_http_main)
        self.tuning = TuningConsole(self.session, self.keys, self.cfg, out=self.log.info)
        self.protocol = ProtocolRun(self.session, self.keys, self.cfg, self.stop, self._changed)
        self.picture_dir = Path(tempfile.mkdtemp(prefix="wander-console-"))
        k = self.keys
        # The plots' streams in rings polled every DRAIN_S: a thousand
        # wake-ups a second cost more than the samples; a frame is 40 ms anyway.
        plotted = Latest(RING, DRAIN_S)
        self.subscribe(k.wrench, self._on_wrench, queue=plotted)
        self.subscribe(k.odom, self._on_odom, queue=plotted)
        self.subscribe(k.cmd_vel, self._on_cmd, queue=plotted)
        self.subscribe(k.safety, self._on_safety)
        self.subscribe(k.params, lambda m: self._set("params", m))
        self.subscribe(k.session_state, self._on_session)
        self.every(cc.latch_poll_s, self._poll, "poll")
        self.http_ready = threading.Event()
        self.url: str | None = None
        self.thread(self._serve_http, "http")
        if not self.http_ready.wait(10.0) or self.url is None:
            raise RuntimeError(f"the console's HTTP server did not start on {cc.host}:{cc.port}")

    def ready_facts(self) -> dict:
        return {"port": self.http_port}

    # ----- the bus side (input threads) ----------------------------------------------------------------------
    def _on_wrench(self, w: Wrench) -> None:
        with self.lock:
            self.decimator.add_wrench(w)

    def _on_odom(self, o: Odometry) -> None:
        with self.lock:
            self.decimator.add_odom(o)

    def _on_cmd(self, c: VelocityCommand) -> None:
        with self.lock:
            self.decimator.add_cmd(c)

    def _on_safety(self, st: SafetyState) -> None:
        self.safety_heard = time.monotonic()
        self._set("safety", st)

    def _set(self, what: str, value) -> None:
        with self.lock:
            if getattr(self, what) != value:
                setattr(self, what, value)
                self.state_version += 1

    def _changed(self) -> None:
        with self.lock:
            self.state_version += 1

    def _on_session(self, st: SessionState) -> None:
        with self.lock:
            old = self.session_state
            if old is not None and old.session_id == st.session_id and st.seq < old.seq:
                return  # an older state, late
            self.session_state = st
            self.state_version += 1

    def _poll(self) -> None:
        """Both latches (the base bridge's is only asked), and the session and
        parameters for a console started after their last change; the
        surrogate picture once a comparison more is answered."""
        latches = read_latches(self.session, self.keys, timeout_s=0.3)
        if latches.controller is not None:
            self._on_safety(latches.controller)
        elif self.safety is not None and time.monotonic() - self.safety_heard > SAFETY_STALE_S:
            # The controller silent (published at 1 Hz, asked once a second):
            # the page must not go on showing its last "ok".
            self._set("safety", None)
        self._set("base", latches.base)
        for key, model, what in ((self.keys.session_status, SessionState, "session_state"),
                                 (self.keys.params_get, AdmittanceParams, "params")):
            if getattr(self, what) is None or what == "session_state" and self._poll_n % 5 == 0:
                try:
                    reply = request(self.session, key, None, model, timeout_s=1.0)
                except (Unreachable, RequestRejected):
                    continue
                if what == "session_state":
                    self._on_session(reply)
                else:
                    self._set(what, reply)
        self._poll_n += 1
        st = self.session_state
        shown = (self.surrogate_session, self.surrogate_k)
        if (st is not None and st.session_id and st.iteration >= 1 and shown != (st.session_id, st.iteration)
                and not self._drawing):
            self._drawing = True  # off the poll loop: the latches keep being read
            self.workers.submit(self._draw_surrogate, st.session_id, st.iteration)

    _poll_n = 0
    _drawing = False

    def _draw_surrogate(self, session_id: str, k: int) -> None:
        try:
            self._draw(session_id, k)
        except Exception:  # a picture that fails is said, the console goes on
            self.log.exception("the surrogate picture failed")
        finally:
            self._drawing = False

    def _draw(self, session_id: str, k: int) -> None:
        from wander.consoles.plots import surrogate_png

        try:
            grid = request(self.session, self.keys.session_surrogate, None, SurrogateGrid, timeout_s=15.0)
        except (Unreachable, RequestRejected) as exc:
            self.log.info("no surrogate picture yet: %s", getattr(exc, "reason", exc))
            self.surrogate_session, self.surrogate_k = session_id, k  # asked again after the next answer
            return
        path = surrogate_png(grid, self.picture_dir / "surrogate.png")
        with self.lock:
            self.surrogate_png = path.read_bytes()
            self.surrogate_session, self.surrogate_k, self.surrogate_best = grid.session_id, k, list(grid.best)
            self.state_version += 1

    # ----- what the page shows ------------------------------------------------------------------------------
    def state(self) -> dict:
        with self.lock:
            s, b = self.safety, self.base
            return {
                "safety": None if s is None else {"state": s.state, "reason": s.reason, "faults": s.faults,
                                                  "estop": s.estop_latched, "tared": s.tared},
                "latches": {"admittance": None if s is None else s.estop_latched,
                            "base_bridge": None if b is None else b.estop_latched},
                # a failed standstill check, with its figures and the hard stop (base_bridge.standstill)
                "standstill": None if b is None or not b.standstill_fault else {
                    "fault": b.standstill_fault, "detail": b.standstill_detail, "hard_stop": b.hard_stop,
                    "hard_stop_available": b.hard_stop_available},
                "release_check": "" if b is None else b.release_check,
                "params": core.params_view(self.params),
                "session": core.session_view(self.session_state),
                "estop_outcome": self.estop_outcome,
                # the picture of this session only, never the last subject's
                "surrogate_k": self.surrogate_k if self.surrogate_png is not None and self.session_state is not None
                and self.surrogate_session == self.session_state.session_id else None,
                "surrogate_best": None if self.surrogate_best is None else
                {"M": round(self.surrogate_best[0], 4), "D": round(self.surrogate_best[1], 4)},
                "protocol": self.protocol.view(),
            }

    def values(self) -> dict:
        with self.lock:
            pages = list(self.pages)
        return {"pages": len(pages), "frames_sent": self.frames_sent,
                "frames_dropped": self.frames_dropped + sum(p.dropped for p in pages),
                "estop_engages": self.estop_once.started, "estop_joined": self.estop_once.joined}

    # ----- the HTTP side (its own thread and event loop) ------------------------------------------------------
    def _serve_http(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._http_main())
        finally:
            loop.close()

    async def _http_main(self) -> None:
        cc = self.cfg.console
        app = web.Application(middlewares=[self._guard])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/surrogate.png", self._surrogate)
        app.router.add_static("/static/", STATIC, show_index=False)
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        site = web.TCPSite(runner, cc.host, cc.port)
        try:
            await site.start()
        except OSError as exc:
            self.log.error("the console cannot listen on %s:%d: %s", cc.host, cc.port, exc)
            self.http_ready.set()
            await runner.cleanup()
            return
        port = self.http_port = runner.addresses[0][1]
        # A browser sends a host's cookies to all its ports: one name per console.
        self._cookie = f"{TOKEN_COOKIE}_{port}"
        host = "localhost" if cc.host in LOOPBACK + ("0.0.0.0", "::") else cc.host
        self.url = f"http://{host}:{port}/"
        # A configured token is a secret of the configuration and never goes
        # into a log (wander up sets one and shows the operator's URL on its
        # own terminal); one made here is said here, or nobody could use it.
        shown = (f"{self.url}?token={self.token_value}" if cc.token is None
                 else "the URL with ?token=console.token; wander up prints it")
        self.log.warning("console page: %s (operator: %s)%s", self.url, shown,
                         "" if cc.role == core.OPERATOR else "; read-only: this console's identity is a viewer")
        self.http_ready.set()
        ticker = asyncio.ensure_future(self._tick())
        try:
            while not self.stop.is_set():
                await asyncio.sleep(0.1)
        finally:
            ticker.cancel()
            for page in list(self.pages):
                page.say(json.dumps({"t": "bye"}))
            await runner.cleanup()

    async def _tick(self) -> None:
        """A frame to every page at the page rate, and the state when it changed."""
        period = 1.0 / self.cfg.console.frame_hz
        sent_version = -1
        nxt = time.monotonic()
        while True:
            nxt += period
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))
            now = time.time()
            with self.lock:
                point = self.decimator.frame(now)
                version = self.state_version
            if not self.pages:
                sent_version = -1
                continue
            if version != sent_version:
                state = json.dumps({"t": "state", "state": self.state()})
                for page in self.pages:
                    page.say(state)
                sent_version = version
            text = json.dumps({"t": "frame", "now": round(now, 4), "p": point})
            for page in self.pages:
                page.frame(text)
            self.frames_sent += len(self.pages)

    @web.middleware
    async def _guard(self, req: web.Request, handler):
        """Every request: a Host this console answers to (a rebound DNS name
        is not one), and no page may frame it."""
        if not host_allowed(req.host, self.allowed_hosts):
            self.counters.reject("http", RejectKind.INVALID, "a request named a host this console does not serve")
            raise web.HTTPMisdirectedRequest(
                text=f"this console does not answer to host {req.host[:80]!r}; add it to console.allowed_hosts")
        try:
            resp = await handler(req)
        except web.HTTPException as exc:  # a redirect, a refusal, a 404: the same headers
            _protect(exc.headers)
            raise
        _protect(resp.headers)
        return resp

    def _token_ok(self, req: web.Request) -> bool:
        return any(bool(given) and hmac.compare_digest(given.encode(), self.token_value.encode())
                   for given in (req.cookies.get(self._cookie, ""), req.query.get("token", "")))

    async def _index(self, req: web.Request) -> web.StreamResponse:
        if "token" in req.query:
            # The token leaves the address bar (history, a shoulder, a shared
            # screenshot): a cookie only this origin's requests carry, then the
            # page again at its plain URL.
            resp = web.HTTPSeeOther("/")
            if self._token_ok(req):
                resp.set_cookie(self._cookie, req.query["token"], httponly=True, samesite="Strict", path="/")
            raise resp
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _surrogate(self, req: web.Request) -> web.Response:
        with self.lock:
            png = self.surrogate_png
        if png is None:
            raise web.HTTPNotFound(text="no comparison answered yet")
        return web.Response(body=png, content_type="image/png", headers={"Cache-Control": "no-store"})

    async def _ws(self, req: web.Request) -> web.WebSocketResponse:
        origin = req.headers.get("Origin")
        if origin is not None and origin.split("://", 1)[-1] != req.host:
            # Another site's page in the operator's browser must not reach the robot.
            raise web.HTTPForbidden(text=f"WebSocket from another origin ({origin}) refused")
        ws = web.WebSocketResponse(heartbeat=5.0, max_msg_size=65536)
        await ws.prepare(req)
        role = core.page_role(self.cfg.console.role, self._token_ok(req))
        page = PageOut(self.cfg.console.queue_frames)
        with self.lock:
            history = list(self.decimator.frames)
        page.say(json.dumps({"t": "hello", "role": role, "robot": self.cfg.robot_id,
                             "window_s": self.cfg.console.window_s, "frame_hz": self.cfg.console.frame_hz,
                             "series": core.SERIES, "history": history, "now": time.time(),
                             "state": self.state()}))
        with self.lock:
            self.pages.add(page)
        sender = asyncio.ensure_future(self._send(ws, page))
        bucket = TokenBucket()
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                self._take(role, msg.data, page, bucket.take(time.monotonic()))
        finally:
            with self.lock:
                self.pages.discard(page)
                self.frames_dropped += page.dropped
            sender.cancel()
        return ws

    async def _send(self, ws: web.WebSocketResponse, page: PageOut) -> None:
        try:
            while not ws.closed:
                await page.ready.wait()
                page.ready.clear()
                while page.control:
                    await ws.send_str(page.control.popleft())
                while page.frames and not page.control:
                    await ws.send_str(page.frames.popleft())
        except (ConnectionError, RuntimeError):
            pass

    def _take(self, role: str, raw: str, page: PageOut, within_rate: bool) -> None:
        """One message of a page, on the event loop: checked, rate-limited,
        then done on a worker. Never blocks; every refusal is one line,
        counted."""
        rid, op = None, None
        now = time.monotonic()
        if not within_rate:
            page.flooding_until = now + FLOOD_HOLD_S
        try:
            op, rid, body = core.parse_request(raw)
            core.check_op(role, op)
            if op in ESTOP_OPS:
                if now < page.flooding_until:
                    # While the page floods (past its rate, no hand presses 10
                    # a second, and FLOOD_HOLD_S after) an e-stop joins its last
                    # one: the robot is latched by it already, and a flood
                    # neither queues engages nor, read late, re-engages after a
                    # release. Counted, said once a second.
                    self.counters.add("accepted", "page", settled=True)
                    self._over_rate(page, op)
                    return
                # Never refused; while one engage is in progress, it is joined.
                fut, _ = self.estop_once.run(lambda: self._do(op, body))
                asyncio.ensure_future(self._reply(page, op, rid, asyncio.wrap_future(fut)))
                return
            if not within_rate:
                self.counters.reject("page", RejectKind.INVALID, f"{op}: beyond the page's rate")
                self._over_rate(page, op)
                return
            if page.in_flight >= MAX_IN_FLIGHT:
                raise core.Refused(f"{op}: {MAX_IN_FLIGHT} requests of this page are still running; wait")
            if self.in_flight >= MAX_IN_FLIGHT_ALL:
                raise core.Refused(f"{op}: the console is doing {MAX_IN_FLIGHT_ALL} requests of its pages; wait")
        except core.Refused as exc:
            if within_rate:
                self._refused(page, op, rid, str(exc))
            else:
                self.counters.reject("page", RejectKind.INVALID, str(exc))
                self._over_rate(page, op)
            return
        # Counted here, before the event loop moves on: a burst read in one go
        # must meet the limits above, not slip past them before a task runs.
        page.in_flight += 1
        self.in_flight += 1
        fut = asyncio.get_running_loop().run_in_executor(self.workers, self._do, op, body)
        asyncio.ensure_future(self._reply(page, op, rid, fut, counted=True))

    def _over_rate(self, page: PageOut, op: str) -> None:
        """A request beyond the page's rate: no reply each (a flood would
        double as a flood of replies), one notice a second with the count."""
        page.over_rate += 1
        now = time.monotonic()
        if now - page.over_rate_said >= 1.0:
            page.over_rate_said = now
            page.say(json.dumps({"t": "reply", "id": None, "op": op, "ok": False,
                                 "text": f"{page.over_rate} requests beyond {PAGE_RATE_HZ:g} a second from this page "
                                         "were not done (e-stops among them joined this page's last e-stop)"}))

    def _refused(self, page: PageOut, op, rid, text: str) -> None:
        self.counters.reject("page", RejectKind.INVALID, text)
        page.say(json.dumps({"t": "reply", "id": rid, "op": op, "ok": False, "text": text}))

    async def _reply(self, page: PageOut, op: str, rid, work, counted: bool = False) -> None:
        if not counted:
            page.in_flight += 1
            self.in_flight += 1
        try:
            text = await work
            reply = {"t": "reply", "id": rid, "op": op, "ok": True, "text": text}
        except core.Refused as exc:
            reply = {"t": "reply", "id": rid, "op": op, "ok": False, "text": str(exc)}
        except RequestRejected as exc:
            reply = {"t": "reply", "id": rid, "op": op, "ok": False, "text": exc.reason}
        except Unreachable as exc:
            reply = {"t": "reply", "id": rid, "op": op, "ok": False, "text": str(exc)}
        except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
            # a field of the wrong type that a parser let through: the page's error, said in one line
            self.log.warning("request %s refused: malformed (%s)", op, type(exc).__name__)
            reply = {"t": "reply", "id": rid, "op": op, "ok": False, "text": f"{op}: malformed request"}
        except Exception as exc:  # a page's request must never take the console down
            self.log.exception("request %s failed", op)
            reply = {"t": "reply", "id": rid, "op": op, "ok": False, "text": f"internal error: {exc!r}"}
        finally:
            page.in_flight -= 1
            self.in_flight -= 1
        if not reply["ok"]:
            self.counters.reject("page", RejectKind.INVALID, f"{op}: {reply['text']}")
        else:
            self.counters.add("accepted", "page", settled=True)
        page.say(json.dumps(reply))
        self._changed()

    # ----- doing what a page asked (worker threads) --------------------------------------------------------------
    def _do(self, op: str, msg: dict) -> str:
        t = self.tuning
        if op in ("estop", "pause"):
            out = engage_estop(self.session, self.keys, SOURCE, "pause" if op == "pause" else "web e-stop")
            return self._outcome(out)
        if op in ("release", "resume"):
            if msg.get("confirm") != "release":
                raise core.Refused("release: confirm it with the second, deliberate action")
            return self._outcome(release_estop(self.session, self.keys, SOURCE, op))
        if op == "start":
            a = core.parse_start(msg)
            st = t.start(a["subject"], a["mass"], a["height"], 16, core.parse_seed(msg.get("seed")), True)
            self._on_session(st)
            return f"session {st.session_id} for {st.subject}: {st.max_comparisons} comparisons"
        if op == "apply":
            which = core.parse_which(msg.get("which"))
            st = t.apply(which)
            self._on_session(st)
            return f"set {which} is on the robot (confirmed by the controller)"
        if op == "answer":
            pi = core.parse_answer(msg.get("answer"))
            # The comparison the operator saw on the page: a page behind the
            # session is refused by the optimizer instead of answering another.
            k = msg.get("k")
            if not isinstance(k, int) or isinstance(k, bool) or k < 1:
                raise core.Refused("answer: the page did not say which comparison it answers")
            # The optimizer's fit after an answer may take seconds on a busy lab laptop.
            st = t.answer(None, pi, iteration=k, timeout=ANSWER_TIMEOUT_S)
            self._on_session(st)
            return f"comparison {st.iteration} answered: {msg.get('answer')}"
        if op == "undo":
            st = t.undo()
            self._on_session(st)
            return f"undone; comparison {st.iteration + 1} is open again"
        if op == "finish":
            st = t.finish()
            self._on_session(st)
            return st.note or "finished"
        if op == "params_set":
            req = core.parse_params(msg.get("params"))
            p = request(self.session, self.keys.params_set, req, AdmittanceParams, timeout_s=3.0)
            self._set("params", p)
            return f"on the robot: M = {p.M:.2f} kg, D = {p.D:.2f} N s/m, Jz = {p.Jz:.2f}, Dz = {p.Dz:.2f}, eta = {p.eta:g}"
        if op == "protocol_start":
            return self.protocol.start(msg)
        if op == "trial_done":
            return self.protocol.trial_done()
        if op == "tlx":
            return self.protocol.tlx(core.parse_tlx(msg.get("tlx")))
        raise core.Refused(f"unknown request {op!r}")

    def _status(self) -> SessionState:
        st = self.tuning.status()
        self._on_session(st)
        return st

    def _outcome(self, out) -> str:
        with self.lock:
            self.estop_outcome = {"action": out.action, "ok": out.ok, "confirmed": out.confirmed,
                                  "missing": out.missing, "waited_s": round(out.waited_s, 3),
                                  "text": out.describe(), "at": time.time()}
            if out.latches is not None:
                if out.latches.controller is not None:
                    self.safety, self.safety_heard = out.latches.controller, time.monotonic()
                self.base = out.latches.base
            self.state_version += 1
        if not out.ok:
            raise core.Refused(out.describe())
        return out.describe()

    def teardown(self) -> None:
        self.protocol.close()
        self.workers.shutdown(wait=False, cancel_futures=True)
        self.estop_worker.shutdown(wait=False, cancel_futures=True)


