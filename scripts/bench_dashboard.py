"""Measure the live simulator from a real browser (a benchmark, not a test; docs/benchmarks.md).

Starts ``formationlab dashboard`` on loopback for each case and drives Debian's headless
chromium (Selenium) the way tests/test_dashboard.py does. Figures, as JSON lines:

- ``start_to_first_frame_s``: from spawning the server to the first robot positions drawn;
- ``fps``: robot-position updates the page received per second, at 1× real time;
- ``fast_sim_speed``: simulated seconds per wall second in "as fast as possible", and the same
  as robot-seconds per second next to ``formationlab bench``'s single-team figure;
- ``change_to_visible_ms``: from setting a control in the page to the page showing the new
  verdict (median of 10).

Usage: ``.venv/bin/python scripts/bench_dashboard.py [--cases door-crossing large-team]``.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_dashboard import _browser, _click, _set, _sim_time, _text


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


def measure(scenario: str, duration: float | None = None) -> dict:
    import yaml

    import formationlab as fl

    work = Path(tempfile.mkdtemp(prefix="dashbench-"))
    if duration is not None:  # long enough not to finish while "as fast as possible" runs
        data = fl.get_scenario(scenario).with_overrides({"integration.duration": duration})
        path = work / f"{scenario}.yaml"
        path.write_text(yaml.safe_dump(data.resolved(), sort_keys=False), encoding="utf-8")
        scenario = str(path)
    port = _free_port()
    log = work / "server.log"
    spawn = time.perf_counter()
    with log.open("w") as sink:
        proc = subprocess.Popen(
            [sys.executable, "-m", "formationlab", "dashboard", scenario, "--port", str(port),
             "--no-browser", "--autoplay", "--workdir", str(work)],
            stdout=sink, stderr=subprocess.STDOUT,
        )  # fmt: skip
    url = f"http://127.0.0.1:{port}/"
    driver = _browser()
    try:
        while True:
            try:
                driver.get(url)
                break
            except Exception:
                time.sleep(0.05)
        src = _robot_source_js()
        while not driver.execute_script(src.replace("return m;", "return m.data.x.length > 0;")):
            time.sleep(0.01)
        first_frame = time.perf_counter() - spawn
        # frames delivered per second at 1× (count distinct robot positions the page receives)
        counted = driver.execute_async_script(
            """
const done = arguments[arguments.length - 1];
const src = (() => {"""
            + src
            + """})();
let last = null, frames = 0; const t0 = performance.now();
function tick() {
  const x = src.data.x[0];
  if (x !== last) { frames++; last = x; }
  if (performance.now() - t0 < 3000) requestAnimationFrame(tick); else done(frames / 3);
}
tick();"""
        )
        # as fast as possible
        _set(driver, "fl-speed", "as fast as possible")
        t0, w0 = _sim_time(driver), time.perf_counter()
        time.sleep(3.0)
        fast = (_sim_time(driver) - t0) / (time.perf_counter() - w0)
        _click(driver, "fl-pause")
        # a change to the visible verdict
        delays = []
        for k in range(10):
            value = 0.2 + 0.05 * (k % 2)
            before = _text(driver, "fl-verdict")
            t = time.perf_counter()
            _set(driver, "fl-comms-latency-own", value)
            while _text(driver, "fl-verdict") == before:
                time.sleep(0.002)
            delays.append(1e3 * (time.perf_counter() - t))
        n = int(_text(driver, "fl-status").split(" robots")[0].split("·")[-1])
        return {
            "scenario": scenario,
            "robots": n,
            "start_to_first_frame_s": round(first_frame, 3),
            "fps": round(counted, 1),
            "fast_sim_speed": round(fast, 1),
            "fast_robot_seconds_per_s": round(fast * n, 1),
            "change_to_visible_ms": round(statistics.median(delays), 1),
        }
    finally:
        driver.quit()
        proc.terminate()
        proc.wait(20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=["line-forward:900", "large-team"])
    for case in parser.parse_args().cases:
        name, _, duration = case.partition(":")
        print(json.dumps(measure(name, float(duration) if duration else None)), flush=True)


if __name__ == "__main__":
    main()
