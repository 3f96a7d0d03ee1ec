// The WANDER browser console: one WebSocket to the console service; plots,
// state and the operator's requests. It reconnects by itself; the session is
// the optimizer's, so nothing is lost with a dropped link.
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  // The operator token travels in an HttpOnly cookie the console set when the
  // page was opened with ?token=: no script here sees it.
  let ws = null, role = "viewer", windowS = 15, nextId = 1, retryMs = 500;
  let state = {}, serverNow = 0, serverAt = 0, frames = 0;
  const data = [[], [], [], [], [], [], [], [], []];  // t and the eight series of a frame
  let plots = null, drawPending = false;
  const TLX = ["mental", "physical", "temporal", "performance", "effort", "frustration"];

  // ---------- plots ----------
  function makePlots() {
    const w = Math.max(300, document.body.clientWidth - 16);
    // y never narrower than +-span: a robot at rest is a flat line at 0, not noise blown up
    const range = (span) => (u, lo, hi) => [Math.min(lo === null ? 0 : lo, -span), Math.max(hi === null ? 0 : hi, span)];
    const common = (span) => ({ width: w, height: 190, legend: { live: false },
                                scales: { x: { time: true }, y: { range: range(span) } } });
    const force = new uPlot(Object.assign(common(5), {
      title: "Person's push",
      series: [{}, { label: "|F| planar [N]", stroke: "#c00", width: 2 },
               { label: "tau_z [N m]", stroke: "#06c", width: 2 }],
    }), [data[0], data[1], data[2]], $("plot-force"));
    const motion = new uPlot(Object.assign(common(0.2), {
      title: "Robot's motion (odometry) and the command",
      series: [{}, { label: "vx [m/s]", stroke: "#c00", width: 2 }, { label: "vy [m/s]", stroke: "#080", width: 2 },
               { label: "wz [rad/s]", stroke: "#06c", width: 2 },
               { label: "cmd vx", stroke: "#c00", dash: [6, 4] }, { label: "cmd vy", stroke: "#080", dash: [6, 4] },
               { label: "cmd wz", stroke: "#06c", dash: [6, 4] }],
    }), [data[0], data[3], data[4], data[5], data[6], data[7], data[8]], $("plot-motion"));
    plots = { force, motion };
  }

  function addPoint(p) {
    if (!p) return;
    for (let i = 0; i < 9; i++) data[i].push(p[i]);
    const oldest = p[0] - windowS;
    let cut = 0;
    while (cut < data[0].length && data[0][cut] < oldest) cut++;
    if (cut) for (let i = 0; i < 9; i++) data[i].splice(0, cut);
  }

  function draw() {  // at most once a display frame: a slow tablet skips redraws, not data
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => {
      drawPending = false;
      if (!plots) return;
      plots.force.setData([data[0], data[1], data[2]]);
      plots.motion.setData([data[0], data[3], data[4], data[5], data[6], data[7], data[8]]);
    });
  }

  // ---------- the link ----------
  function connect() {
    const url = (location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws";
    ws = new WebSocket(url);
    ws.onopen = () => { retryMs = 500; };  // "connected" waits for the hello: the role and state
    ws.onclose = () => { setConn(false); setTimeout(connect, retryMs); retryMs = Math.min(4000, retryMs * 2); };
    ws.onerror = () => ws.close();
    ws.onmessage = (ev) => {
      const m = JSON.parse(ev.data);
      if (m.t === "frame") {
        serverNow = m.now; serverAt = performance.now();
        addPoint(m.p); frames++;
        $("frames").textContent = frames; $("frames").dataset.count = frames;
        if (m.p) $("lag").textContent = "bus → console " + Math.round(1000 * (m.now - m.p[0])) + " ms";
        draw(); showTimes();
      } else if (m.t === "state") {
        state = m.state; render();
      } else if (m.t === "hello") {
        role = m.role; windowS = m.window_s; serverNow = m.now; serverAt = performance.now();
        document.body.classList.toggle("viewer", role !== "operator");
        $("role").textContent = role === "operator" ? "operator" : "read-only (viewer)";
        $("robot").textContent = "robot " + m.robot;
        for (let i = 0; i < 9; i++) data[i].length = 0;
        for (const p of m.history) addPoint(p);
        state = m.state; render(); draw();
        setConn(true);
      } else if (m.t === "reply") {
        const el = $("last-reply");
        el.textContent = (m.ok ? "" : "REFUSED: ") + m.text;
        el.dataset.ok = m.ok ? "true" : "false";
        el.dataset.op = m.op;
        if (m.ok && m.op === "tlx") for (const k of TLX) $("tlx-" + k).value = "";  // the next condition starts empty
      }
    };
  }

  function setConn(up) {
    const el = $("conn");
    el.textContent = up ? "connected" : "reconnecting…";
    el.className = "pill " + (up ? "ok" : "bad");
    el.dataset.up = up ? "1" : "0";
  }

  function send(op, args) {
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      const el = $("last-reply");
      el.textContent = "NOT SENT: no link to the console (reconnecting)" +
        (op === "estop" ? ": use the robot's hardware e-stop" : ""); el.dataset.ok = "false";
      return;
    }
    const el = $("last-reply");
    el.textContent = op + "…"; el.dataset.ok = "";
    ws.send(JSON.stringify(Object.assign({ op, id: nextId++ }, args || {})));
  }

  // ---------- what is shown ----------
  const fmtP = (p) => p ? `M ${p.M.toFixed(1)} kg, D ${p.D.toFixed(1)} N s/m` : "-";
  const fmtFull = (p) => p ? `M ${p.M} kg · D ${p.D} N s/m · Jz ${p.Jz} kg m² · Dz ${p.Dz} N m s/rad · eta ${p.eta}` : "-";
  function latch(id, v) {
    const el = $(id);
    el.textContent = v === null || v === undefined ? "no answer" : (v ? "LATCHED" : "released");
    el.className = "pill " + (v === null || v === undefined ? "off" : (v ? "bad" : "ok"));
    el.dataset.latched = v === true ? "1" : (v === false ? "0" : "");
  }

  function render() {
    const s = state.safety;
    const ss = $("safety-state");
    ss.textContent = s ? s.state : "no answer from the controller";
    ss.className = "pill " + (!s ? "off" : s.state === "ok" ? "ok" : s.state === "waiting" ? "wait" : "bad");
    $("safety-reason").textContent = s ? (s.reason || (s.faults.length ? s.faults.join(", ") : "")) : "";
    const st = state.standstill;
    $("standstill").textContent = st ? "standstill check failed: " + st.fault + " - " + st.detail + "; hard stop " +
      (st.hard_stop ? "engaged" : st.hard_stop_available ? "released" : "NOT AVAILABLE") +
      ". Release once the base stands still." : (state.release_check || "");
    latch("latch-admittance", state.latches && state.latches.admittance);
    latch("latch-base_bridge", state.latches && state.latches.base_bridge);
    const o = state.estop_outcome;
    $("estop-status").textContent = o ? o.text : "";
    $("params-now").textContent = fmtFull(state.params);
    renderSession(state.session);
    renderProtocol(state.protocol);
    const img = $("surrogate");
    // Only the picture of the comparison shown: an older one's star could name another best than A.
    if (state.surrogate_k !== null && state.surrogate_k !== undefined && state.session
        && state.surrogate_k === state.session.k) {
      const key = state.session.id + "-" + state.surrogate_k;
      if (img.dataset.k !== key) { img.src = "/surrogate.png?k=" + encodeURIComponent(key); img.dataset.k = key; }
      img.dataset.best = fmtP(state.surrogate_best);
      img.title = `the learnt surrogate after ${state.surrogate_k} answers; its star, the best: ${img.dataset.best}`;
      img.classList.remove("hidden");
    } else {
      img.classList.add("hidden");  // no picture of this comparison yet (being drawn)
    }
  }

  function renderSession(se) {
    if (!se) { $("progress").textContent = "no session"; return; }
    const k = Math.min(se.k + 1, se.total);
    $("progress").textContent = se.finished ? `${se.subject}: finished after ${se.k} comparisons`
      : (se.k >= se.total ? `${se.subject}: all ${se.total} comparisons answered — Finish`
         : `${se.subject}: comparison ${k} of ${se.total}`);
    $("progress").dataset.k = se.k; $("progress").dataset.total = se.total;
    $("progress").dataset.finished = se.finished ? "1" : "0";
    $("session-note").textContent = se.note || "";
    $("doubt").textContent = se.doubt ? `The optimizer ${se.doubt}` : "";
    $("consistency").textContent = se.consistency ? se.consistency[0].toUpperCase() + se.consistency.slice(1) : "";
    $("settled").textContent = se.settled ? se.settled[0].toUpperCase() + se.settled.slice(1) : "";
    $("set-a").querySelector(".p").textContent = fmtP(se.a);
    $("set-b").querySelector(".p").textContent = fmtP(se.b) + (se.retest ? " (re-test)" : "");
    $("set-a").classList.toggle("active", se.active === "A");
    $("set-b").classList.toggle("active", se.active === "B");
    $("on-robot").textContent = fmtP(se.on_robot);
    const ol = $("answers");
    ol.innerHTML = "";
    for (const a of se.answers) {
      const li = document.createElement("li");
      const word = {2: "A much better", 1: "A better", 0: "same", "-1": "B better", "-2": "B much better"}[a.pi];
      li.textContent = `A ${fmtP(a.a)} | B ${fmtP(a.b)} → ${word}` +
        (a.best ? `; best ${fmtP(a.best)}` : "") + (a.doubt ? `: the optimizer ${a.doubt}` : "");
      ol.appendChild(li);
    }
    if (!$("subject").value && se.subject) $("subject").value = se.subject;
    showTimes();
  }

  function showTimes() {  // how long each set of the open comparison has run, on the server's clock
    const se = state.session;
    if (!se) return;
    const now = serverNow + (performance.now() - serverAt) / 1000;
    for (const w of ["A", "B"]) {
      const mine = se.trials.filter((t) => t.which === w && !t.discarded);
      const el = $("set-" + w.toLowerCase()).querySelector(".ran");
      if (!mine.length) { el.textContent = `not run yet (needs ${se.min_trial_s} s)`; continue; }
      const t = mine[mine.length - 1];
      const ran = (t.ended_at !== null ? t.ended_at : now) - t.applied_at;
      el.textContent = `ran ${Math.max(0, ran).toFixed(1)} s of ${se.min_trial_s} s` +
        (t.ended_at !== null ? " (ended)" : " (on now)");
    }
  }

  function renderProtocol(p) {
    if (!p) return;
    $("p-order").textContent = p.order.length ? p.order.join(" → ") : "-";
    $("p-current").textContent = p.current || (p.phase === "done" ? "all done" : "-");
    $("p-phase").textContent = { walking: "(walking the path)", tlx: "(NASA-TLX)", starting: "(starting)",
                                 stopped: "(stopped)", done: "", idle: "" }[p.phase] || "";
    $("p-current").dataset.phase = p.phase;
    $("p-trial-done").disabled = p.phase !== "walking";
    $("tlx-submit").disabled = p.phase !== "tlx";
    const ul = $("p-messages"); ul.innerHTML = "";
    for (const m of p.messages) { const li = document.createElement("li"); li.textContent = m; ul.appendChild(li); }
  }

  // ---------- what the operator does ----------
  $("estop").addEventListener("pointerdown", () => send("estop"));
  $("estop").addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") send("estop"); });
  $("release").onclick = () => $("release-confirm").classList.remove("hidden");
  $("release-cancel").onclick = () => $("release-confirm").classList.add("hidden");
  // The release is a second, deliberate action: held for 1.5 s, not tapped.
  let holdTimer = null;
  const hold = $("release-hold");
  hold.addEventListener("pointerdown", () => {
    hold.classList.add("held");
    holdTimer = setTimeout(() => {
      holdTimer = null; hold.classList.remove("held");
      $("release-confirm").classList.add("hidden");
      send("release", { confirm: "release" });
    }, 1500);
  });
  const unhold = () => { hold.classList.remove("held"); if (holdTimer) { clearTimeout(holdTimer); holdTimer = null; } };
  hold.addEventListener("pointerup", unhold);
  hold.addEventListener("pointerleave", unhold);
  hold.addEventListener("pointercancel", unhold);

  $("start").onclick = () => send("start", { subject: $("subject").value, mass: $("mass").value, height: $("height").value });
  $("apply-a").onclick = () => send("apply", { which: "A" });
  $("apply-b").onclick = () => send("apply", { which: "B" });
  // The comparison shown goes with the answer: a page behind the session is refused, never misapplied.
  const shownK = () => (state.session ? state.session.k + 1 : null);
  $("ans-a").onclick = () => send("answer", { answer: "A", k: shownK() });
  $("ans-same").onclick = () => send("answer", { answer: "same", k: shownK() });
  $("ans-b").onclick = () => send("answer", { answer: "B", k: shownK() });
  $("ans-a-much").onclick = () => send("answer", { answer: "A much", k: shownK() });
  $("ans-b-much").onclick = () => send("answer", { answer: "B much", k: shownK() });
  $("graded").onchange = () => {  // five answers instead of three: the plain three stay the default
    for (const b of document.querySelectorAll(".graded")) b.hidden = !$("graded").checked;
  };
  $("undo").onclick = () => send("undo");
  $("pause").onclick = () => send("pause");
  $("finish").onclick = () => {
    const se = state.session;
    if (se && se.k < se.total && !confirm(`${se.total - se.k} comparisons are still open: finish with the best of ${se.k}?`)) return;
    send("finish");
  };
  $("params-set").onclick = () => {
    const params = {};
    for (const n of ["M", "D", "Jz", "Dz", "eta"]) params[n] = $("param-" + n).value;
    send("params_set", { params });
  };
  $("p-start").onclick = () => {
    const m = $("p-pbo-m").value, d = $("p-pbo-d").value;
    send("protocol_start", { subject: $("p-subject").value, mass: $("p-mass").value, height: $("p-height").value,
                             pbo: m && d ? [m, d] : null });
  };
  $("p-trial-done").onclick = () => send("trial_done");
  $("tlx-submit").onclick = () => {
    const tlx = {}; let ok = true;
    for (const k of TLX) {  // checked here for the hand, and again by the console
      const el = $("tlx-" + k), v = el.value.trim();
      const good = /^\d+$/.test(v) && +v <= 100;
      el.classList.toggle("bad", !good); ok = ok && good; tlx[k] = v;
    }
    if (!ok) { const r = $("last-reply"); r.textContent = "REFUSED: each NASA-TLX subscale is a whole number 0-100"; r.dataset.ok = "false"; return; }
    send("tlx", { tlx });
  };
  for (const b of document.querySelectorAll(".tab")) {
    b.onclick = () => {
      for (const o of document.querySelectorAll(".tab")) o.classList.toggle("on", o === b);
      for (const t of ["tuning", "protocol", "params"]) $("tab-" + t).classList.toggle("hidden", t !== b.dataset.tab);
    };
  }
  window.addEventListener("resize", () => {
    if (!plots) return;
    const w = Math.max(300, document.body.clientWidth - 16);
    plots.force.setSize({ width: w, height: 190 }); plots.motion.setSize({ width: w, height: 190 });
  });
  makePlots();
  connect();
})();
