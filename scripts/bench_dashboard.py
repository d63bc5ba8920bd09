"""Measure the live simulator from a real browser (a benchmark, not a test; docs/benchmarks.md).

Starts ``formationlab dashboard`` on loopback for each case and drives Debian's headless
chromium (Selenium) the way tests/test_dashboard.py does. Figures, as JSON lines:

- ``start_to_listening_s`` / ``start_to_first_frame_s``: from spawning the server (the browser
  already running, as a user's is) to its URL printed / to the first robot positions drawn;
- ``fps_painted`` / ``fps_received``: at 1× real time, frames whose robot positions an
  animation frame of the page saw / robot updates the page received, per second;
- ``change_to_frame_ms``: from setting a control in the page (while it plays at 1×) to the
  first frame computed with it arriving (median of 10, and the maximum);
- ``change_to_verdict_ms``: ... to the page showing the new verdict;
- ``fast_sim_speed``: simulated seconds per wall second in "as fast as possible" (the scenario's
  own latency set back after the change test, the predictor's T*/τ* shown first, timed from one
  update of the status line to another ≥ 0.5 s later, or the last before the run ends if that
  is ≥ 0.25 s; the median of three: from where the run stands, and twice from t = 0 after a
  reset), and
  the same as robot-seconds per second next to ``formationlab bench``'s single-team figure.

Usage: ``.venv/bin/python scripts/bench_dashboard.py [--cases line-forward large-team]
[--runs N] [--debug DIR]``. With ``--debug``, each case also leaves in DIR the page's console
(with its websocket's openings and closings and the messages it received, recorded in the page),
and the server's log with bokeh's and tornado's debug messages; a change whose frame does not
come makes the server write its threads, tasks and pages' state into that log.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_dashboard import _browser, _click, _reveal, _set, _text, _time_in


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _robot_source_js() -> str:
    # the plan view's robots: the ColumnDataSource with a 'label' column
    return """
for (const doc of Bokeh.documents) for (const m of doc.all_models) {
  if (m.type === 'ColumnDataSource' && m.data && 'label' in m.data) { return m; }
}
return null;"""


_SOURCES = """
let robots = null, verdict = null, control = null;
for (const doc of Bokeh.documents) for (const m of doc.all_models) {
  if (m.type === 'ColumnDataSource' && m.data && 'label' in m.data) robots = m;
  if (m.css_classes && m.css_classes.includes('fl-verdict')) verdict = m;
  if (m.css_classes && m.css_classes.includes(arguments[0])) control = m;
}
"""

# frames the page painted per second at 1x (a new robot position seen by an animation frame)
# and frames it received (robot data updates), over three seconds
_FPS_JS = (
    "const done = arguments[arguments.length - 1];"
    + _SOURCES
    + """
let last = null, painted = 0, received = 0; const t0 = performance.now();
robots.connect(robots.properties.data.change, () => { received++; });
function tick() {
  const x = robots.data.x[0];
  if (x !== last) { painted++; last = x; }
  if (performance.now() - t0 < 3000) requestAnimationFrame(tick);
  else done([painted / 3, received / 3]);
}
tick();"""
)

# a control set by the page, then: the first frame computed with it (its 'gen' column counts
# the changes applied), and the new verdict (the pane no longer says "predicting")
_CHANGE_JS = (
    "const done = arguments[arguments.length - 1];"
    + _SOURCES
    + """
const gen = robots.data.gen.length ? robots.data.gen[0] : 0;
const before = verdict.text; let frame = null;
robots.connect(robots.properties.data.change, () => {
  if (frame === null && robots.data.gen[0] > gen) frame = performance.now() - t0;
});
const t0 = performance.now();
control.value = arguments[1];
const iv = setInterval(() => {
  const shown = verdict.text !== before && !verdict.text.includes('predicting');
  if (frame !== null && shown) { clearInterval(iv); done([frame, performance.now() - t0]); }
  if (performance.now() - t0 > 30000) { clearInterval(iv); done([frame, null]); }
}, 1);"""
)


# --debug: recorded in the page from its first script on (before Bokeh opens its websocket):
# every websocket's opening and closing (code, reason, clean), the messages it received, and
# the page's uncaught errors
_WATCH_JS = """
window.__fl = {events: [], received: 0, last_message: null};
const note = (what) => window.__fl.events.push([performance.now(), what]);
const Native = window.WebSocket;
window.WebSocket = function (...args) {
  const ws = new Native(...args);
  note('open ' + args[0]);
  ws.addEventListener('message', () => { window.__fl.received++;
                                         window.__fl.last_message = performance.now(); });
  ws.addEventListener('close', (e) => note(`close code=${e.code} reason=${e.reason} `
                                           + `clean=${e.wasClean}`));
  ws.addEventListener('error', () => note('error'));
  return ws;
};
window.WebSocket.prototype = Native.prototype;
Object.assign(window.WebSocket, {CONNECTING: 0, OPEN: 1, CLOSING: 2, CLOSED: 3});
window.addEventListener('error',
  (e) => note('error ' + e.message + ' ' + (e.error && e.error.stack)));
window.addEventListener('unhandledrejection',
  (e) => note('rejection ' + (e.reason && (e.reason.stack || e.reason))));
document.addEventListener('visibilitychange',
  () => note('visibility ' + document.visibilityState));
"""

# the server with bokeh's and tornado's debug messages (formationlab's own at debug too)
_DEBUG_SERVER = """
import logging, sys
logging.basicConfig(level=logging.INFO, format="%(asctime)s %(threadName)s %(name)s: %(message)s")
for name in ("bokeh", "tornado", "formationlab.dashboard", "panel"):
    logging.getLogger(name).setLevel(logging.DEBUG)
import asyncio, gc, signal

def dump(*_):  # kill -USR2: the event loop's tasks, the sessions' locks, the pages' state
    try:
        _dump()
    except Exception as exc:
        print("dump failed", repr(exc), flush=True)

def _dump():
    print("=== USR2 dump", flush=True)
    from bokeh.server.session import ServerSession
    from formationlab.dashboard.app import DashboardApp
    for obj in gc.get_objects():
        if isinstance(obj, ServerSession):
            print("session", obj.id, "lock held", obj._lock._block._value == 0,
                  "pending writes", obj._pending_writes, "destroyed", obj.destroyed)
            for conn in obj._subscribed_connections:
                ws = conn._socket
                stream = getattr(ws.ws_connection, "stream", None)
                print("  connection write_lock held", ws.write_lock._block._value == 0,
                      "write buffer", getattr(stream, "_write_buffer_size", None),
                      "closed", stream.closed() if stream else None)
        elif isinstance(obj, DashboardApp):
            print("app playing", obj.playing, "callback", obj._callback,
                  "running", getattr(obj._callback, "running", None), "sent", obj._sent,
                  "painted", obj.painted.seq, "answer_due", getattr(obj, "_answer_due", None),
                  "tick", obj.session.tick, "finished", obj.session.finished)
    for task in asyncio.all_tasks():
        print("--- task", task.get_name(), task.get_coro())
        task.print_stack(file=sys.stdout)
    sys.stdout.flush()

signal.signal(signal.SIGUSR2, dump)
sys.argv = ["formationlab", *sys.argv[1:]]
from formationlab.cli import main
main()
"""


def _wait_for_url(log: Path, proc: subprocess.Popen) -> str:
    while True:
        if proc.poll() is not None:
            raise RuntimeError(log.read_text())
        for line in log.read_text().splitlines():
            if line.startswith("formationlab dashboard: "):
                return line.split(": ", 1)[1].strip()
        time.sleep(0.01)


def _next_status(driver, after: str) -> tuple[str, float]:
    """The status line once it differs from ``after``, and when it changed (the page shows
    the simulated time a few times a second: timing from change to change, not from a
    sleep, takes that step out of the rate)."""
    while (text := _text(driver, "fl-status")) == after:
        time.sleep(0.002)
    return text, time.perf_counter()


def _bounds_shown(driver, timeout: float = 180.0) -> None:
    """Wait for the verdict pane's last part, the critical values (T*, τ*), computed by the
    predictor's processes beside the frames: "as fast as possible" is measured after them,
    as a user would let it run, not while they take the other core."""
    start = time.perf_counter()
    while "τ*" not in _text(driver, "fl-verdict") or "predicting" in _text(driver, "fl-verdict"):
        if time.perf_counter() - start > timeout:
            raise RuntimeError(f"no critical values after {timeout:g} s")
        time.sleep(0.05)


def _fast_speed(driver, window: float = 0.5, least: float = 0.25) -> float:
    """Simulated seconds per wall second over about ``window`` s of status updates, before
    the run ends (if it ends first, over the updates before its end, if they span at least
    ``least`` s: a run that fits in memory lasts only 1–2 s "as fast as possible")."""
    text, w0 = _next_status(driver, _text(driver, "fl-status"))
    t0 = _time_in(text)
    last, w1 = text, w0
    while w1 - w0 < window:
        text, at = _next_status(driver, last)
        if "playing" not in text:
            if w1 - w0 < least:
                raise RuntimeError(f"the run stopped before it could be measured: {text}")
            break
        last, w1 = text, at
    return (_time_in(last) - t0) / (w1 - w0)


def measure(scenario: str, debug: Path | None = None) -> dict:
    import yaml

    import formationlab as fl

    work = Path(tempfile.mkdtemp(prefix="dashbench-"))
    # "as fast as possible" is measured on the same scenario loaded (pasted) with a duration
    # long enough not to finish while it is measured, and short enough for the scenario's
    # check that a run fits in memory (a CLI run keeps its log): 20 000 s of 5 robots logged
    # every tick, 5 000 s of 200 logged every 10th; 5 robots run 10 000–25 000 s/s there
    base = fl.get_scenario(scenario)
    g = base.compile().timing
    rows_per_s = 1.0 / (g.dt * g.steps_per_tick * g.log_every)
    fast_duration = min(20_000.0, 1e7 / (base.n_robots * rows_per_s))  # ≤ 1e7 robot-rows
    long_run = base.with_overrides({"integration.duration": fast_duration})
    long_yaml = yaml.safe_dump(long_run.resolved(), sort_keys=False)
    port = _free_port()
    log = work / "server.log"
    driver = _browser()  # the user's browser is running already; the command opens a tab
    driver.set_script_timeout(60)
    if debug is not None:
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": _WATCH_JS})
    command = ["-c", _DEBUG_SERVER] if debug is not None else ["-m", "formationlab"]
    spawn = time.perf_counter()
    with log.open("w") as sink:
        proc = subprocess.Popen(
            [sys.executable, *command, "dashboard", scenario, "--port", str(port),
             "--no-browser", "--autoplay", "--workdir", str(work)],
            stdout=sink, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        url = _wait_for_url(log, proc)
        listening = time.perf_counter() - spawn
        driver.get(url)
        if debug is not None:
            driver.execute_script("if (window.Bokeh) Bokeh.set_log_level('debug')")
        src = _robot_source_js()
        while not driver.execute_script(
            "return window.Bokeh !== undefined && (() => {" + src + "})() !== null"
        ):
            time.sleep(0.005)
        while not driver.execute_script(src.replace("return m;", "return m.data.x.length > 0;")):
            time.sleep(0.005)
        first_frame = time.perf_counter() - spawn
        time.sleep(1.0)
        painted, received = driver.execute_async_script(_FPS_JS, "fl-speed")
        # the long run (the same scenario, a duration that does not end while it is measured:
        # a change after the end restarts the run, and the page draws a new team)
        _click(driver, "fl-pause")
        _set(driver, "fl-yaml", long_yaml)
        _click(driver, "fl-load-yaml")
        while "t = 0.00" not in _text(driver, "fl-status"):
            if _text(driver, "fl-yaml-error").strip():
                raise RuntimeError(_text(driver, "fl-yaml-error"))
            time.sleep(0.05)
        # a change while it plays at 1x: to the first frame computed with it, to its verdict
        _click(driver, "fl-play")
        frames, verdicts = [], []
        _reveal(driver, "fl-comms-latency-own")
        time.sleep(1.0)
        for k in range(10):
            value = 0.2 + 0.05 * (k % 2)
            frame, verdict = driver.execute_async_script(_CHANGE_JS, "fl-comms-latency-own", value)
            frames.append(frame)
            verdicts.append(verdict)
            if debug is not None and frame is None:  # the server says where it is
                proc.send_signal(signal.SIGUSR2)
                proc.send_signal(signal.SIGUSR1)
            if debug is not None:
                state = driver.execute_script(
                    _SOURCES + "return [performance.now(), window.__fl.received,"
                    " window.__fl.last_message, robots.data.seq[0]]",
                    "fl-comms-latency-own",
                )
                print(
                    f"# change {k}: frame {frame} verdict {verdict} page "
                    f"[now, messages, last message, seq] {state}",
                    file=sys.stderr,
                    flush=True,
                )
            time.sleep(0.3)
        # as fast as possible, on the long run with its own latency again (the changes above
        # set one): what formationlab bench's single-team figure measures
        driver.execute_async_script(_CHANGE_JS, "fl-comms-latency-own", long_run.comms.latency_own)
        _bounds_shown(driver)  # the predictor's processes finish the change's T*, τ* first
        _set(driver, "fl-speed", "as fast as possible")
        time.sleep(0.1)
        fast = [_fast_speed(driver)]
        # twice more from t = 0 (reset: the scenario as pasted, the changes dropped): a run
        # short enough to fit in memory lasts only 1–2 s "as fast as possible"
        for _ in range(2):
            _click(driver, "fl-reset")
            while "t = 0.00" not in _text(driver, "fl-status"):
                time.sleep(0.02)
            _bounds_shown(driver)
            _click(driver, "fl-play")
            time.sleep(0.1)
            fast.append(_fast_speed(driver))
        _click(driver, "fl-pause")
        n = int(_text(driver, "fl-status").split(" robots")[0].split("·")[-1])
        done = [v for v in verdicts if v is not None]
        seen = [f for f in frames if f is not None]
        return {
            "scenario": scenario,
            "robots": n,
            "start_to_listening_s": round(listening, 3),
            "start_to_first_frame_s": round(first_frame, 3),
            "fps_painted": round(painted, 1),
            "fps_received": round(received, 1),
            "change_to_frame_ms": round(statistics.median(seen), 1) if seen else None,
            "change_to_frame_ms_max": round(max(seen), 1) if seen else None,
            "frames_seen": f"{len(seen)}/{len(frames)}",
            "change_to_verdict_ms": round(statistics.median(done), 1) if done else None,
            "verdicts_shown": f"{len(done)}/{len(verdicts)}",
            "fast_sim_speed": round(statistics.median(fast), 1),
            "fast_sim_speed_runs": [round(x) for x in fast],
            "fast_robot_seconds_per_s": round(statistics.median(fast) * n, 1),
            "load_average_1min": round(os.getloadavg()[0], 2),
            # what the page says went wrong, if anything (a page that paused itself says why)
            "page_message": _text(driver, "fl-message").strip() or None,
        }
    finally:
        if debug is not None:
            _keep(debug, scenario, driver, log)
        driver.quit()
        proc.terminate()
        proc.wait(20)


def _keep(folder: Path, scenario: str, driver, log: Path) -> None:
    """--debug: the page's console and recorded events, and the server's log, into folder."""
    folder.mkdir(parents=True, exist_ok=True)
    stamp = f"{scenario}-{time.strftime('%H%M%S')}"
    try:
        events = driver.execute_script("return window.__fl || null")
    except Exception as exc:  # the page is gone: say so
        events = f"page unreadable: {exc}"
    console = driver.get_log("browser")
    (folder / f"{stamp}-page.json").write_text(
        json.dumps({"events": events, "console": console}, indent=1)
    )
    (folder / f"{stamp}-server.log").write_text(log.read_text())
    print(f"# debug: {folder}/{stamp}-*", file=sys.stderr, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=["line-forward", "large-team"])
    parser.add_argument("--runs", type=int, default=1, help="each case this many times")
    parser.add_argument("--debug", type=Path, help="keep the page's console, server's log here")
    args = parser.parse_args()
    for _ in range(args.runs):
        for case in args.cases:
            print(json.dumps(measure(case, args.debug)), flush=True)


if __name__ == "__main__":
    main()
