"""`sleighsync explore` in a real browser: headless Chromium driven by Selenium.

The server runs as the command a user types (a subprocess on a free port of 127.0.0.1); the
test opens the page, types π into the Δφ entry where 0 was, and checks that the readout goes
from opposed to aligned headings and that the scene is drawn anew (a screenshot of the paused
scene differs). It logs the latency from the key press to the new readout, and saves a
screenshot (``SLEIGHSYNC_ARTIFACTS``, default a temporary folder; the README's is one).

Skipped only where no browser can be had: Chromium and chromedriver are Debian packages that
``make install`` / ``make test`` install with apt-get when they are missing.
"""

from __future__ import annotations

import io
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser  # headless Debian chromium; `-m "not browser"` leaves it out

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
START_TIMEOUT = 120.0  # s: a cold Numba cache compiles the engine first (~20 s on 2 cores)
UPDATE_TIMEOUT = 30.0

# Panel draws every component in its own shadow root: find elements across them
DEEP_QUERY = """
const sel = arguments[0], attr = arguments[1];
function deep(root, out) {
  root.querySelectorAll(sel).forEach(e => out.push(e));
  root.querySelectorAll('*').forEach(e => { if (e.shadowRoot) deep(e.shadowRoot, out); });
  return out;
}
const found = deep(document, []);
return attr ? found.map(e => e.getAttribute(attr)) : found;
"""


def _browser_or_skip():
    pytest.importorskip("selenium", reason="selenium is in the `dev` extra (make install)")
    pytest.importorskip("panel", reason="panel is in the `explore` extra (make install)")
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    if missing:
        pytest.skip(f"no browser: {', '.join(missing)} missing (Debian chromium and "
                    "chromium-driver; `make install` installs them where apt-get works)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server():
    """`sleighsync explore --no-browser` on a free port of 127.0.0.1; stopped with SIGINT."""
    _browser_or_skip()
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sleighsync", "explore", "--port", str(port), "--no-browser",
         "--verbose", "--dphi", "0", "--theta0", "0.5", "2.5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + START_TIMEOUT
    line = ""
    while time.monotonic() < deadline and "serving" not in line:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            pytest.fail(f"the server exited: {proc.stderr.read()}")
    assert "serving" in line, "the server did not start"
    token = line.split("?token=")[1].split()[0]  # the launch token of the printed address
    yield f"http://127.0.0.1:{port}/?token={token}", proc
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def driver(tmp_path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--window-size=1300,1800",
                 f"--user-data-dir={tmp_path / 'chromium-profile'}"):
        options.add_argument(flag)
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    d.set_page_load_timeout(60)
    yield d
    d.quit()


def _deep(driver, selector: str, attr: str | None = None) -> list:
    """Elements matching ``selector`` in the page and every shadow root (or, with ``attr``,
    their values of that attribute, read in the same script: the page redraws meanwhile)."""
    return driver.execute_script(DEEP_QUERY, selector, attr)


INNER = """
const r = arguments[0].shadowRoot, e = r && r.querySelector(arguments[1]);
return e && (arguments[2] ? e[arguments[2]] : e);
"""


def _retry(action, tries: int = 20):
    """``action()``, again when the page had just drawn its element anew (a stale element:
    Panel replaces a widget's DOM when one of its properties changes)."""
    from selenium.common.exceptions import StaleElementReferenceException

    for _ in range(tries - 1):
        try:
            return action()
        except StaleElementReferenceException:
            time.sleep(0.05)
    return action()


def _inside(driver, host: str, selector: str, prop: str | None = None):
    """The element ``selector`` in the shadow root of the widget with class ``host`` (or its
    property ``prop``, read in the same script)."""
    def find():
        for h in _deep(driver, host):
            e = _retry(lambda h=h: driver.execute_script(INNER, h, selector, prop))
            if e is not None:
                return e
        return None
    return _wait_for(find, 10.0, f"{selector} in {host}")


def _click(driver, host: str) -> None:
    _retry(lambda: _inside(driver, host, "button").click())


def _wait_for(predicate, timeout: float, what: str, poll: float = 0.02):
    """Poll ``predicate`` (bounded in time) until it returns something truthy."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll)
    pytest.fail(f"timed out after {timeout:g} s waiting for {what}")


def _relation(driver) -> str | None:
    found = _deep(driver, ".ss-relation", "data-relation")
    return found[0] if found else None


def _scene_png(driver):
    from PIL import Image

    scene = _deep(driver, ".ss-scene")[0]
    r = driver.execute_script("const b = arguments[0].getBoundingClientRect(); "
                              "return [b.left, b.top, b.right, b.bottom, "
                              "window.devicePixelRatio];", scene)
    shot = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    k = r[4]
    return shot.crop(tuple(int(v * k) for v in r[:4]))


def _artifacts() -> Path:
    """Where the screenshots go: ``SLEIGHSYNC_ARTIFACTS`` (``docs/images`` renews the README's),
    else a folder of the system's temporary directory, never the source tree."""
    d = Path(os.environ.get("SLEIGHSYNC_ARTIFACTS",
                            Path(tempfile.gettempdir()) / "sleighsync-test-artifacts"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _type(driver, host: str, text: str) -> tuple[float, float]:
    """Type ``text`` into the entry of widget ``host`` and press Enter, as a user does; the
    ``perf_counter`` and the wall clock of the Enter key."""
    from selenium.webdriver.common.keys import Keys

    def fill():
        entry = _inside(driver, host, "input")
        entry.clear()
        entry.send_keys(text)
        return entry

    entry = _retry(fill)
    pressed, wall = time.perf_counter(), time.time()
    entry.send_keys(Keys.ENTER)
    return pressed, wall


def _shown(driver, selector: str) -> int:
    """How many results the page says it has shown (its ``data-shown`` counter)."""
    found = _deep(driver, selector, "data-shown")
    return int(found[0]) if found else 0


CHANGES: list[tuple[str, float, float]] = []  # (what, wall clock of Enter, of the result)


def _change(driver, host: str, text: str, selector: str = ".ss-updated") -> float:
    """Type a new value and wait for the page to show the result; the latency [s] from the
    Enter key to the new result in the page (the browser's whole round trip)."""
    before = _shown(driver, selector)
    pressed, wall = _type(driver, host, text)
    _wait_for(lambda: _shown(driver, selector) > before, UPDATE_TIMEOUT,
              f"the page to show {host} = {text}")
    latency = time.perf_counter() - pressed
    CHANGES.append((f"{host[4:]} = {text}", wall, wall + latency))
    return latency


def _legs(err: str) -> None:
    """Split each change's latency into browser -> server, server, server -> browser, from
    the server's log lines (``--verbose``: when a result was applied, how long after the
    change reached the server); the clocks are this machine's one clock."""
    import datetime as dt
    import re

    applied = []
    for m in re.finditer(r"^(\S+ \S+) sleighsync.explore: (\w+) #\d+ ok: (\d+) ms", err, re.M):
        t = dt.datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
        applied.append((m.group(2), t - int(m.group(3)) / 1e3, t))
    for what, enter, seen in CHANGES:
        kind = "fig5" if what.startswith("B") else "run"
        cands = [(r, a) for k, r, a in applied if k == kind and r >= enter - 0.01]
        if cands:
            r, a = min(cands)
            log.info("%s: browser -> server %.0f ms, server %.0f ms, server -> page %.0f ms",
                     what, 1e3 * (r - enter), 1e3 * (a - r), 1e3 * (seen - a))


def _scene_changed(driver, before):
    import numpy as np

    def changed():
        after = np.asarray(_scene_png(driver), dtype=int)
        if after.shape != before.shape:
            return None
        diff = np.abs(after - before).sum(axis=2) > 30
        return diff.mean() > 0.002 and float(diff.mean())  # 0.2 % of the pixels at least
    return _wait_for(changed, 10.0, "the scene to be drawn anew", poll=0.2)


@pytest.mark.slow
def test_dphi_from_zero_to_pi_in_the_browser(server, driver):
    import numpy as np

    url, proc = server
    t0 = time.perf_counter()
    driver.get(url)
    assert _wait_for(lambda: _relation(driver), START_TIMEOUT, "the first readout") == "opposed"
    log.info("page with its first readout after %.2f s", time.perf_counter() - t0)
    _wait_for(lambda: _shown(driver, ".ss-fig5-done"), START_TIMEOUT, "the first Fig. 5")
    console = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert not console, f"errors in the browser console: {console}"

    # dphi 0 -> pi while the scene animates: the headings go from opposed to aligned
    latency = _change(driver, ".ss-dphi", "pi")
    assert _relation(driver) == "aligned"
    assert float(_deep(driver, ".ss-updated", "data-dphi")[0]) == pytest.approx(np.pi, abs=1e-9)
    log.info("dphi 0 -> pi, animating: %.0f ms from the Enter key to the new readout",
             1e3 * latency)

    # a parameter other than dphi refreshes the Fig. 5 panel too (in the background)
    for value in ("0.8", "1"):
        latency = _change(driver, ".ss-B", value, ".ss-fig5-done")
        log.info("B = %s: %.2f s from the Enter key to the new Fig. 5 panel", value, latency)

    # paused, only a new run can change the scene: it must be drawn anew for each change
    _click(driver, ".ss-play")
    _wait_for(lambda: "play" in _inside(driver, ".ss-play", "button", "textContent"), 5.0,
              "the animation to pause")  # the button is drawn anew with its new label
    time.sleep(0.5)  # a frame already on its way
    for text, relation in (("0", "opposed"), ("pi", "aligned")):
        before = np.asarray(_scene_png(driver), dtype=int)
        latency = _change(driver, ".ss-dphi", text)
        assert _relation(driver) == relation
        frac = _scene_changed(driver, before)
        log.info("dphi -> %s, paused: %.0f ms from the Enter key to the new readout; %.1f %% "
                 "of the scene's pixels changed", text, 1e3 * latency, 100 * frac)

    _click(driver, ".ss-play")  # animate again for the picture
    time.sleep(1.0)
    path = _artifacts() / "explore.png"
    driver.save_screenshot(str(path))
    log.info("screenshot: %s", path)

    proc.send_signal(signal.SIGINT)  # Ctrl-C stops the server cleanly
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stopped" in out and "Traceback" not in err
    for line in err.splitlines():
        if " ms from the change to the page" in line:
            log.info("server: %s", line.split(": ", 1)[1])
    _legs(err)


# one look at the page: the readout's relation and, per plot, the rows of its data and
# whether its axes span them, read in one script (both of one moment). A data range
# (DataRange1d) is computed when the browser draws the plot: a range that spans the data says
# the plot has been drawn with it; rows -1: the page has no such source
SNAPSHOT = DEEP_QUERY.replace("return attr ?", "const rel = attr ?") + """
const plots = {};
for (const doc of (window.Bokeh && window.Bokeh.documents) || []) {
  for (const [fig, src] of arguments[2]) {
    const f = doc.get_model_by_name(fig), s = doc.get_model_by_name(src);
    if (!f || !s) continue;
    const y = Array.from(s.data.get ? s.data.get("y") : s.data["y"]);
    const lo = Math.min(...y), hi = Math.max(...y), r = f.y_range;
    plots[fig] = [y.length, y.length > 0 && r.start <= lo && r.end >= hi];
  }
}
return [rel.length ? rel[0] : null, plots];
"""
PLOTS = [["ss-u-plot", "ss-u-1"], ["ss-theta-plot", "ss-theta-1"],
         ["ss-cycle-plot", "ss-cycle-1"]]


@pytest.mark.slow
def test_the_readout_and_the_plots_arrive_together(server, driver):
    """Issue #28: the readout arrived seconds before the plots (empty axes). In the first look
    at the page in which the readout shows a relation, every plot has its data and has been
    drawn with it. The page starts at Δφ = 0, where the platform comes to rest: its panel
    says so, and the screenshot of that (``explore-dphi0.png``) is one of the issue's."""
    url, proc = server
    driver.get(url)
    deadline = time.monotonic() + START_TIMEOUT
    looks = []
    while time.monotonic() < deadline:
        looks.append((time.monotonic(), *driver.execute_script(
            SNAPSHOT, ".ss-relation", "data-relation", PLOTS)))
        if looks[-1][1] is not None and all(d for _, d in looks[-1][2].values()):
            break
        time.sleep(0.02)
    first = next((k for k, look in enumerate(looks) if look[1] is not None), None)
    assert first is not None, f"no readout after {len(looks)} looks"
    t, relation, plots = looks[first]
    log.info("readout first seen in look %d with the plots %s; all drawn %.2f s later",
             first, plots, looks[-1][0] - t)
    assert relation == "opposed"
    assert plots.keys() == {fig for fig, _ in PLOTS}, plots
    late = [fig for fig, (rows, drawn) in plots.items() if not (rows and drawn)]
    assert not late, f"the readout is shown while these plots are not drawn with data: {late}"
    rest = driver.execute_script(
        "for (const doc of Bokeh.documents) { const m = doc.get_model_by_name(arguments[0]);"
        " if (m) return m.visible; } return null;", "ss-platform-rest")
    assert rest is True  # Δφ = 0: the platform is at rest, its panel says so
    _wait_for(lambda: _shown(driver, ".ss-fig5-done"), START_TIMEOUT, "the first Fig. 5")
    time.sleep(1.0)  # the scene animates a few frames for the picture
    driver.save_screenshot(str(_artifacts() / "explore-dphi0.png"))


EVIL_PAGE = """<!doctype html><title>loading</title>
<p>a page of another site that tries to make the explorer compute</p>
<img id="img" src="{url}">
<iframe id="frame" src="{url}" width="400" height="300"></iframe>
<script>
const done = new Set();
function mark(what) {{ done.add(what); if (done.size === 3) document.title = "done"; }}
document.getElementById("img").onerror = () => mark("img");
document.getElementById("img").onload = () => mark("img");
document.getElementById("frame").onload = () => mark("frame");
fetch("{url}", {{mode: "no-cors"}}).then(() => mark("fetch"), () => mark("fetch"));
</script>"""


@pytest.fixture
def evil_site(tmp_path):
    """Another site on this machine: ``http://localhost:PORT/`` (the explorer is reached as
    127.0.0.1, another host, so the browser calls its requests cross-site)."""
    import functools
    import http.server
    import threading

    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    handler.log_message = lambda *a: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield tmp_path, f"http://localhost:{httpd.server_address[1]}/"
    httpd.shutdown()
    httpd.server_close()


@pytest.mark.slow
def test_another_site_cannot_make_the_explorer_compute(server, driver, evil_site):
    """Issue #29 defect 7 in a real browser: a page of another site loads the explorer as an
    image, in a frame and with fetch, even with the launch token in the address. Each request
    is refused (403: the server warns once per reason) and no run starts; the explorer's own
    page, opened next in a tab of its own, computes as always; closing that tab leaves no
    traceback on the server (issue #28)."""
    url, proc = server
    folder, site = evil_site
    (folder / "evil.html").write_text(EVIL_PAGE.format(url=url))
    driver.get(site + "evil.html")
    _wait_for(lambda: driver.title == "done", 30, "the foreign page's three requests")
    frame = driver.find_element("id", "frame")
    driver.switch_to.frame(frame)
    assert not _deep(driver, ".ss-readout")  # the frame shows no explorer
    driver.switch_to.default_content()

    first = driver.current_window_handle
    driver.switch_to.new_window("tab")
    driver.get(url)
    assert _wait_for(lambda: _relation(driver), START_TIMEOUT, "the first readout")
    _wait_for(lambda: _shown(driver, ".ss-fig5-done"), START_TIMEOUT, "the first Fig. 5")
    driver.close()  # the explorer's tab, while its scene animates
    driver.switch_to.window(first)
    time.sleep(3.0)  # the session outlives its tab: its updates would have met the closed socket
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    refused = [line for line in err.splitlines() if "sleighsync explore: refused GET" in line]
    assert any("Sec-Fetch-Dest image" in line for line in refused), err
    assert any("Sec-Fetch-Dest iframe" in line for line in refused), err
    assert any("Sec-Fetch-Dest empty" in line or "Origin" in line for line in refused), err
    runs = [line for line in err.splitlines() if " ms from the change to the page" in line]
    assert len([line for line in runs if "run #" in line]) == 1  # the own page's, only
    assert "Traceback" not in err and "WebSocketClosedError" not in err, err
