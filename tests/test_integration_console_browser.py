"""The browser console in a real browser: headless Chromium (Debian's
``chromium`` and ``chromium-driver``, driven by Selenium) against the sim
stack over real Zenoh, the console a process of its own. Each test saves a
screenshot in test-output/console-browser/ (and its tmp folder) and checks
that its pixels are not blank."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest

from wander.bus.session import open_session, wait_alive
from wander.config import load_config
from wander.processes import LocalStack

pytestmark = pytest.mark.integration

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
try:
    import selenium  # noqa: F401
    from selenium import webdriver
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait
except ImportError:  # pragma: no cover - the test extra has it
    webdriver = None

if CHROMIUM is None or DRIVER is None or webdriver is None:
    pytest.skip("the browser tests need Debian's chromium and chromium-driver (apt-get install -y chromium "
                f"chromium-driver) and selenium; found chromium={CHROMIUM}, chromedriver={DRIVER}, "
                f"selenium={'yes' if webdriver else 'no'}", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "test-output" / "console-browser"
TOKEN = "browser-test-token"
MIN_TRIAL_S = 0.3
# Waits: a busy two-core machine; the e-stop's own deadline is 0.5 s, the page's frames 40 ms.
UI_WAIT_S = 15.0


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("console")
    stand = tmp / "stand.json"
    stand.write_text('{"name": "stand", "loop": false, "segments": [{"pause": 600.0}]}')
    cfg = load_config(env={}, overrides={
        "console": {"port": 0, "token": TOKEN},  # the console binds one the system chooses and says which
        "sensor_bridge": {"person": {"path": str(stand)}},
        "optimizer": {"data_dir": str(tmp / "data"), "trial_s": 0.6, "settle_s": 0.0, "min_trial_s": MIN_TRIAL_S},
        "recorder": {"folder": str(tmp / "recordings"), "autostart": False},
    })
    log = open(tmp / "stack.log", "w")
    s = LocalStack(cfg, 0, ("base_bridge", "admittance", "sensor_bridge", "optimizer", "recorder",
                                      "console"), output=log)
    try:
        s.start()
        probe = open_session(s.peer_config().zenoh)
        try:
            wait_alive(probe, f"wander/{cfg.robot_id}/alive/*", s.services, timeout_s=45.0)
        finally:
            probe.close()
        cfg.console.port = s.ready("console")["port"]
        yield s
    finally:
        s.stop()
        log.close()
    text = open(log.name).read()
    assert "Traceback" not in text, text[-3000:]


@pytest.fixture(scope="module")
def browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1280,800"):  # a 10-inch tablet, landscape
        opts.add_argument(a)
    drv = webdriver.Chrome(service=webdriver.ChromeService(executable_path=DRIVER), options=opts)
    drv.set_page_load_timeout(30)
    yield drv
    drv.quit()


def url(stack, token: str | None = TOKEN) -> str:
    return f"http://127.0.0.1:{stack.cfg.console.port}/" + (f"?token={token}" if token else "")


def until(drv, predicate, what: str, timeout: float = UI_WAIT_S):
    return WebDriverWait(drv, timeout, poll_frequency=0.05).until(lambda d: predicate(d), message=what)


def by_id(drv, el_id: str):
    return drv.find_element(By.ID, el_id)


def text(drv, el_id: str) -> str:
    return by_id(drv, el_id).text


def attr(drv, el_id: str, name: str) -> str:
    return by_id(drv, el_id).get_attribute(name) or ""


def shot(drv, tmp_path, name: str) -> Path:
    """The page's screenshot, kept in test-output/, and checked: not one
    colour, and with the e-stop's red in it."""
    from PIL import Image

    SHOTS.mkdir(parents=True, exist_ok=True)
    path = tmp_path / f"{name}.png"
    drv.execute_script("window.scrollTo(0, 0)")
    height = drv.execute_script("return document.documentElement.scrollHeight")
    drv.set_window_size(1280, min(4000, height + 140))  # the whole page
    try:
        drv.save_screenshot(str(path))
    finally:
        drv.set_window_size(1280, 800)
    shutil.copy(path, SHOTS / path.name)
    img = Image.open(path).convert("RGB")
    small = img.resize((160, 100))
    colours = small.getcolors(maxcolors=160 * 100)
    assert colours is not None and len(colours) > 20, f"{name}: the screenshot is nearly blank"
    reds = sum(n for n, (r, g, b) in colours if r > 180 and g < 60 and b < 60)
    assert reds > 50, f"{name}: no e-stop red in the screenshot"
    print(f"\nscreenshot {SHOTS / path.name}")
    return path


def open_page(drv, stack, token=TOKEN):
    if token is None:
        # the operator's cookie (set when a page showed the token) goes: this is another browser
        drv.get(url(stack, None))
        drv.delete_all_cookies()
    drv.get(url(stack, token))
    until(drv, lambda d: attr(d, "conn", "data-up") == "1", "the page connects")


def reply(drv, op: str, timeout: float = UI_WAIT_S) -> tuple[bool, str]:
    el = until(drv, lambda d: by_id(d, "last-reply") if attr(d, "last-reply", "data-op") == op
               and attr(d, "last-reply", "data-ok") in ("true", "false") else None, f"a reply to {op}", timeout)
    return el.get_attribute("data-ok") == "true", el.text


def click(drv, el_id: str, op: str) -> tuple[bool, str]:
    drv.execute_script("document.getElementById('last-reply').dataset.op = ''")
    by_id(drv, el_id).click()
    return reply(drv, op)


def test_page_loads_and_plots_live(stack, browser, tmp_path):
    open_page(browser, stack)
    assert text(browser, "role") == "operator"
    n0 = int(attr(browser, "frames", "data-count"))
    time.sleep(1.0)
    n1 = int(attr(browser, "frames", "data-count"))
    # 25 frames a second: at least 10 in a second on a busy machine
    assert n1 - n0 >= 10, (n0, n1)
    points = browser.execute_script("return document.querySelectorAll('#plot-force canvas').length")
    assert points >= 1
    until(browser, lambda d: text(d, "safety-state") in ("ok", "waiting"), "the safety state shown")
    assert "bus → console" in text(browser, "lag")
    shot(browser, tmp_path, "1-live-plots")


def test_a_refusal_is_shown_with_its_reason(stack, browser, tmp_path):
    open_page(browser, stack)
    by_id(browser, "subject").clear()
    by_id(browser, "subject").send_keys("s01")
    ok, said = click(browser, "start", "start")
    assert ok, said
    # an answer before both sets ran their minimum trial: the optimizer refuses, the page says why
    ok, said = click(browser, "ans-a", "answer")
    assert not ok and said.startswith("REFUSED:") and len(said) > 20, said
    # a parameter change outside the controller's bounds: its refusal, as it says it
    by_id(browser, "tabs").find_element(By.CSS_SELECTOR, "[data-tab=params]").click()
    by_id(browser, "param-M").send_keys("100000")
    by_id(browser, "param-D").send_keys("50")
    ok, said = click(browser, "params-set", "params_set")
    assert not ok and "REFUSED" in said and "M" in said, said
    shot(browser, tmp_path, "2-refusal")
    by_id(browser, "tabs").find_element(By.CSS_SELECTOR, "[data-tab=tuning]").click()


def the_page_and_its_picture_agree(drv, k: int) -> None:
    """Issue 33: after answer k the set shown as A (best), the best the answer's
    line names and the surrogate picture's star are one set; and where that
    is not the set the answer preferred, the line and the page say why."""
    until(drv, lambda d: by_id(d, "surrogate").is_displayed() and attr(d, "surrogate", "data-k").endswith(f"-{k}"),
          f"the picture after answer {k}", 40.0)
    # one snapshot of the page (it redraws the list with every frame)
    shown_a, line, star, doubt = drv.execute_script(
        "const li = document.querySelectorAll('#answers li');"
        "return [document.querySelector('#set-a .p').textContent, li.length ? li[li.length - 1].textContent : '',"
        " document.getElementById('surrogate').dataset.best, document.getElementById('doubt').textContent];")
    assert star == shown_a, (star, shown_a)
    assert f"best {shown_a}" in line, (line, shown_a)
    head = line.split("→")[0]
    preferred = head.split("| B ")[1].strip() if "B better" in line else head.split("| B ")[0][2:].strip()
    if preferred != shown_a:
        assert "the optimizer doubts answer" in line and doubt.startswith("The optimizer doubts"), (line, doubt)


def test_a_full_15_comparison_session_by_clicking(stack, browser, tmp_path):
    open_page(browser, stack)
    until(browser, lambda d: attr(d, "progress", "data-total") == "15", "the open session shown")
    answers = ["ans-a", "ans-same", "ans-b"]
    started = time.monotonic()
    k = int(attr(browser, "progress", "data-k"))
    assert k == 0
    while k < 15:
        for which in ("a", "b"):
            ok, said = click(browser, f"apply-{which}", "apply")
            assert ok, said
            until(browser, lambda d: "active" in attr(d, f"set-{which}", "class"), f"set {which} shown on")
            time.sleep(MIN_TRIAL_S + 0.1)
        ok, said = click(browser, answers[k % 3], "answer")
        assert ok, said
        k += 1
        until(browser, lambda d: attr(d, "progress", "data-k") == str(k), f"comparison {k} answered")
        the_page_and_its_picture_agree(browser, k)
    # the surrogate after the answers, and the answered table
    until(browser, lambda d: by_id(d, "surrogate").is_displayed(), "the surrogate picture", 40.0)
    assert len(browser.find_elements(By.CSS_SELECTOR, "#answers li")) == 15
    assert "all 15 comparisons answered" in text(browser, "progress")
    ok, said = click(browser, "finish", "finish")
    assert ok, said
    until(browser, lambda d: attr(d, "progress", "data-finished") == "1", "the session finished")
    print(f"\n15 comparisons by clicking in {time.monotonic() - started:.1f} s")
    shot(browser, tmp_path, "3-session-finished")


def test_the_page_reconnects_by_itself_and_the_session_is_kept(stack, browser, tmp_path):
    open_page(browser, stack)
    until(browser, lambda d: attr(d, "progress", "data-finished") == "1", "the finished session shown")
    shown = text(browser, "progress")
    # the console dies (a network drop is the same to the page: its link goes)
    stack.procs["console"].kill()
    stack.procs["console"].wait()
    until(browser, lambda d: attr(d, "conn", "data-up") == "0", "the page sees the link gone")
    stack.restart("console")
    until(browser, lambda d: attr(d, "conn", "data-up") == "1", "the page reconnects by itself", 45.0)
    until(browser, lambda d: text(d, "progress") == shown, "the same session shown again")
    n0 = int(attr(browser, "frames", "data-count"))
    until(browser, lambda d: int(attr(d, "frames", "data-count")) > n0 + 10, "the plots live again")
    shot(browser, tmp_path, "3b-reconnected")


def test_the_estop_is_confirmed_by_both_latches_and_release_is_deliberate(stack, browser, tmp_path):
    open_page(browser, stack)
    until(browser, lambda d: attr(d, "latch-admittance", "data-latched") == "0"
          and attr(d, "latch-base_bridge", "data-latched") == "0", "both latches released at first")
    ok, said = click(browser, "estop", "estop")
    assert ok and "confirmed by admittance and base_bridge" in said, said
    until(browser, lambda d: attr(d, "latch-admittance", "data-latched") == "1"
          and attr(d, "latch-base_bridge", "data-latched") == "1", "both latches shown engaged")
    assert "confirmed by admittance and base_bridge" in text(browser, "estop-status")
    shot(browser, tmp_path, "4-estop-engaged")
    # a tap on the release is not a release
    by_id(browser, "release").click()
    assert by_id(browser, "release-hold").is_displayed()
    by_id(browser, "release-hold").click()
    time.sleep(2.0)
    assert attr(browser, "latch-admittance", "data-latched") == "1"
    # held for 1.5 s: released, both latches confirmed
    browser.execute_script("document.getElementById('last-reply').dataset.op = ''")
    ActionChains(browser).click_and_hold(by_id(browser, "release-hold")).pause(2.0).release().perform()
    ok, said = reply(browser, "release")
    assert ok and "released confirmed by admittance and base_bridge" in said, said
    until(browser, lambda d: attr(d, "latch-admittance", "data-latched") == "0"
          and attr(d, "latch-base_bridge", "data-latched") == "0", "both latches shown released")
    shot(browser, tmp_path, "5-estop-released")


def test_the_evaluation_protocol_with_nasa_tlx(stack, browser, tmp_path):
    open_page(browser, stack)
    by_id(browser, "tabs").find_element(By.CSS_SELECTOR, "[data-tab=protocol]").click()
    for el_id, v in (("p-subject", "s01"), ("p-pbo-m", "40"), ("p-pbo-d", "80")):
        by_id(browser, el_id).clear()
        by_id(browser, el_id).send_keys(v)
    ok, said = click(browser, "p-start", "protocol_start")
    assert ok, said
    until(browser, lambda d: " → " in text(d, "p-order"), "the condition order")
    order = text(browser, "p-order").split(" → ")
    assert sorted(order) == ["LT1", "LT2", "PBO"]
    for n, cond in enumerate(order):
        until(browser, lambda d: text(d, "p-current") == cond and attr(d, "p-current", "data-phase") == "walking",
              f"walking {cond}")
        ok, said = click(browser, "p-trial-done", "trial_done")
        assert ok, said
        until(browser, lambda d: attr(d, "p-current", "data-phase") == "tlx", f"NASA-TLX of {cond}")
        for k, key in enumerate(("mental", "physical", "temporal", "performance", "effort", "frustration")):
            by_id(browser, f"tlx-{key}").clear()
            by_id(browser, f"tlx-{key}").send_keys("101" if n == 0 and k == 2 else str(10 * k + n))
        if n == 0:  # 101 is refused on the page, and nothing is sent
            by_id(browser, "tlx-submit").click()
            assert "REFUSED" in text(browser, "last-reply")
            assert "bad" in attr(browser, "tlx-temporal", "class")
            by_id(browser, "tlx-temporal").clear()
            by_id(browser, "tlx-temporal").send_keys("20")
        ok, said = click(browser, "tlx-submit", "tlx")
        assert ok, said
    until(browser, lambda d: attr(d, "p-current", "data-phase") == "done", "the protocol done")
    stored = list((Path(stack.cfg.optimizer.data_dir) / "protocol").glob("s01-*.json"))
    assert len(stored) == 1
    shot(browser, tmp_path, "6-protocol-done")


def test_connected_means_the_page_knows_its_role(stack, browser):
    # CI once saw "connected" with an empty role: the pill went up when the socket
    # opened, before the console's hello said who this page is. An observer put in
    # every new document notes the role at the moment the pill says connected.
    watch = browser.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": """
      window.roleAtConnect = [];
      document.addEventListener('DOMContentLoaded', () => {
        const conn = document.getElementById('conn'), role = document.getElementById('role');
        new MutationObserver(() => { if (conn.dataset.up === '1') window.roleAtConnect.push(role.textContent); })
          .observe(conn, {attributes: true, attributeFilter: ['data-up']});
      });"""})
    try:
        for i in range(20):
            token = TOKEN if i % 2 else None
            open_page(browser, stack, token=token)
            seen = browser.execute_script("return window.roleAtConnect")
            assert seen and seen[0] == ("operator" if token else "read-only (viewer)"), (i, seen)
    finally:
        browser.execute_cdp_cmd("Page.removeScriptToEvaluateOnNewDocument", {"identifier": watch["identifier"]})


def test_a_page_without_the_token_is_read_only(stack, browser, tmp_path):
    open_page(browser, stack, token=None)
    browser.execute_script("sessionStorage.clear()")
    open_page(browser, stack, token=None)
    assert text(browser, "role").startswith("read-only")
    assert not by_id(browser, "apply-a").is_displayed() and not by_id(browser, "release").is_displayed()
    assert by_id(browser, "estop").is_displayed()
    # the server refuses it too: a hand-made request from the read-only page
    browser.execute_script("document.getElementById('last-reply').dataset.op = ''")
    browser.execute_script("""
      const ws = new WebSocket('ws://' + location.host + '/ws');
      ws.onmessage = (e) => { const m = JSON.parse(e.data);
        if (m.t === 'hello') ws.send(JSON.stringify({op: 'release', id: 1, confirm: 'release'}));
        if (m.t === 'reply') { const el = document.getElementById('last-reply');
          el.textContent = m.text; el.dataset.ok = String(m.ok); el.dataset.op = m.op; ws.close(); } };""")
    ok, said = reply(browser, "release")
    assert not ok and "read-only" in said, said
    shot(browser, tmp_path, "7-read-only")


def test_another_sites_page_cannot_open_the_console(stack):
    import asyncio

    import aiohttp

    async def attempt(origin: str) -> int:
        async with aiohttp.ClientSession() as s:
            try:
                async with s.ws_connect(url(stack).replace("/?", "/ws?"), headers={"Origin": origin}) as ws:
                    await ws.close()
                    return 101
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status

    port = stack.cfg.console.port
    assert asyncio.run(attempt("http://evil.example")) == 403
    assert asyncio.run(attempt(f"http://127.0.0.1:{port}")) == 101


def test_a_silent_controller_is_shown_unknown_not_ok(stack, browser, tmp_path):
    """Last, it stops the controller: the page must not go on showing its last "ok"."""
    open_page(browser, stack)
    until(browser, lambda d: text(d, "safety-state") in ("ok", "waiting"), "the safety state shown")
    stack.procs["admittance"].kill()
    stack.procs["admittance"].wait()
    until(browser, lambda d: text(d, "safety-state") == "no answer from the controller"
          and attr(d, "latch-admittance", "data-latched") == "", "the controller shown silent", 20.0)
    shot(browser, tmp_path, "8-controller-silent")
