"""The live simulator in the browser: ``formationlab dashboard`` (Panel on the Bokeh server).

One Python process serves every tab; each tab is its own :class:`~formationlab.session.Session`
(:class:`~formationlab.dashboard.app.DashboardApp` builds its page). Panel and Bokeh are the
``dashboard`` extra: ``pip install formationlab[dashboard]``.
"""

from __future__ import annotations

import faulthandler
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


def is_loopback(host: str) -> bool:
    """Whether ``host`` only listens on this machine (127.0.0.0/8, ::1, localhost).

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("::1"), is_loopback("localhost")
    (True, True, True)
    >>> is_loopback("0.0.0.0")  # every interface
    False
    """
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
    foxglove: int | None = None,
) -> None:
    """Serve the dashboard until interrupted (blocking).

    ``scenario`` is validated before the server starts (a bad one raises its ConfigError);
    ``workdir`` is the only folder the pages write (default: a new temporary folder);
    ``ready(url)`` is called once the server listens; ``foxglove``, a port: also stream the
    page that runs to Foxglove through foxglove-sdk's WebSocket server on 127.0.0.1 at that
    port (:class:`formationlab.foxglove.LiveStream`; its address is logged).

    Examples
    --------
    ``formationlab dashboard`` calls it; a scenario that cannot run is refused before the
    server starts:

    >>> from formationlab.errors import UnknownNameError
    >>> try:
    ...     serve("line-forwrd", show=False)
    ... except UnknownNameError as err:
    ...     print(err.field, err.value)
    scenario line-forwrd
    """
    import panel as pn

    from formationlab.dashboard.app import DashboardApp
    from formationlab.session import Session
    from formationlab.simulation import to_scenario

    first = to_scenario(scenario)
    # compiles: a scenario that cannot run is refused before serving; the first page takes
    # this session rather than making its own (the page is what the user waits for)
    prepared = [Session(first)]
    stream: Any = None  # the Foxglove stream, started with the server (after the forks)
    folder = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="formationlab-"))
    folder.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    pn.extension()

    # Verdicts are computed in a process of their own, for all pages: beside the frames and
    # outside the server's GIL, so that a change never stalls a page's animation (measured:
    # 210 → 140 ms from a change to its first frame). It is forked before the server runs (a
    # copy of this process with its modules imported: ready at once, no second import
    # competing with the first page); spawned where there is no fork.
    methods = multiprocessing.get_all_start_methods()
    spawn = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    predictor = ProcessPoolExecutor(
        1, mp_context=spawn, initializer=_predictor_process, initargs=(os.getpid(), 0)
    )
    # T* and τ* are searches (tens of solves): a process of their own, at a lower priority,
    # so that they take the CPU from neither the frames nor the verdicts (measured: sharing
    # one process, a change to its first frame 80 → 175 ms; niced together, verdicts 1.5 s)
    searcher = ProcessPoolExecutor(
        1, mp_context=spawn, initializer=_predictor_process, initargs=(os.getpid(), 10)
    )

    def page() -> Any:
        app = DashboardApp(
            first, autoplay=autoplay, workdir=folder, predictor=predictor, searcher=searcher,
            stream=stream, session=prepared.pop() if prepared else None,
        )  # fmt: skip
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
    # start (fork) both now, before the server's threads run; the predictor computes the
    # first scenario's verdict at once (it keeps it: the first page asks for it) and the
    # searcher imports the analysis, both on the other core while the server serves the
    # first page, whose thread computes no prediction
    from formationlab.dashboard.app import warm_predictor

    predictor.submit(warm_predictor, first)
    searcher.submit(warm_predictor, None)
    server.start()
    # a terminated server stops as an interrupted one does (and takes its predictor along),
    # but through the event loop: an exception raised by the handler wherever the main
    # thread happens to be (inside a lock of the executors, say) could leave the exit stuck
    server.io_loop.asyncio_loop.add_signal_handler(signal.SIGTERM, server.io_loop.stop)
    # `kill -USR1` prints every thread's stack to the log: a server that will not stop can
    # say where it is
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    try:
        if foxglove is not None:
            from formationlab.foxglove import LiveStream

            stream = LiveStream("127.0.0.1", foxglove)  # loopback only, whatever --host says
            logging.getLogger(__name__).info("streaming to Foxglove at %s", stream.url)
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if stream is not None:
            stream.close()
        for executor in (predictor, searcher):
            # a search in progress would hold the exit until it ends (the executor joins its
            # workers at exit): stop them (no public way before Python 3.14's terminate_workers)
            for process in list(getattr(executor, "_processes", {}).values()):
                process.terminate()
            # and wait for the executor's thread (quick: its workers are gone): left running,
            # it races the interpreter's exit hook, which then writes to the pipe the thread
            # has just closed ("OSError: Bad file descriptor" on stderr, CPython 3.11)
            executor.shutdown(wait=True, cancel_futures=True)


def _predictor_process(parent: int, niceness: int) -> None:
    """A predictor process's set-up: its priority (``os.nice``), and an exit when the server
    is gone, however it ended (a killed server cannot shut its workers down, and they would
    outlive it holding its scenarios)."""
    import threading
    import time

    if niceness:
        os.nice(niceness)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="formationlab-parent-watch").start()
