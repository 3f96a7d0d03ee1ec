"""The browser console's pure part: what a page may do, the plot frames
decimated from the bus, the views of the session and the protocol, and the
validation of what a page sends. No I/O, no Zenoh, no clock reads: the node
passes the time in.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field

from wander.names import check_subject
from wander.bus.messages import AdmittanceParams, Odometry, ParamsRequest, SessionState, VelocityCommand, Wrench
from wander.params import TLX

OPERATOR, VIEWER = "operator", "viewer"
# What a page may ask. The e-stop is everyone's (the policy lets a viewer
# engage it); everything else acts on the robot or the session: the operator's.
VIEWER_OPS = frozenset({"estop"})
OPERATOR_OPS = VIEWER_OPS | frozenset({
    "release", "start", "apply", "answer", "undo", "finish", "pause", "resume", "params_set",
    "protocol_start", "trial_done", "tlx",
})
ANSWER_PI = {"A much": 2, "A": 1, "same": 0, "B": -1, "B much": -2}  # pi(B, A) of each button (paper eq. 6; graded)
# A wrench this long silent is a gap in the plot; shorter, the bus's jitter.
SILENT_S = 0.25
# The plotted series, in the order of a frame's values.
SERIES = ("f_abs", "tau_z", "vx", "vy", "wz", "cmd_vx", "cmd_vy", "cmd_wz")


class Refused(Exception):
    """A page's request refused before it reached the bus, with the reason shown."""


def page_role(console_role: str, token_ok: bool) -> str:
    """A page is the operator's only when the console's own identity is an
    operator and the page showed the operator token; otherwise read-only."""
    return OPERATOR if console_role == OPERATOR and token_ok else VIEWER


def check_op(role: str, op: str) -> None:
    allowed = OPERATOR_OPS if role == OPERATOR else VIEWER_OPS
    if op not in OPERATOR_OPS:
        raise Refused(f"unknown request {op!r}")
    if op not in allowed:
        raise Refused(f"{op}: this page is read-only (viewer); only the e-stop is open to it")


# ---- plot frames -----------------------------------------------------------------------------------------------

@dataclass
class PlotDecimator:
    """Collects the 1 kHz wrench and the odometry and commands between two
    frames; a frame is one point per series: the mean |F| and tau_z of the
    window (so a push between frames is not lost), the newest velocities.
    The node calls ``add_*`` from its input threads and ``frame`` at the page
    rate, under its own lock."""

    history: int = 375  # frames kept for a page that (re)connects: window_s * frame_hz
    _n: int = 0
    _f_sum: float = 0.0
    _tz_sum: float = 0.0
    _stamp: float | None = None  # newest wrench stamp in the window
    _odom: Odometry | None = None
    _cmd: VelocityCommand | None = None
    _last_wrench: float | None = None  # the stamp of the newest wrench plotted
    frames: deque = field(default_factory=deque)
    last: list | None = None

    def add_wrench(self, w: Wrench) -> None:
        self._n += 1
        self._f_sum += math.hypot(w.force.x, w.force.y)
        self._tz_sum += w.torque.z
        if self._stamp is None or w.stamp > self._stamp:
            self._stamp = w.stamp

    def add_odom(self, o: Odometry) -> None:
        self._odom = o

    def add_cmd(self, c: VelocityCommand) -> None:
        self._cmd = c

    def frame(self, now: float) -> list | None:
        """[t, |F|, tau_z, vx, vy, wz, cmd_vx, cmd_vy, cmd_wz] for the window
        since the last frame, t the newest wrench's stamp, never before the
        last frame's (a plot's time only goes on). None: no point this frame
        (nothing heard yet, or a window the wrench's jitter left empty; its
        samples come with the next). A wrench silent for SILENT_S is a gap
        in the force plot (None values at ``now``), never a zero."""
        if self._n == 0 and self._odom is None and self._cmd is None:
            return None
        if self._n == 0 and self._last_wrench is not None and now - self._last_wrench < SILENT_S:
            return None
        o, c = self._odom, self._cmd
        if self._n:
            force, tau = self._f_sum / self._n, self._tz_sum / self._n
            self._last_wrench = self._stamp
        else:
            force = tau = None
        t = self._stamp if self._stamp is not None else now
        if self.last is not None and t <= self.last[0]:
            t = self.last[0] + 1e-4
        out = [round(t, 4), _r(force), _r(tau),
               _r(o and o.vx), _r(o and o.vy), _r(o and o.wz),
               _r(c and c.vx), _r(c and c.vy), _r(c and c.wz)]
        self._n, self._f_sum, self._tz_sum, self._stamp = 0, 0.0, 0.0, None
        self.frames.append(out)
        while len(self.frames) > self.history:
            self.frames.popleft()
        self.last = out
        return out


def _r(v: float | None) -> float | None:
    return None if v is None else round(float(v), 4)


# ---- the views a page shows ------------------------------------------------------------------------------------

def params_view(p: AdmittanceParams | None) -> dict | None:
    return None if p is None else {k: round(getattr(p, k), 4) for k in ("M", "D", "Jz", "Dz", "eta")}


def session_view(st: SessionState | None) -> dict | None:
    """The session as the page shows it. The times are the optimizer's stamps;
    the page turns them into "has run" with the server clock of each frame."""
    if st is None or st.session_id is None:
        return None
    trials = [{"which": t.which, "applied_at": t.applied_at, "ended_at": t.ended_at,
               "end_reason": t.end_reason, "discarded": t.discarded} for t in st.trials]
    answers = [{"k": e.iteration, "pi": e.pi, "a": params_view(e.a), "b": params_view(e.b), "retest": e.retest,
                "best": params_view(e.best), "doubt": e.doubt} for e in st.answers]
    return {"id": st.session_id, "subject": st.subject, "k": st.iteration, "total": st.max_comparisons,
            "active": st.active, "active_since": st.active_since, "a": params_view(st.a), "b": params_view(st.b),
            "on_robot": params_view(st.on_robot), "retest": st.retest, "doubt": st.doubt, "trials": trials,
            "answers": answers,
            "consistency": st.consistency.words if st.consistency else None, "settled": st.settled,
            "finished": st.finished, "abandoned": st.abandoned, "min_trial_s": st.min_trial_s, "note": st.note}


# ---- what a page sends ------------------------------------------------------------------------------------------

def number(v) -> float | None:
    """A page's number: a JSON number or the text of one (a form field); never
    true/false (JSON's booleans are not 1 and 0 here), never anything else."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and len(v) <= 32:
        try:
            return float(v)
        except ValueError:
            return None
    return None


def _shown(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def parse_request(raw: str) -> tuple[str, object, dict]:
    """A page's message: a JSON object with a text ``op`` and an optional id
    (a number or short text); Refused, in one line, for anything else (not
    JSON, nested too deep, the wrong types)."""
    try:
        msg = json.loads(raw)
    except (ValueError, RecursionError):
        raise Refused("a request must be a JSON object") from None
    if not isinstance(msg, dict):
        raise Refused("a request must be a JSON object")
    op, rid = msg.get("op"), msg.get("id")
    if not isinstance(op, str) or len(op) > 32:
        raise Refused("a request's op must be a short text")
    if rid is not None and (isinstance(rid, bool) or not isinstance(rid, (int, str)) or len(str(rid)) > 64):
        raise Refused("a request's id must be a number or a short text")
    return op, rid, msg


def parse_seed(raw) -> int:
    """The optimizer's seed from a page: absent is 0, else a whole number 0 to 2**31 - 1."""
    if raw in (None, ""):
        return 0
    x = number(raw)
    if x is None or not math.isfinite(x) or x != int(x) or not 0 <= x < 2 ** 31:
        raise Refused(f"seed = {_shown(raw)}: a whole number from 0 to 2147483647")
    return int(x)


def parse_answer(raw) -> int:
    if not isinstance(raw, str) or raw not in ANSWER_PI:
        raise Refused(f"answer {raw!r} is not A, same or B (graded: A much, B much)")
    return ANSWER_PI[raw]


def parse_which(raw) -> str:
    if not isinstance(raw, str) or raw not in ("A", "B"):
        raise Refused(f"set {raw!r} is not A or B")
    return raw


def parse_params(raw) -> ParamsRequest:
    """The page's parameter change: numbers only, every one finite and
    positive (eta in [0, 1]); the controller then checks its own bounds and
    its refusal is shown as it says it."""
    if not isinstance(raw, dict):
        raise Refused("parameters: expected M, D and optionally Jz, Dz, eta")
    out: dict[str, float] = {}
    for name in ("M", "D", "Jz", "Dz", "eta"):
        v = raw.get(name)
        if v in (None, "") and name not in ("M", "D"):
            continue
        x = number(v)
        if x is None:
            raise Refused(f"{name} = {_shown(v)} is not a number")
        if not math.isfinite(x):
            raise Refused(f"{name} = {v!r} is not a finite number")
        if name == "eta" and not 0.0 <= x <= 1.0:
            raise Refused(f"eta = {x:g} is outside [0, 1]")
        if name != "eta" and x <= 0.0:
            raise Refused(f"{name} = {x:g} must be above 0")
        out[name] = x
    return ParamsRequest(**out)


def parse_tlx(raw) -> dict[str, int]:
    """Paper Section IV-B: six subscales, each a whole number 0-100."""
    if not isinstance(raw, dict):
        raise Refused("NASA-TLX: expected the six subscales")
    out, bad = {}, []
    for key in TLX:
        v = raw.get(key)
        text = str(v).strip() if v is not None else ""
        if not text.isdigit() or not 0 <= int(text) <= 100:
            bad.append(f"{key} = {text or 'empty'!s}")
        else:
            out[key] = int(text)
    if bad:
        raise Refused("NASA-TLX: each subscale is a whole number from 0 to 100; not " + ", ".join(bad))
    return out


def parse_start(raw) -> dict:
    """Subject, body mass and height of a new session (SessionStart checks
    them again; here a refusal names the field)."""
    if not isinstance(raw, dict):
        raise Refused("start: expected subject, mass and height")
    subject = raw.get("subject")
    if not isinstance(subject, str):
        raise Refused("start: the subject id must be text")
    subject = subject.strip()
    if not subject:
        raise Refused("start: the subject id is empty")
    try:
        check_subject(subject)
    except ValueError as exc:
        raise Refused(f"start: {exc}") from None
    mass, height = number(raw.get("mass")), number(raw.get("height"))
    if mass is None or height is None:
        raise Refused("start: body mass [kg] and height [m] must be numbers")
    if not (math.isfinite(mass) and math.isfinite(height)):
        raise Refused("start: body mass and height must be finite")
    return {"subject": subject, "mass": mass, "height": height}
