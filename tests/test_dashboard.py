"""The live simulator in a real headless browser (Debian's chromium + chromedriver, Selenium).

A real ``formationlab dashboard`` server runs on loopback; the page is driven the way a user's
browser drives it: values set on the page's widgets are sent to the server by Bokeh's own
client, and what the tests read is what the page shows. Screenshots for docs/dashboard.md are
written by these tests (``FORMATIONLAB_SCREENSHOTS=docs/img`` to refresh them).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A dashboard on loopback, opening the door crossing with a little latency."""
    work = tmp_path_factory.mktemp("work")
    scenario = work / "door.yaml"
    import formationlab as fl

    data = (
        fl.get_scenario("door-crossing")
        .with_overrides({"comms.latency_own": 0.05, "comms.latency_neighbour": 0.05})
        .resolved()
    )
    scenario.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    port = _free_port()
    started = time.perf_counter()
    log = work / "server.log"  # a file, not a pipe: a full pipe would stall the server
    with log.open("w") as sink:
        proc = subprocess.Popen(
            [sys.executable, "-m", "formationlab", "dashboard", str(scenario), "--port",
             str(port), "--no-browser", "--workdir", str(work)],
            stdout=sink, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
    url = None
    while url is None and time.perf_counter() - started < 120:
        if proc.poll() is not None:
            raise RuntimeError(log.read_text())
        for line in log.read_text().splitlines():
            if line.startswith("formationlab dashboard: "):
                url = line.split(": ", 1)[1].strip()
        time.sleep(0.1)
    assert url == f"http://127.0.0.1:{port}/"
    yield {"url": url, "proc": proc, "work": work, "port": port, "started": started}
    proc.terminate()
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        # seen once in CI (Dec 17): say where it was (faulthandler on SIGUSR1), then stop it
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2.0)
        proc.kill()
        proc.wait(20)
        warnings.warn(
            "the dashboard server did not stop within 20 s of SIGTERM; its log ends:\n"
            + log.read_text()[-6000:],
            stacklevel=1,
        )


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1600,1150"):  # fmt: skip
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


@pytest.fixture
def page(server):
    driver = _browser()
    yield driver
    driver.quit()


# Bokeh's client keeps every model of the page; the widgets carry css classes named after the
# scenario path they control (fl-law-kf for law.kf), set by formationlab.dashboard.app.
_FIND = """
const cls = arguments[0];
const has = (x) => x.css_classes && x.css_classes.includes(cls);
function within(x) {  // the parameter tab in view first: hidden tabs keep stale copies
  if (has(x)) return x;
  for (const c of (x.children || [])) {
    const f = within(Array.isArray(c) ? c[0] : c);
    if (f) return f;
  }
  return x.child ? within(x.child) : null;
}
function find() {
  for (const doc of Bokeh.documents) for (const x of doc.all_models) {
    if (x.css_classes && x.css_classes.includes('fl-params') && x.tabs.length) {
      const f = within(x.tabs[x.active].child);
      if (f) return f;
    }
  }
  for (const doc of Bokeh.documents) for (const x of doc.all_models) if (has(x)) return x;
  return null;
}
const m = find();
if (m !== null) { return m; }
return null;"""


def _wait(condition, timeout=60.0, every=0.2):
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        value = condition()
        if value:
            return value
        time.sleep(every)
    raise AssertionError("timed out")


def _open(driver, url):
    driver.get(url)
    _wait(lambda: driver.execute_script("return window.Bokeh && Bokeh.documents.length > 0 && "
                                        "Bokeh.documents[0].all_models.size > 10"))  # fmt: skip
    return driver


def _text(driver, cls: str) -> str:
    """What a pane shows, as plain text (tags dropped, entities decoded)."""
    import html
    import re

    raw = driver.execute_script(_FIND.replace("return m;", "return m.text;"), cls) or ""
    return html.unescape(re.sub(r"<[^>]+>", "", html.unescape(raw)))


def _reveal(driver, cls: str) -> None:
    """Show the parameter tab that holds control ``cls`` (fl-comms-latency-own: comms); a tab
    is built when first shown, and only the tab in view takes input."""
    from formationlab.dashboard.app import PARAMETER_TABS
    from formationlab.scenario import Scenario

    section = cls.removeprefix("fl-").split("-")[0]
    if section not in Scenario.model_fields:
        return  # not a parameter: always on the page
    title = PARAMETER_TABS.get(section, section)
    show = _FIND.replace(
        "return m;",
        "const k = m.tabs.findIndex((t) => t.title === arguments[1]);"
        "if (m.active !== k) m.active = k; return k;",
    )
    assert driver.execute_script(show, "fl-params", title) >= 0, title
    inside = (
        """
const tabs = (() => {"""
        + _FIND
        + """})();
const want = arguments[1], title = arguments[2];
function holds(x) {
  if (x.css_classes && x.css_classes.includes(want)) return true;
  return (x.children || []).some((c) => holds(Array.isArray(c) ? c[0] : c));
}
return tabs.tabs[tabs.active].title === title && holds(tabs.tabs[tabs.active].child);"""
    )
    _wait(lambda: driver.execute_script(inside, "fl-params", cls, title), timeout=10, every=0.05)


def _set(driver, cls: str, value) -> None:
    _reveal(driver, cls)
    done = driver.execute_script(
        _FIND.replace("return m;", "m.value = arguments[1]; return true;"), cls, value
    )
    assert done, cls


def _click(driver, cls: str) -> None:
    # a button press, the event Bokeh's client sends when the button is clicked
    done = driver.execute_script(
        _FIND.replace(
            "return m;",
            'm.trigger_event(new (Bokeh.require("core/bokeh_events").ButtonClick)()); return true;',
        ),
        cls,
    )
    assert done, cls


def _sim_time(driver) -> float:
    return _time_in(_text(driver, "fl-status"))


def _time_in(status: str) -> float:
    """The simulated time a status line shows (-1 if none)."""
    return float(status.split("t = ")[1].split(" s")[0]) if "t = " in status else -1.0


def _severe(driver) -> list[str]:
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def _shoot(driver, name: str) -> None:
    folder = os.environ.get("FORMATIONLAB_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(Path(folder) / name))


def test_the_page_loads_plays_and_the_first_frame_comes_quickly(server, page):
    _open(page, server["url"])
    assert "paused" in _text(page, "fl-status") and _sim_time(page) == 0.0
    # the verdict comes from the predictor process, after the page (not in the server's
    # thread while it builds the page)
    _wait(lambda: "predicted: converges" in _text(page, "fl-verdict"), timeout=30, every=0.05)
    _click(page, "fl-play")
    _wait(lambda: _sim_time(page) > 0.5)
    t0, w0 = _sim_time(page), time.perf_counter()
    time.sleep(2.0)
    rate = (_sim_time(page) - t0) / (time.perf_counter() - w0)
    assert 0.5 < rate < 1.5, rate  # 1× real time
    _shoot(page, "dashboard-door.png")
    # the plots in tabs are made when first shown: heading and speed is not on the page
    # until its tab is, then draws every robot's series
    titles = (
        "const out = []; for (const d of Bokeh.documents) for (const m of d.all_models)"
        " if (m.type === 'Figure' && m.title) out.push(m.title.text); return out;"
    )
    assert not any(t.startswith("heading") for t in page.execute_script(titles))
    assert "final_error_m" in _text(page, "fl-metrics")
    show = _FIND.replace("return m;", "m.active = 1; return m.tabs[1].title;")
    assert page.execute_script(show, "fl-plots") == "heading and speed"
    _wait(lambda: any(t.startswith("heading") for t in page.execute_script(titles)))
    drawn = (
        "for (const d of Bokeh.documents) for (const m of d.all_models)"
        " if (m.type === 'ColumnDataSource' && m.data && 'th0' in m.data) return m.data.t.length;"
        " return 0;"
    )
    _wait(lambda: page.execute_script(drawn) > 3)
    assert _severe(page) == []


def test_a_gain_change_updates_the_verdict_and_the_running_simulation(server, page):
    _open(page, server["url"])
    # 2× leaves the run 47 s of wall time for the three changes: at 10× a loaded machine
    # once set the third after the 95 s run had ended (CI, Dec 17)
    _set(page, "fl-speed", "2×")
    _click(page, "fl-play")
    _wait(lambda: _sim_time(page) > 1.0)
    _set(page, "fl-comms-latency-own", 0.25)
    _set(page, "fl-comms-latency-neighbour", 0.25)
    _set(page, "fl-law-kf", 4.0)
    _wait(lambda: "predicted: diverges" in _text(page, "fl-verdict"))
    # the searched critical values come last, beside the frames (a few seconds on a quiet
    # machine; a loaded one took over a minute)
    _wait(lambda: "critical: T*: none converges · τ* = " in _text(page, "fl-verdict"), 240)
    assert "responsible: latency" in _text(page, "fl-verdict")
    # the frames drawn now were computed with all three changes (their 'gen' column), and the
    # page tells the server which frame it has painted (the flow control's PaintedFrame)
    robots = "for (const d of Bokeh.documents) for (const m of d.all_models) if (m.type === "
    _wait(lambda: page.execute_script(robots + "'ColumnDataSource' && m.data && 'gen' in m.data)"
                                      " return m.data.gen[0] >= 3; return false;"))  # fmt: skip
    painted = page.execute_script(
        "for (const d of Bokeh.documents) for (const m of d.all_models)"
        " if (m.type.endsWith('PaintedFrame')) return m.seq; return 0;"
    )
    assert painted > 0
    changed_at = _sim_time(page)
    # the run diverges as predicted, and stops where it did (~6 s after the changes)
    _wait(lambda: "diverged" in _text(page, "fl-status"))
    assert 1.0 < _sim_time(page) < 90.0, _text(page, "fl-status")
    assert "responsible: latency" in _text(page, "fl-verdict") and changed_at > 1.0
    _shoot(page, "dashboard-diverges.png")
    assert _severe(page) == []


def test_a_bad_yaml_shows_its_error_on_the_page(server, page):
    _open(page, server["url"])
    _set(page, "fl-yaml", "law:\n  kg: -1\n")
    _click(page, "fl-load-yaml")
    _wait(lambda: "law.kg: got -1" in _text(page, "fl-yaml-error"))
    assert "a gain > 0" in _text(page, "fl-yaml-error")
    _set(page, "fl-yaml", "law: {kg: 1}\nlaw: {kg: 2}\n")
    _click(page, "fl-load-yaml")
    _wait(lambda: "second 'law'" in _text(page, "fl-yaml-error"))
    _set(page, "fl-law-kg", -3.0)  # a bad control value: refused, shown, nothing changes
    _wait(lambda: "a gain > 0" in _text(page, "fl-message"))
    assert _severe(page) == []


def test_save_then_the_command_line_gives_the_same_trajectory(server, page, tmp_path):
    import formationlab as fl

    _open(page, server["url"])
    _click(page, "fl-step")
    _wait(lambda: _sim_time(page) > 0.0)
    _set(page, "fl-law-kf", 1.2)
    _set(page, "fl-speed", "as fast as possible")
    _click(page, "fl-play")
    _wait(lambda: "finished" in _text(page, "fl-status"), timeout=120)
    # the saved YAML, as the download button gets it from the server
    saved = page.execute_script(_FIND.replace("return m;", "return m.data || m.label;"), "fl-save")
    assert saved is not None
    data = _download(server, page)
    path = tmp_path / "saved.yaml"
    path.write_text(data, encoding="utf-8")
    scenario = yaml.safe_load(data)
    assert scenario["events"] and scenario["events"][0]["set"] == {"law.kf": 1.2}
    result = fl.simulate(fl.load_scenario(path))
    shown = _download_trajectory(page, data, tmp_path)
    np.testing.assert_array_equal(result.log, shown.log)


def _fetch(page, cls: str, timeout: float = 60.0) -> bytes:
    """The file a download button hands over: a click asks the server for it (Panel's
    FileDownload counts clicks), which sends it back base64-encoded in the widget's data."""
    import base64

    page.execute_script(_FIND.replace("return m;", "m.data = null; return true;"), cls)
    page.execute_script(_FIND.replace("return m;", "m.clicks = m.clicks + 1; return true;"), cls)
    data = _wait(lambda: page.execute_script(_FIND.replace("return m;", "return m.data;"), cls),
                 timeout=timeout)  # fmt: skip
    return base64.b64decode(data.split(",", 1)[1])


def _download(server, page) -> str:
    return _fetch(page, "fl-save").decode("utf-8")


def _download_trajectory(page, saved_yaml: str, tmp_path):
    import formationlab as fl

    folder = tmp_path / "shown"
    folder.mkdir()
    (folder / "trajectory.parquet").write_bytes(_fetch(page, "fl-save-traj"))
    (folder / "scenario.yaml").write_text(saved_yaml, encoding="utf-8")
    return fl.SimulationResult.load(folder)


def test_two_tabs_are_independent(server, page):
    other = _browser()
    try:
        _open(page, server["url"])
        _open(other, server["url"])
        _set(page, "fl-law-kf", 3.0)
        _click(page, "fl-play")
        _wait(lambda: _sim_time(page) > 0.5)
        assert _sim_time(other) == 0.0
        assert json.loads(json.dumps(_text(other, "fl-status"))).count("paused") == 1
        other_kf = other.execute_script(_FIND.replace("return m;", "return m.value;"),
                                        "fl-law-kf")  # fmt: skip
        assert other_kf == 0.5
    finally:
        other.quit()


def test_the_server_survives_malformed_messages_and_twenty_sessions(server):
    """Raw websocket clients (not the page): garbage, a message of the wrong shape, a value
    of the wrong type for a widget; then twenty sessions at once; the server answers all."""
    import asyncio

    from bokeh.client import pull_session

    port = server["port"]
    url = server["url"]

    async def garbage() -> None:
        from tornado.websocket import websocket_connect

        for payload in ("not json", '{"msgtype": "PATCH-DOC"}', "\x00\xff" * 50, "[]"):
            try:
                ws = await websocket_connect(f"ws://127.0.0.1:{port}/ws")
                await ws.write_message(payload)
                await asyncio.wait_for(ws.read_message(), 2)
                ws.close()
            except Exception:  # the server may close the connection: that is the point
                pass

    asyncio.run(garbage())
    sessions = []
    for _ in range(20):
        s = pull_session(url=url)
        sessions.append(s)
    # a client that sets a widget to a value of the wrong type: Bokeh refuses it server-side
    doc = sessions[0].document
    widget = next(m for m in doc.models if "fl-law-kf" in (getattr(m, "css_classes", None) or []))
    with pytest.raises(ValueError):
        widget.value = "not a number"
    for s in sessions:
        s.close()
    assert server["proc"].poll() is None
    with socket.create_connection(("127.0.0.1", port), timeout=5):
        pass
    driver = _browser()
    try:
        _open(driver, url)
        assert "paused" in _text(driver, "fl-status")
    finally:
        driver.quit()


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.parametrize("how", ["terminate", "kill"])
def test_the_predictor_process_ends_with_the_server(tmp_path, how):
    """Verdicts are computed in a child process; it must not outlive a terminated or killed
    server (it holds the scenarios' compiled forms)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "formationlab", "dashboard", "line-forward", "--port",
         str(_free_port()), "--no-browser", "--workdir", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        children = _wait(lambda: _children(proc.pid), timeout=60)  # it starts after 3 s
    finally:
        getattr(proc, how)()
        proc.wait(20)
    _wait(lambda: not any(Path(f"/proc/{c}").exists() for c in children), timeout=10, every=0.1)


def test_a_robot_knocked_out_on_the_page_stops_and_the_team_goes_on(server, page):
    _open(page, server["url"])
    _set(page, "fl-speed", "10×")
    _click(page, "fl-play")
    _wait(lambda: _sim_time(page) > 2.0)
    _click(page, "fl-fail-stop")  # the last robot (5) by default
    _wait(lambda: "robot 5 stops at t = " in _text(page, "fl-message"))
    stopped = _sim_time(page)
    _wait(lambda: _sim_time(page) > stopped + 3.0)
    # the frames drawn now come after the failure (their "gen" column counts it)
    slots = "for (const d of Bokeh.documents) for (const m of d.all_models) if (m.type === "
    _wait(lambda: page.execute_script(slots + "'ColumnDataSource' && m.data && 'gen' in m.data)"
                                      " return m.data.gen[0] >= 1; return false;"))  # fmt: skip
    assert "diverged" not in _text(page, "fl-status")
    assert _severe(page) == []


# ----------------------------------------------------------------------- the page's policies
# (without a browser: the app driven by hand, as tests/test_dashboard_app.py does)


def _by_hand(tmp_path, scenario="line-forward"):
    from formationlab.dashboard.app import DashboardApp

    app = DashboardApp(scenario, workdir=tmp_path)
    app.playing = True  # no server here: frames are called by hand
    app._last_wall = time.perf_counter()
    return app


def test_a_change_while_playing_is_answered_by_a_frame_at_once(tmp_path):
    """The first frame computed with a change goes out with the change, even when the
    browser has IN_FLIGHT frames unpainted (the flow control holds the others)."""
    from formationlab.dashboard.app import IN_FLIGHT

    app = _by_hand(tmp_path)
    for _ in range(IN_FLIGHT + 3):
        time.sleep(0.02)
        app.frame()
    assert app._sent == IN_FLIGHT  # held: the browser has painted none
    tick = app.session.tick
    app.change("law.kf", 1.5)
    assert app._sent == IN_FLIGHT + 1
    assert app.robot_src.data["gen"][0] == 1  # computed with the change
    assert app.session.tick > tick  # ... at least one tick of it
    assert app.session.scenario_data()["events"][-1]["set"] == {"law.kf": 1.5}
    paused = _by_hand(tmp_path)
    paused.playing = False
    paused.change("law.kf", 1.5)  # paused: nothing runs until play or step
    assert paused._sent == 0 and paused.session.tick == 0


def test_the_frame_answering_a_change_runs_one_tick_logged_or_not(tmp_path):
    """The team is drawn where it stands at every tick, logged or not: with a row every 10th
    tick (large-team logs so), the frame that answers a change runs the one tick that takes
    it, and draws the team after it (a tick ahead of the clock)."""
    import formationlab as fl

    app = _by_hand(tmp_path, fl.get_scenario("line-forward").with_overrides(
        {"integration.log_every": 10}))  # fmt: skip
    app.speed = 0.1  # a tick owed per 0.1 s: the change's own compile owes none
    app.step()  # tick 0, a logged row
    app._take(app.session.advance(3))  # ticks 1-3: none logged
    app._last_wall = time.perf_counter()  # no tick owed
    app.change("law.kf", 1.5)
    assert app.session.tick == 5  # ran tick 4 (not logged) with the change
    assert app.robot_src.data["gen"][0] == 1
    np.testing.assert_array_equal(
        app.robot_src.data["x"], app.session.pose().body[:, 0].astype(np.float32)
    )
    assert app._owed_ticks < 0  # ahead of the clock: the next frames owe it back


def test_a_slow_browser_gets_fewer_frames_ahead(tmp_path):
    """Frames allowed unpainted: IN_FLIGHT while the browser paints quickly, 2 when a frame
    takes it ~0.1 s (a large team): the change's frame then waits behind fewer frames."""
    from formationlab.dashboard.app import IN_FLIGHT

    app = _by_hand(tmp_path)
    now = 100.0
    assert app._in_flight(now) == IN_FLIGHT  # nothing painted yet: not known
    for k in range(1, 8):  # a frame painted every 20 ms
        app.painted.seq = k
        now += 0.02
        limit = app._in_flight(now)
    assert limit == IN_FLIGHT
    for k in range(8, 20):  # every 120 ms
        app.painted.seq = k
        now += 0.12
        limit = app._in_flight(now)
    assert limit == 2
    assert app._paint_s == pytest.approx(0.12, rel=0.05)


def test_a_frame_sends_only_what_moves_once_the_team_is_drawn(tmp_path):
    """The robots' numbers and colours go to the page once; each frame after carries their
    positions, headings and counters only (the columns of its ColumnDataChanged event)."""
    from bokeh.document import Document
    from bokeh.document.events import ColumnDataChangedEvent

    app = _by_hand(tmp_path)
    doc = Document()
    doc.add_root(app.robot_src)
    events = []
    doc.on_change(lambda event: events.append(event))
    app.step()
    app.step()
    assert list(app.robot_src.data["label"]) == ["1", "2", "3", "4", "5"]
    moved = [e for e in events if isinstance(e, ColumnDataChangedEvent)]
    assert moved and set(moved[-1].cols) == {"x", "y", "hx", "hy", "seq", "gen"}
    np.testing.assert_allclose(app.robot_src.data["x"], app.session.pose().body[:, 0], rtol=1e-6)
    assert app.robot_src.data["x"].dtype == np.float32  # drawn, never computed with


def _state(app) -> str:
    s = app.session
    return f"{app.message.object!r} tick {s.tick} finished {s.finished} owed {app._owed_ticks}"


def test_frames_go_on_after_a_change_answered_ahead_of_the_clock(tmp_path):
    """The frame answering a change runs a tick ahead of the clock: the next frames run
    nothing until the clock catches up, then go on (they used to ask the session for a
    negative number of ticks, which it refused: the page paused itself, 4fdb38b)."""
    import formationlab as fl

    app = _by_hand(tmp_path, fl.get_scenario("line-forward").with_overrides(
        {"integration.log_every": 20}))  # fmt: skip
    app._show_verdict = lambda **_: None  # computed elsewhere on a server (it takes a while)
    app.speed = 0.1  # a tick owed per 0.1 s: the change's own compile owes none
    app.step()  # tick 0, a logged row
    for _ in range(5):
        app._last_wall, app._owed_ticks = time.perf_counter(), 0.0  # no tick owed
        app.change("law.kf", 1.5)  # answered at once: a tick ahead
        assert app._owed_ticks < 0
        tick, sent = app.session.tick, app._sent
        app._owed_ticks -= 2.0  # as if it had run 2 more ticks ahead
        app.frame()  # still ahead: nothing runs
        assert app.playing and not app.message.visible, _state(app)
        assert app.session.tick == tick
        for _ in range(200):  # ... until the clock has caught up (~0.3 s), then on,
            time.sleep(0.02)  # drawn
            app.frame()
            assert app.playing and not app.message.visible, _state(app)
            if app._sent > sent:
                break
        assert app.session.tick > tick and app._sent > sent, _state(app)
        assert app._owed_ticks >= 0
        app.painted.seq = app._sent  # the browser paints them


def test_a_due_answer_goes_out_despite_the_flow_control(tmp_path):
    """On a server a change marks its answer due; the next frame sends it even though the
    browser has IN_FLIGHT frames unpainted (and holds the frames after it again)."""
    from formationlab.dashboard.app import IN_FLIGHT

    app = _by_hand(tmp_path)
    for _ in range(IN_FLIGHT + 3):
        time.sleep(0.02)
        app.frame()
    assert app._sent == IN_FLIGHT  # held: the browser has painted none
    app.session.set("law.kf", 1.5)
    app._changes += 1
    app._answer_due = True  # what change() does on a server
    time.sleep(0.02)
    app.frame()
    assert app._sent == IN_FLIGHT + 1 and not app._answer_due
    assert app.robot_src.data["gen"][0] == 1
    time.sleep(0.02)
    app.frame()
    assert app._sent == IN_FLIGHT + 1  # held again


def test_the_partial_update_keeps_every_column_the_same_length(tmp_path):
    """Frames replace the moving columns only; the robots' source keeps every column as
    long as the team (after changes, a robot gone, and a team of another size loaded)."""

    def lengths(app):
        data = app.robot_src.data
        sizes = {name: len(column) for name, column in data.items()}
        assert set(sizes.values()) == {app.session.loaded.n_robots}, sizes
        assert len(app.slot_src.data["x"]) == len(app.slot_src.data["y"]) == sizes["x"]
        links = {len(column) for column in app.edge_src.data.values()}
        assert len(links) == 1 and set(app.edge_src.data) == {"x0", "y0", "x1", "y1"}

    app = _by_hand(tmp_path)
    app._show_verdict = lambda **_: None
    app.step()
    lengths(app)
    for k in range(5):
        app.change("law.kf", 1.0 + 0.1 * k)
        lengths(app)
    app.fail(5, "vanish")
    for _ in range(3):
        app.step()
    lengths(app)
    edges = len(app.edge_src.data["x0"])
    assert 0 < edges < len(app.edges)  # the robot gone has no links
    app.load("large-team")  # 200 robots: the source is replaced whole
    app._show_verdict = lambda **_: None
    app.step()
    lengths(app)
    assert list(app.robot_src.data["label"][:2]) == ["1", "2"]


def test_frames_keep_coming_after_many_changes_in_a_real_browser(server, page):
    """A scenario logging every 20th tick (as large-team logs every 10th: each change's frame
    runs ahead of the clock), twenty changes while it plays at 1x: each one's frame comes,
    the page goes on playing, and nothing is reported wrong."""
    import formationlab as fl

    _open(page, server["url"])
    long_run = fl.get_scenario("line-forward").with_overrides(
        {"integration.duration": 600.0, "integration.log_every": 20}
    )
    _click(page, "fl-step")  # t = 0.01: the load below is seen when t is 0 again
    _wait(lambda: _sim_time(page) > 0.0)
    _set(page, "fl-yaml", yaml.safe_dump(long_run.resolved(), sort_keys=False))
    _click(page, "fl-load-yaml")
    _wait(lambda: _sim_time(page) == 0.0)
    _click(page, "fl-play")
    _wait(lambda: _sim_time(page) > 0.5)
    _reveal(page, "fl-comms-latency-own")
    answered = """
const done = arguments[arguments.length - 1];
let robots = null, control = null;
for (const doc of Bokeh.documents) for (const m of doc.all_models) {
  if (m.type === 'ColumnDataSource' && m.data && 'label' in m.data) robots = m;
  if (m.css_classes && m.css_classes.includes('fl-comms-latency-own')) control = m;
}
const gen = robots.data.gen[0], t0 = performance.now();
robots.connect(robots.properties.data.change, () => {
  if (robots.data.gen[0] > gen) done(performance.now() - t0);
});
control.value = arguments[0];
setTimeout(() => done(null), 10000);"""
    page.set_script_timeout(30)
    waits = []
    for k in range(20):
        waits.append(page.execute_async_script(answered, 0.2 + 0.05 * (k % 2)))
        time.sleep(0.05 * (k % 4))  # at different phases of the logged rows
    assert None not in waits, waits
    assert "playing" in _text(page, "fl-status"), _text(page, "fl-status")
    t0 = _sim_time(page)
    _wait(lambda: _sim_time(page) > t0 + 1.0, timeout=30)
    assert "error" not in _text(page, "fl-message")
    assert _severe(page) == []


def test_the_frame_answering_a_change_carries_the_team_only(tmp_path):
    """The answer to a change is the team drawn with it, at once; the metrics (tens to
    hundreds of ms for a long run of 200 robots) and the series wait for the next frame."""
    app = _by_hand(tmp_path)
    app._show_verdict = lambda **_: None
    time.sleep(0.02)
    app.frame()
    app.painted.seq = app._sent
    app._metrics_due = 0.0  # the metrics are due
    app.metrics.object = "not yet"
    series = len(app.err_src.data["t"])
    app._series_at = 0.0  # ... and so are the series
    app.change("law.kf", 1.5)
    assert app.robot_src.data["gen"][0] == 1  # the answer is out
    assert app.metrics.object == "not yet" and len(app.err_src.data["t"]) == series
    time.sleep(0.02)
    app.frame()  # the next frame brings them
    assert "final_error_m" in app.metrics.object and len(app.err_src.data["t"]) > series
