"""The optimizer service: tuning sessions over Zenoh.

Parameters reach the robot only through the controller's own parameter
queryable, and a set counts as applied only once the controller's reply
confirms it: that reply's time starts the trial. The controller's parameter
publication (and a check once a second) says when that stops being true (the
parameters changed by someone else, a restarted controller on its defaults):
the trial ends there. An e-stop ends it too. Sessions and profiles live under ``optimizer.data_dir`` on the
host that runs this service; an unfinished session is resumed at start.
"""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path

import numpy as np

from wander import params as paper
from wander.bus.errors import ErrorCode, RequestRejected
from wander.bus.messages import (
    AdmittanceParams,
    AnsweredComparison,
    EStop,
    Answer,
    ApplySet,
    ParamsRequest,
    Profile,
    ProfileList,
    ProfileRequest,
    SessionStart,
    PersonConsistency,
    SessionState,
    SurrogateGrid,
)
from wander.optimizer.profiles import ProfileStore
from wander.optimizer.session import TuningSession, latest_open_session
from wander.bus.runtime import Service
from wander.bus.session import Unreachable, request

# Parameters equal within this are the same set (the controller echoes ours).
SAME_PARAMS_REL = 1e-9
# The 1 Hz check: this many missed replies in a row end the running trial
# (one miss is a busy machine; two seconds without the controller is not a trial).
MISSED_CHECKS_END_TRIAL = 2
# How long a status query waits for the lock before it answers with the last
# state published (a poll every 0.5 s must not freeze behind an apply).
STATUS_WAIT_S = 0.1


def same_params(a: AdmittanceParams, b: AdmittanceParams) -> bool:
    return all(abs(getattr(a, f) - getattr(b, f)) <= SAME_PARAMS_REL * max(1.0, abs(getattr(b, f)))
               for f in ("M", "D", "Jz", "Dz", "eta"))


class OptimizerNode(Service):
    name = "optimizer"

    def setup(self) -> None:
        oc = self.cfg.optimizer
        root = Path(oc.data_dir).expanduser()
        self.sessions_dir = root / "sessions"
        self.store = ProfileStore(root / "profiles")
        self.lock = threading.Lock()
        self.seq = 0
        self.published = SessionState(stamp=time.time(), seq=0)  # the last state published, whole
        self.tuning: TuningSession | None = None
        self.on_robot: AdmittanceParams | None = None
        self.note = ""
        self.missed_checks = 0
        resume = latest_open_session(self.sessions_dir)
        if resume is not None:
            self.tuning = TuningSession.replay(resume)
            # Nothing of the open comparison counts after a restart: the trial
            # that ran was interrupted, and the person walks both sets again.
            gone = self.tuning.discard_open("the optimizer restarted")
            self.note = (f"resumed: comparison {self.tuning.iteration + 1} runs both sets again"
                         + (f" ({len(gone)} trial(s) discarded, "
                            f"{sum(t.ended_at is None for t in gone)} of them interrupted)" if gone else ""))
            self.log.info("resumed session %s (%s): %d of %d comparisons answered; %s", self.tuning.session_id,
                          self.tuning.start["subject"], self.tuning.iteration, self.tuning.max_comparisons, self.note)
        k = self.keys
        self.state_pub = self.publisher(k.session_state)
        self.serve(k.session_start, self.on_start)
        self.serve(k.session_status, self.status)
        self.serve(k.session_apply, self.on_apply)
        self.serve(k.session_answer, self.on_answer)
        self.serve(k.session_undo, self.on_undo)
        self.serve(k.session_finish, self.on_finish)
        self.serve(k.session_abandon, self.on_abandon)
        self.serve(k.session_surrogate, self.on_surrogate)
        self.serve(k.profiles_list, lambda: ProfileList(profiles=self.store.all()))
        self.serve(k.profiles_apply, self.on_profile_apply)
        self.subscribe(k.params, self.on_params)
        self.subscribe(k.estop, self.on_estop)
        self.every(1.0, self.check_robot, "check_robot")
        self.published = self.status()
        self.state_pub.put(self.published)

    # ----- what the controller says ---------------------------------------------------------
    def _controller_has(self, params: AdmittanceParams, at: float, why: str) -> None:
        """The controller runs ``params`` (lock held): a running trial of
        other parameters ended at ``at``."""
        self.on_robot = params
        s = self.tuning
        t = s.running if s is not None and not s.closed else None
        if t is not None and not same_params(params, t.params):
            s.end_trial(at, f"{why}: M = {params.M:.2f} kg, D = {params.D:.2f} N s/m")
            self.note = f"set {t.which} ended: {why}"
            self.log.warning("trial of set %s ended: %s (M = %.2f kg, D = %.2f N s/m)", t.which, why,
                             params.M, params.D)
            self._changed()

    def on_params(self, p: AdmittanceParams) -> None:
        with self.lock:
            self._controller_has(p, time.time(), "the controller's parameters changed")

    def on_estop(self, e: EStop) -> None:
        if not e.engaged:
            return
        with self.lock:
            s = self.tuning
            t = s.running if s is not None and not s.closed else None
            if t is not None:
                s.end_trial(time.time(), f"e-stop ({e.source}: {e.reason})")
                self.note = f"set {t.which} ended by the e-stop"
                self._changed()

    def check_robot(self) -> None:
        """Once a second, while a session is open: does the controller still
        run the trial's set, and what does it run? After a silence (a
        restarted controller) this is how the console learns what is on the
        robot again, even with no trial left to end."""
        with self.lock:
            s = self.tuning
            if s is None or s.closed or (s.running is None and self.on_robot is not None):
                return
            try:
                p = request(self.session, self.keys.params_get, None, AdmittanceParams, timeout_s=0.8)
            except (Unreachable, RequestRejected):
                if s.running is None:
                    return
                self.missed_checks += 1
                if self.missed_checks >= MISSED_CHECKS_END_TRIAL:
                    t = s.running
                    s.end_trial(time.time(), "the controller did not answer")
                    self.note = f"set {t.which} ended: the controller did not answer"
                    self.on_robot = None
                    self._changed()
                return
            self.missed_checks = 0
            unknown = self.on_robot is None
            self._controller_has(p, time.time(), "the controller runs other parameters")
            if unknown:
                self._changed()

    # ----- helpers ----------------------------------------------------------------------
    def _tuned(self, point) -> dict[str, float]:
        return {name: float(x) for name, x in zip(self.cfg.optimizer.variables, point)}

    def _params(self, point) -> AdmittanceParams:
        """A point of the search space as a whole parameter set, for display
        and profiles: variables not optimised follow Table I's rule."""
        v = self._tuned(point)
        jz, dz, eta = paper.planned(v["M"], v["D"])
        return AdmittanceParams(M=v["M"], D=v["D"], Jz=v.get("Jz", jz), Dz=v.get("Dz", dz), eta=v.get("eta", eta))

    def _consistency(self, s) -> PersonConsistency | None:
        c = None if s.finished or s.abandoned else s.optimizer.consistency
        if c is None:
            return None
        return PersonConsistency(wrong_share=c.wrong_share, low=c.low, high=c.high, disbelieved=c.disbelieved,
                                 words=c.words())

    def _settled(self, s) -> str | None:
        chance = None if s.finished or s.abandoned else s.optimizer.settled
        if chance is None:
            return None
        return (f"more comparisons are unlikely to change the best: the model gives no set more than a "
                f"{100 * chance:.0f} % chance of feeling noticeably better than A; you may finish now or go on")

    def _doubt_words(self, doubt) -> str | None:
        if doubt is None:
            return None
        units = {"M": "kg", "D": "N s/m", "Jz": "kg m^2", "Dz": "N m s/rad", "eta": ""}
        return doubt.words(lambda p: "(" + ", ".join(f"{n} {x:.1f}{' ' + units[n] if units[n] else ''}" for n, x in
                                                      zip(self.cfg.optimizer.variables, p)) + ")")

    def status(self) -> SessionState:
        """The state, read whole: under the lock, so that an answer applied on
        another input's thread is never seen half done (its comparison still
        open while its trials are already the next one's: a console would take
        the set it ran for discarded and have the person walk it again).
        While the lock is held longer (a set being put on the robot waits for
        the controller, up to optimizer.apply_timeout_s), the last state
        published, which is whole and still current: a console's poll does
        not freeze behind another console's apply."""
        if not self.lock.acquire(timeout=STATUS_WAIT_S):
            return self.published
        try:
            return self._state()
        finally:
            self.lock.release()

    def _state(self) -> SessionState:
        """The state (lock held)."""
        self.seq += 1
        s = self.tuning
        if s is None:
            return SessionState(stamp=time.time(), seq=self.seq)
        b = self.tuning.optimizer.candidate
        running = s.running
        active = running if running is not None and running.iteration == s.iteration else None
        return SessionState(
            stamp=time.time(), seq=self.seq, session_id=s.session_id, subject=s.start["subject"],
            iteration=s.iteration, max_comparisons=s.max_comparisons,
            active=None if active is None else active.which, active_since=None if active is None else active.applied_at,
            a=self._params(s.optimizer.best), b=None if b is None else self._params(b),
            retest=s.optimizer.retest, doubt=self._doubt_words(s.optimizer.doubt),
            region=s.optimizer.optimum_region(),
            consistency=self._consistency(s), settled=self._settled(s),
            answers=[AnsweredComparison(answer_id=e.answer_id, iteration=i + 1, pi=e.pi, a=self._params(e.a),
                                        b=self._params(e.b), retest=e.retest,
                                        best=None if e.best is None else self._params(e.best),
                                        doubt=self._doubt_words(e.doubt), time=e.time, trials=e.trials,
                                        measured=e.measured) for i, e in enumerate(s.answers)],
            finished=s.finished, abandoned=s.abandoned, min_trial_s=self.cfg.optimizer.min_trial_s,
            trials=s.open_trials(), on_robot=self.on_robot, note=self.note,
        )

    def _open(self) -> TuningSession:
        if self.tuning is None:
            raise RequestRejected("no tuning session: start one first")
        return self.tuning

    def _changed(self) -> SessionState:
        st = self.published = self._state()
        self.state_pub.put(st)
        return st

    def _set_on_robot(self, values: dict[str, float]) -> AdmittanceParams:
        """Ask the controller for ``values`` (what is not named follows the
        controller's own rule); its reply is what it applied."""
        req = ParamsRequest(**values, request_id=uuid.uuid4().hex)
        try:
            return request(self.session, self.keys.params_set, req, AdmittanceParams,
                           timeout_s=self.cfg.optimizer.apply_timeout_s)
        except Unreachable as exc:
            raise RequestRejected(f"robot unreachable: {exc}", code=ErrorCode.UPSTREAM_UNREACHABLE) from None
        except RequestRejected as exc:
            raise RequestRejected(f"the robot refused: {exc.reason}", exc.field) from None

    # ----- queries -------------------------------------------------------------------------
    def on_start(self, req: SessionStart) -> SessionState:
        oc = self.cfg.optimizer
        with self.lock:
            if (self.tuning is not None and not self.tuning.closed and req.request_id
                    and self.tuning.start.get("request_id") == req.request_id):
                # the same start again: its reply was lost (a link that
                # dropped), and the console asks again; the session it made
                return self._changed()
            if self.tuning is not None and not self.tuning.closed:
                raise RequestRejected(f"session {self.tuning.session_id} for {self.tuning.start['subject']} "
                                      f"is still open ({self.tuning.iteration} of {self.tuning.max_comparisons} "
                                      "answered): resume it with wander tune --subject "
                                      f"{self.tuning.start['subject']}, or close it with wander tune --abandon")
            # the prior is a fit of (M, D) only
            use_prior = req.use_prior and oc.variables == ["M", "D"]
            first = self.store.prior_point(req.body_mass_kg, oc.bounds, exclude=req.subject) if use_prior else None
            try:
                self.tuning = TuningSession.create(self.sessions_dir, req.subject, req.body_mass_kg, req.height_m,
                                                    oc.bounds, req.max_evals, req.seed, dict(req.hyperparameters),
                                                    first_point=first, request_id=req.request_id)
            except Exception as exc:  # noqa: BLE001 - any failure to start is the request's refusal, said to the console
                raise RequestRejected(f"cannot start the session: {exc}") from None
            self.note = ""
            self.log.info("session %s started for %s (%.0f kg)%s", self.tuning.session_id, req.subject,
                          req.body_mass_kg, f", prior {first}" if first else "")
            return self._changed()

    def on_apply(self, req: ApplySet) -> SessionState:
        with self.lock:
            s = self._open()
            s._require_open()
            applied = self._set_on_robot(self._tuned(s.point(req.which)))
            # the trial starts when the controller's confirmation is here
            self.on_robot = applied
            t = s.record_apply(req.which, applied, time.time())
            self.note = f"set {req.which} on the robot (trial {t.trial_id})"
            return self._changed()

    def on_answer(self, req: Answer) -> SessionState:
        with self.lock:
            s = self._open()
            measured = {w: m.model_dump() for w, m in req.measured.items()}
            if s.answer(req.answer_id, req.iteration, req.pi, time.time(), self.cfg.optimizer.min_trial_s, measured):
                e = s.answers[-1]
                self.note = f"comparison {req.iteration} answered"
                self.log.info("comparison %d answered %+d (%s); judged A %.1f s, B %.1f s", req.iteration, req.pi,
                              req.answer_id, *(e.trials[w].ran_s(e.time) for w in ("A", "B")))
            return self._changed()

    def on_undo(self) -> SessionState:
        with self.lock:
            self._open().undo()
            return self._changed()

    def on_abandon(self) -> SessionState:
        with self.lock:
            s = self._open()
            s.abandon()
            self.note = f"session {s.session_id} abandoned after {s.iteration} answers; no profile written"
            self.log.warning("%s", self.note)
            return self._changed()

    def on_finish(self) -> SessionState:
        with self.lock:
            s = self._open()
            best = s.finish()
            st = s.start
            previous = self.store.save(Profile(subject=st["subject"], body_mass_kg=st["body_mass_kg"],
                                               height_m=st["height_m"], date=time.strftime("%Y-%m-%d %H:%M:%S"),
                                               params=self._params(best), session_id=s.session_id))
            self.note = (f"profile {st['subject']} written" if previous is None else
                         f"profile {st['subject']} updated; the previous result (M = {previous.params.M:.2f} kg, "
                         f"D = {previous.params.D:.2f} N s/m, session {previous.session_id}, {previous.date}) "
                         "is kept in its history")
            self.log.info("session %s finished: %s -> %s", s.session_id, st["subject"],
                          ", ".join(f"{n} = {x:.2f}" for n, x in zip(self.cfg.optimizer.variables, best)))
            return self._changed()

    def teardown(self) -> None:
        with self.lock:
            if self.tuning is not None and not self.tuning.closed:
                self.tuning.end_trial(time.time(), "the optimizer stopped")

    def on_surrogate(self) -> SurrogateGrid:
        with self.lock:
            s = self._open()
            opt = s.optimizer
            names = self.cfg.optimizer.variables
            im, idd = names.index("M"), names.index("D")
            (m_lo, m_hi), (d_lo, d_hi) = opt.bounds[im], opt.bounds[idd]
            m, d = np.linspace(m_lo, m_hi, 61), np.linspace(d_lo, d_hi, 61)
            mm, dd = np.meshgrid(m, d)
            # an (M, D) slice through the best point when more variables are tuned
            points = np.tile(opt.best, (mm.size, 1))
            points[:, im], points[:, idd] = mm.ravel(), dd.ravel()
            f = opt.surrogate(points).reshape(mm.shape)
            samples = [[float(p[im]), float(p[idd])] for p in (opt.from_unit(u) for u in opt.x)]
            best = [float(opt.best[im]), float(opt.best[idd])]
            region = opt.optimum_region()
            return SurrogateGrid(session_id=s.session_id, subject=s.start["subject"], m=m.tolist(), d=d.tolist(),
                                 f=f.tolist(), samples=samples, best=best, region=[region[im], region[idd]])

    def on_profile_apply(self, req: ProfileRequest) -> AdmittanceParams:
        profile = self.store.get(req.subject)
        if profile is None:
            known = ", ".join(p.subject for p in self.store.all()) or "none"
            raise RequestRejected(f"no profile for {req.subject!r}; stored: {known}", code=ErrorCode.NOT_FOUND)
        return self._set_on_robot(profile.params.model_dump())
