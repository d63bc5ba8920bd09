"""The live simulator in the browser: ``formationlab dashboard`` (Panel on the Bokeh server).

One Python process serves every tab; each tab is its own :class:`~formationlab.session.Session`
(:class:`~formationlab.dashboard.app.DashboardApp` builds its page). Panel and Bokeh are the
``dashboard`` extra: ``pip install formationlab[dashboard]``.
"""

from __future__ import annotations

import ipaddress
import logging
import multiprocessing
import os
import signal
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

__all__ = ["is_loopback", "serve"]

#: Idle sessions (tab closed or gone) are dropped after this long.
IDLE_S = 120

#: The verdict process starts this long after the server [s].
PREDICTOR_WARMUP_S = 3.0


def is_loopback(host: str) -> bool:
    """Whether ``host`` only listens on this machine (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def serve(
    scenario: Any = "door-crossing",
    *,
    host: str = "127.0.0.1",
    port: int = 5006,
    autoplay: bool = False,
    show: bool = True,
    workdir: str | Path | None = None,
    ready: Any = None,
) -> None:
    """Serve the dashboard until interrupted (blocking).

    ``scenario`` is validated before the server starts (a bad one raises its ConfigError);
    ``workdir`` is the only folder the pages write (default: a new temporary folder);
    ``ready(url)`` is called once the server listens.
    """
    import panel as pn

    from formationlab.dashboard.app import DashboardApp, _verdict_text
    from formationlab.session import Session
    from formationlab.simulation import to_scenario

    first = to_scenario(scenario)
    Session(first)  # compiles: a scenario that cannot run is refused before serving
    folder = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="formationlab-"))
    folder.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    pn.extension()

    # Verdicts are computed in a process of their own, for all pages: beside the frames and
    # outside the server's GIL, so that a change never stalls a page's animation (measured:
    # 210 → 140 ms from a change to its first frame). It starts (imports, compiles) a few
    # seconds after the server, not while the first page loads.
    predictor = ProcessPoolExecutor(
        1,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    )

    def page() -> Any:
        app = DashboardApp(first, autoplay=autoplay, workdir=folder, predictor=predictor)
        return app.layout

    server = pn.serve(
        {"/": page},
        port=port,
        address=host,
        websocket_origin=[f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"],
        show=False,
        start=False,
        title="formationlab — live simulator",
        check_unused_sessions_milliseconds=10_000,
        unused_session_lifetime_milliseconds=IDLE_S * 1000,
    )
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{server.port}/"
    if ready is not None:
        ready(url)
    if show:
        import webbrowser

        server.io_loop.add_callback(lambda: webbrowser.open(url))
    server.io_loop.call_later(PREDICTOR_WARMUP_S, lambda: predictor.submit(_verdict_text, first))
    server.start()
    # a terminated server stops as an interrupted one does (and takes its predictor along)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        predictor.shutdown(wait=False, cancel_futures=True)


def _interrupt(*_: Any) -> None:
    raise KeyboardInterrupt


def _exit_with_parent(parent: int) -> None:
    """In the predictor process: exit when the server is gone, however it ended (a killed
    server cannot shut its workers down, and they would outlive it holding its scenarios)."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="formationlab-parent-watch").start()
