"""The live simulator's page: a thin Panel/Bokeh shell over :class:`formationlab.session.Session`.

Every browser tab gets its own :class:`DashboardApp` (Panel builds the page once per Bokeh
session), so one tab's input, errors or diverging team never touch another. A periodic callback
advances the session by as many control ticks as the chosen speed asks for and pushes only the
new points (``ColumnDataSource.stream`` with a rollover; the robots' few positions are
replaced). Every control is generated from :func:`formationlab.session.controls` (the schema
and the registries); a change goes through :meth:`Session.set`, so the page shows exactly the
scenario's own validation messages.
"""

from __future__ import annotations

import io
import logging
import math
import time
from concurrent.futures import Executor, Future
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import panel as pn
import yaml
from bokeh.core.properties import Int
from bokeh.model import DataModel
from bokeh.models import ColumnDataSource, CustomJS, HoverTool, LabelSet, Span
from bokeh.plotting import figure

from formationlab.catalogue import scenario_names
from formationlab.errors import FormationLabError
from formationlab.layout import LOG_COLUMNS
from formationlab.metrics import formation_error, shape_error
from formationlab.session import Chunk, Control, Session, controls

__all__ = ["SPEEDS", "DashboardApp", "warm_predictor"]

LOG = logging.getLogger("formationlab.dashboard")

#: Simulation speed choices: real-time factor, or None for as fast as possible.
SPEEDS: dict[str, float | None] = {
    "0.1×": 0.1,
    "0.5×": 0.5,
    "1×": 1.0,
    "2×": 2.0,
    "5×": 5.0,
    "10×": 10.0,
    "100×": 100.0,
    "as fast as possible": None,
}
FRAME_MS = 20  # the server's frame clock: at most 50 frames/s
IN_FLIGHT = 3  # frames sent that the browser has not painted yet, at most (see frame)
BACKLOG_S = 0.1  # ... and no more than the browser paints in this long (at least 2 frames)
RESEND_S = 0.5  # ... unless it has not said anything for this long (a hidden tab, a lost word)
SERIES_S = 0.1  # wall seconds between updates of the time-series plots
SERIES_POINTS = 3  # points per series update (a few are enough to draw a line)
STATUS_S = 0.25  # wall seconds between updates of the status line
METRICS_S = 2.0  # seconds between updates of the metrics table (at least)
FAST_BUDGET_S = 0.080  # wall time per frame simulating "as fast as possible" (~10 frames/s)
FAST_CHUNK_S = 0.010  # wall time of one engine call in "as fast as possible"
#: The parameter tab each scenario section's controls are in.
PARAMETER_TABS = {"noise": "noise & limits", "limits": "noise & limits",
                  "integration": "run", "metrics": "run"}  # fmt: skip
TRAIL = 600  # points kept per trail
TRAILS = 50  # trails drawn at most (every k-th robot's beyond)
TRAIL_POINTS = 3000  # points of all trails together (a slow browser paints them every frame)
# Above this many robots their numbers are shown on hover, not drawn: 200 numbers are a blur
# at the plan's scale, and drawing them is most of a software-rendered browser's paint
NUMBERED_MAX = 50
SERIES = 4000  # points kept per time series
COL = {name: k for k, name in enumerate(LOG_COLUMNS)}
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)


class _AtOnce:
    """A control whose change reaches the session at once: Panel holds a widget's changes
    for 50 ms to batch them, half of what a live simulator may take to answer a change."""

    _priority_changes: ClassVar[list[str]] = ["value"]


class _FloatInput(_AtOnce, pn.widgets.FloatInput):
    pass


class _Select(_AtOnce, pn.widgets.Select):
    pass


class _Checkbox(_AtOnce, pn.widgets.Checkbox):
    pass


def _css(path: str) -> str:
    """The CSS class that names a control in the page (browser tests find it by this)."""
    return "fl-" + path.replace(".", "-").replace("_", "-")


class PaintedFrame(DataModel):
    """The last frame the page has painted (its ``seq``), as the page reports it.

    A model no plot draws: setting it costs the page no repaint (an invisible annotation,
    tried first, had its plot repainted at every report: a second paint per frame)."""

    seq = Int(0)


class Trails:
    """The recent paths of the hand points of up to :data:`TRAILS` robots (every k-th one
    of a larger team), :data:`TRAIL_POINTS` points in all (at most :data:`TRAIL` each), as
    one line per robot for a ``multi_line``.

    Examples
    --------
    >>> trails = Trails(200)  # every 4th robot: 50 trails of 60 points
    >>> len(trails.robots), trails.points
    (50, 60)
    >>> for k in range(70):
    ...     trails.add(np.full((200, 2), float(k)))
    >>> data = trails.data(["red"] * 50)
    >>> len(data["xs"]), data["xs"][0][[0, -1]].tolist()  # the newest 60 points, oldest first
    (50, [10.0, 69.0])
    """

    def __init__(self, n: int):
        self.robots = np.arange(0, n, max(1, -(-n // TRAILS)))
        self.points = max(2, min(TRAIL, TRAIL_POINTS // len(self.robots)))
        self._ring = np.full((self.points, len(self.robots), 2), np.nan, dtype=np.float32)
        self._added = 0

    def add(self, hand: np.ndarray) -> None:
        """One more point per trail: ``hand (N, 2)``, every robot's hand point."""
        self._ring[self._added % self.points] = hand[self.robots]
        self._added += 1

    def data(self, colors: list[str]) -> dict[str, list[Any]]:
        """The trails as a ColumnDataSource's data: ``xs``, ``ys`` (oldest point first), ``c``."""
        k = self._added
        ordered = self._ring[:k] if k < self.points else np.roll(self._ring, -(k % self.points), 0)
        return {
            "xs": [ordered[:, i, 0] for i in range(len(self.robots))],
            "ys": [ordered[:, i, 1] for i in range(len(self.robots))],
            "c": list(colors),
        }


class DashboardApp:
    """One browser tab's page and its session.

    Parameters
    ----------
    scenario : str or Scenario
        What to load first (a built-in name or a YAML path inside the work folder).
    autoplay : bool
        Start playing as soon as the page opens.
    workdir : Path
        The only folder the page may write (downloads are staged there).
    predictor : concurrent.futures.Executor, optional
        Where the verdict is computed, beside the frames, so that a change never stalls the
        animation (the server shares one among its pages). Without one, at once.
    searcher : concurrent.futures.Executor, optional
        Where the critical values T* and τ* are searched (slower, at a lower priority, so
        that they take CPU from neither the frames nor the verdict); default: ``predictor``.
    stream : formationlab.foxglove.LiveStream, optional
        Where the rows run are also sent, for Foxglove (the server shares one among its
        pages; it follows the page that ran last).
    session : Session, optional
        The session of ``scenario``, made already (the server makes the first page's before
        the page is asked for; it must not have run).

    Examples
    --------
    What ``formationlab dashboard`` serves to each tab (here without a server):

    >>> app = DashboardApp("line-forward")
    >>> app.session.scenario.name, type(app.layout).__name__
    ('line-forward', 'Row')
    """

    def __init__(
        self,
        scenario: Any,
        autoplay: bool = False,
        workdir: Path | None = None,
        predictor: Executor | None = None,
        searcher: Executor | None = None,
        stream: Any = None,
        session: Session | None = None,
    ):
        self._stream = stream
        self.workdir = Path(workdir) if workdir else Path.cwd()
        self.session = session if session is not None else Session(scenario)
        self.playing = False
        self.speed: float | None = 1.0
        self._callback: Any = None
        self._last_wall = time.perf_counter()
        self._owed_ticks = 0.0
        self._fired = 0
        self._metrics_due = 0.0
        self._series_at = 0.0
        self._status_at = 0.0
        self._fast_ticks = 50
        self._sent = 0  # frames sent to the browser (robot_src's seq column)
        self._sent_at = 0.0
        self._changes = 0  # changes accepted so far (robot_src's gen column)
        self._asked = 0  # verdicts asked for so far (the newest supersedes the others)
        self._predicting = False  # a setting of this page is in the verdict's process
        self._searches: list[Future] = []  # this page's searches submitted, maybe not started
        self._started = 0  # the last verdict asked for that went to the predictor
        self._answer_due = False  # a change's frame is due (sent at the next frame)
        self._paints = (0, 0.0)  # the last frame the browser said it painted, and when
        self._paint_s = 0.0  # the browser's time per frame painted, smoothed (0: not known)
        self._pending: list[Any] = []  # rows of chunks not yet in the time-series plots
        self._scratch: Any = None  # the two log buffers "as fast as possible" reuses
        self._moved = False  # the team ran ticks it has not been drawn at
        self._last_row: Any = None  # the last row logged (its desired points are drawn)
        self._predictor = predictor
        self._searcher = searcher if searcher is not None else predictor
        self._build()
        if autoplay:
            self.play()

    # ----------------------------------------------------------------------- building

    def _build(self) -> None:
        self.status = pn.pane.Markdown("", css_classes=["fl-status"])
        self.verdict = pn.pane.Markdown("", css_classes=["fl-verdict"])
        self.message = pn.pane.Str(
            "", visible=False, css_classes=["fl-message"], styles={"color": "#b00"}
        )
        self.metrics = pn.pane.Markdown("", css_classes=["fl-metrics"])
        play = pn.widgets.Button(label="▶ play", color="primary", css_classes=["fl-play"])
        pause = pn.widgets.Button(label="❚❚ pause", css_classes=["fl-pause"])
        step = pn.widgets.Button(label="step one tick", css_classes=["fl-step"])
        reset = pn.widgets.Button(label="reset", css_classes=["fl-reset"])
        pin = pn.widgets.Button(label="pin this run", css_classes=["fl-pin"])
        play.on_click(lambda _: self.play())
        pause.on_click(lambda _: self.pause())
        step.on_click(lambda _: self.step())
        reset.on_click(lambda _: self.reset())
        pin.on_click(lambda _: self.pin())
        speed = _Select(label="speed", options=list(SPEEDS), value="1×", css_classes=["fl-speed"])
        speed.param.watch(lambda e: setattr(self, "speed", SPEEDS[e.new]), "value")
        self.picker = pn.widgets.Select(
            label="scenario",
            options=scenario_names(),
            value=self._loaded_name(),
            css_classes=["fl-scenario"],
        )
        self.picker.param.watch(lambda e: self.load(e.new), "value")
        self.yaml_text = pn.widgets.TextAreaInput(
            label="or paste a scenario (YAML)", height=120, css_classes=["fl-yaml"]
        )
        load_yaml = pn.widgets.Button(label="load YAML", css_classes=["fl-load-yaml"])
        load_yaml.on_click(lambda _: self.load_text(self.yaml_text.value))
        upload = pn.widgets.FileInput(accept=".yaml,.yml", css_classes=["fl-upload"])
        upload.param.watch(lambda e: self.load_text(_decode(e.new)), "value")
        # plain text: a field path such as law.kg must not turn into a link
        self.yaml_error = pn.pane.Str("", css_classes=["fl-yaml-error"], styles={"color": "#b00"})
        save = pn.widgets.FileDownload(
            callback=self._saved_yaml,
            filename="session.yaml",
            label="save scenario (YAML)",
            css_classes=["fl-save"],
        )
        traj = pn.widgets.FileDownload(
            callback=lambda: self._run_file("trajectory.parquet"),
            filename="trajectory.parquet",
            label="trajectory.parquet",
            css_classes=["fl-save-traj"],
        )
        report = pn.widgets.FileDownload(
            callback=lambda: self._run_file("report.html"),
            filename="report.html",
            label="report.html",
            css_classes=["fl-save-report"],
        )
        # knock a robot out: the others find out from its silence (docs/failures.md)
        self.victim = _Select(label="robot", options=[1], value=1, css_classes=["fl-victim"],
                              width=80)  # fmt: skip
        stop_it = pn.widgets.Button(label="stop it", css_classes=["fl-fail-stop"])
        remove_it = pn.widgets.Button(label="remove it", css_classes=["fl-fail-vanish"])
        stop_it.on_click(lambda _: self.fail(int(self.victim.value), "stop"))
        remove_it.on_click(lambda _: self.fail(int(self.victim.value), "vanish"))
        # one tab per scenario section, built when first shown (a page of ~40 inputs takes
        # the browser half a second to lay out)
        self.controls_box = pn.Tabs(
            dynamic=True, sizing_mode="stretch_width", css_classes=["fl-params"]
        )
        self.plots = pn.Column(sizing_mode="stretch_width")
        sidebar = pn.Column(
            pn.pane.Markdown("## formationlab — live simulator"),
            pn.Row(play, pause, step, reset),
            speed,
            self.status,
            self.verdict,
            self.message,
            self.picker,
            self.yaml_text,
            pn.Row(load_yaml, upload),
            self.yaml_error,
            pn.Row(pin, save),
            pn.Row(traj, report),
            pn.pane.Markdown("### a robot fails"),
            pn.Row(self.victim, stop_it, remove_it),
            pn.pane.Markdown("### parameters"),
            self.controls_box,
            width=420,
        )
        self.layout = pn.Row(
            sidebar, pn.Column(self.plots, self.metrics), sizing_mode="stretch_width"
        )
        self._rebuild()

    def _loaded_name(self) -> str | None:
        name = self.session.scenario.name
        return name if name in scenario_names() else None

    def _rebuild(self) -> None:
        """New plots and controls for the session's scenario (after a load or a restart)."""
        self._fired = 0
        sections: dict[str, list[Any]] = {}
        for control in controls(self.session.scenario):
            tab = PARAMETER_TABS.get(control.path.split(".")[0], control.path.split(".")[0])
            sections.setdefault(tab, []).append(self._widget(control))
        active = self.controls_box.active
        self.controls_box[:] = [(name, pn.Column(*widgets)) for name, widgets in sections.items()]
        self.controls_box.active = min(active, len(sections) - 1)
        robots = list(range(1, self.session.loaded.n_robots + 1))
        self.victim.options = robots
        self.victim.value = robots[-1]
        self.plots[:] = self._figures()
        self._show_verdict(fresh=True)
        self._show_status()

    def _widget(self, control: Control) -> Any:
        label = control.path + ("" if control.live else "  (restarts)")
        css = [_css(control.path)]
        if control.kind == "choice":
            widget = _Select(
                label=label, options=list(control.choices), value=control.value, css_classes=css
            )
        elif control.kind == "bool":
            widget = _Checkbox(label=label, value=bool(control.value), css_classes=css)
        else:
            start = control.minimum if control.minimum is not None else None
            widget = _FloatInput(
                label=label,
                value=control.value,
                start=start,
                css_classes=css,
                description=control.doc or None,
            )
        widget.param.watch(lambda e, path=control.path: self.change(path, e.new), "value")
        return widget

    def _figures(self) -> list[Any]:
        cs = self.session.loaded  # the loaded scenario's compiled form (world, topology)
        n = cs.n_robots
        plan = figure(
            title="plan view",
            match_aspect=True,
            height=480,
            sizing_mode="stretch_width",
            tools="pan,wheel_zoom,box_zoom,reset,save",
        )
        segments = np.asarray(cs.geometry.segments, dtype=float).reshape(-1, 4)
        if len(segments):  # one renderer for every wall, however many
            plan.multi_line(
                [list(s[[0, 2]]) for s in segments],
                [list(s[[1, 3]]) for s in segments],
                line_width=3,
                color="#444",
            )
        for feature in cs.geometry.features.values():
            if feature.kind == "obstacle":
                plan.patch(feature.vertices[:, 0], feature.vertices[:, 1], color="#bbb")
        self.frame_src = ColumnDataSource({"x": cs.frame[::200, 0], "y": cs.frame[::200, 1]})
        plan.line("x", "y", source=self.frame_src, color="#999", line_dash="dashed")
        # one line per trail, not a marker per point: 3 000 translucent markers were most of
        # what a software-rendered browser painted each frame (200 robots: 13 → 22 frames/s)
        self.colors = [PALETTE[i % len(PALETTE)] for i in range(n)]
        self.trails = Trails(n)
        self.trail_colors = [self.colors[i] for i in self.trails.robots]
        self.trail_src = ColumnDataSource(self.trails.data(self.trail_colors))
        plan.multi_line("xs", "ys", source=self.trail_src, line_color="c", line_alpha=0.5,
                        line_width=1.5)  # fmt: skip
        self.edge_src = ColumnDataSource({"x0": [], "y0": [], "x1": [], "y1": []})
        plan.segment("x0", "y0", "x1", "y1", source=self.edge_src, color="#9ab", line_width=1)
        self.slot_src = ColumnDataSource({"x": [], "y": []})
        plan.scatter("x", "y", source=self.slot_src, marker="x", size=10, color="black")
        # seq numbers the frames sent, gen the changes they include (a benchmark reads both)
        self.robot_src = ColumnDataSource(
            {"x": [], "y": [], "hx": [], "hy": [], "r": [], "c": [], "label": [], "seq": [],
             "gen": []}
        )  # fmt: skip
        # Flow control: the browser reports the last frame it has painted (a data model the
        # page sets, drawn by nothing), and the server sends a new frame only while fewer
        # than IN_FLIGHT are unpainted. A slow browser then gets fewer, current frames instead
        # of a queue of stale ones that grows without bound.
        self.painted = PaintedFrame()
        self.robot_src.js_on_change(
            "data",
            CustomJS(
                args={"painted": self.painted},
                code="const seq = cb_obj.data.seq.length ? cb_obj.data.seq[0] : 0;"
                "requestAnimationFrame(() => { painted.seq = seq; });",
            ),
        )
        discs = plan.circle(
            "x",
            "y",
            radius="r",
            source=self.robot_src,
            fill_color="c",
            fill_alpha=0.5,
            line_color="c",
        )
        plan.segment("x", "y", "hx", "hy", source=self.robot_src, color="black", line_width=2)
        if n <= NUMBERED_MAX:
            plan.add_layout(
                LabelSet(
                    x="x",
                    y="y",
                    text="label",
                    source=self.robot_src,
                    x_offset=6,
                    y_offset=6,
                    text_font_size="9pt",
                )
            )
        else:
            plan.add_tools(HoverTool(renderers=[discs], tooltips=[("robot", "@label")]))
        self._sent = 0
        self._paints = (0, 0.0)  # the new robots' source counts its frames from 0 again
        self.edges = cs.topology.edges()
        self._links = np.array(self.edges, dtype=int).reshape(-1, 2)
        self.radius = cs.radius

        self.err_src = ColumnDataSource({"t": [], "e": [], "shape": []})
        err = figure(
            title="formation error e(t) and shape error [m]",
            y_axis_type="log",
            height=230,
            sizing_mode="stretch_width",
        )
        err.line("t", "e", source=self.err_src, legend_label="formation", line_width=2)
        err.line("t", "shape", source=self.err_src, legend_label="shape", color="#ff7f0e")
        for k, pin in enumerate(self.session.pins):
            err.line(
                pin.t,
                np.maximum(pin.error, 1e-12),
                color=PALETTE[(k + 2) % len(PALETTE)],
                line_dash="dotted",
                legend_label=pin.label,
            )
        err.legend.location = "top_right"
        self.err_fig = err
        shown = min(n, 12)  # per-robot series for a readable number of robots
        self.shown = shown
        self.robot_err_src = ColumnDataSource({"t": [], **{f"e{i}": [] for i in range(shown)}})
        self.motion_src = ColumnDataSource(
            {"t": [], **{f"{k}{i}": [] for i in range(shown) for k in ("th", "v", "F", "tau")}}
        )
        # The tabs' sources are on the page from the start (the error plot's tags hold them;
        # tags are drawn by nothing): streamed to while a tab's figure is being added, a
        # source the page did not know yet broke the page ("reference … isn't known").
        err.tags = [self.robot_err_src, self.motion_src]

        # the other plots in tabs whose figures are made when first shown (lazy) and drawn
        # only while in view (dynamic): a page opens faster with fewer models to build
        def lazy(make: Any) -> Any:
            return pn.param.ParamFunction(make, lazy=True)

        heading = "heading θ [rad] and speed v [m/s]"
        more = pn.Tabs(
            ("per-robot error", lazy(lambda: self._robot_plot(err))),
            ("heading and speed", lazy(lambda: self._motion_plot(err, "th", "v", heading))),
            ("F and τ", lazy(lambda: self._motion_plot(err, "F", "tau", "F [N] and τ [N·m]"))),
            dynamic=True,
            css_classes=["fl-plots"],
        )
        return [pn.pane.Bokeh(plan), pn.pane.Bokeh(err), more]

    def _robot_plot(self, err: Any) -> Any:
        """The per-robot error plot (on the error plot's time axis)."""
        rob = figure(
            title="per-robot error [m]",
            height=240,
            sizing_mode="stretch_width",
            y_axis_type="log",
            x_range=err.x_range,
        )
        for i in range(self.shown):
            rob.line("t", f"e{i}", source=self.robot_err_src, color=self.colors[i])
        return pn.pane.Bokeh(rob)

    def _motion_plot(self, err: Any, solid: str, dashed: str, title: str) -> Any:
        """Two of each robot's motion series, solid and dashed (heading and speed, F and τ)."""
        fig = figure(title=title, height=240, sizing_mode="stretch_width", x_range=err.x_range)
        for i in range(self.shown):
            c = self.colors[i]
            fig.line("t", f"{solid}{i}", source=self.motion_src, color=c)
            fig.line("t", f"{dashed}{i}", source=self.motion_src, color=c, line_dash="dashed")
        return pn.pane.Bokeh(fig)

    # ----------------------------------------------------------------------- actions

    def play(self) -> None:
        if self.playing:
            return
        self.playing = True
        self._last_wall = time.perf_counter()
        self._owed_ticks = 0.0
        if pn.state.curdoc is not None and self._callback is None:
            self._callback = pn.state.add_periodic_callback(self.frame, period=FRAME_MS)

    def pause(self) -> None:
        self.playing = False
        self._scratch = None  # up to ~80 MB a page: not kept while nothing runs
        if self._callback is not None:
            self._callback.stop()
            self._callback = None
        self._show_status()

    def step(self) -> None:
        self._push(self.session.advance(1))

    def reset(self) -> None:
        self.pause()
        self.session.reset()
        self._rebuild()

    def pin(self) -> None:
        try:
            self.session.pin()
        except FormationLabError as exc:
            self._error(str(exc))
            return
        self.plots[:] = self._figures()
        self._replay()

    def load(self, name: str) -> None:
        if not name:
            return
        self.pause()
        try:
            self.session = Session(name)
        except FormationLabError as exc:
            self._error(str(exc))
            return
        self._rebuild()

    def load_text(self, text: str) -> None:
        from formationlab.scenario import parse_scenario
        from formationlab.yamlio import load_text

        self.pause()
        try:
            data = load_text(text or "", source="pasted scenario")
            session = Session(parse_scenario(data, source="pasted scenario"))
        except FormationLabError as exc:
            self.yaml_error.object = f"error: {exc}"
            LOG.info("rejected a scenario: %s", exc)
            return
        self.yaml_error.object = ""
        self.session = session
        self._rebuild()

    def change(self, path: str, value: Any) -> None:
        """A control moved: the session takes it at the next tick (or restarts)."""
        if isinstance(value, float) and not math.isfinite(value):
            self._error(f"{path}: got {value!r}, expected a finite number")
            return
        ended = self.session.finished
        try:
            result = self.session.set(path, value)
        except FormationLabError as exc:
            self._error(str(exc))
            LOG.info("rejected a change: %s", exc)
            return
        self.message.visible = False
        self._changes += 1
        if self._stream is not None and not result.restarted:
            self._stream.note(self.session, f"set {path}={value!r} (acts at t = {result.at:g} s)")
        if result.restarted:
            was = self.playing
            self.pause()
            self._rebuild()
            why = "the run had ended" if ended else f"{path} cannot change mid-run"
            self._error(f"{why}: restarted at t = 0 with {path} = {value!r}", "info")
            if was:
                self.play()
        else:
            if self.playing:
                self._answer()
            self._show_verdict()

    def _answer(self) -> None:
        """A change while the team plays: its first frame is due at once, at the next beat
        of the frame clock (FRAME_MS), rather than after the frames the browser has not
        painted yet (with 200 robots a paint takes ~0.1 s: up to IN_FLIGHT of them). Without
        a server (a page driven by hand), now."""
        doc = pn.state.curdoc
        if doc is None or doc.session_context is None:
            self._answer_frame()
        else:
            self._answer_due = True

    def _answer_frame(self) -> None:
        """The frame that answers a change: the ticks owed at the speed chosen, at least one,
        so that the frame shows the change at work (the clock stays real: a tick run ahead
        is owed back by the next frames); drawn and sent whatever the flow control says (one
        frame more for the browser)."""
        if not self.playing or self.session.finished:
            return
        now = time.perf_counter()
        if self.speed is None:
            ticks = 1
        else:
            period = self.session.scenario.integration.control_period
            self._owed_ticks += (now - self._last_wall) * self.speed / period
            ticks = max(1, min(int(self._owed_ticks), 20_000))
            self._owed_ticks -= ticks
        self._last_wall = now
        self._take(self.session.advance(ticks))
        self._sent_at = now
        self._send(answer=True)

    def fail(self, robot: int, how: str) -> None:
        """A robot fails at the next tick (``stop`` or ``vanish``, Session.fail); the run
        goes on, the others close ranks once they notice."""
        try:
            change = self.session.fail(robot, how)
        except FormationLabError as exc:
            self._error(str(exc))
            LOG.info("rejected a failure: %s", exc)
            return
        self._changes += 1
        verb = "stops" if how == "stop" else "vanishes"
        if self._stream is not None:
            self._stream.note(self.session, f"robot {robot} {verb} (t = {change.at:g} s)")
        self._error(f"robot {robot} {verb} at t = {change.at:g} s: the others find out from "
                    "its silence", "info")  # fmt: skip

    # ----------------------------------------------------------------------- frames

    def frame(self) -> None:
        """The periodic callback: run as many ticks as the speed asks for, then draw them if
        the browser has painted the frames sent before."""
        if not self.playing:
            return
        if self.session.finished:
            self.pause()
            return
        if self._answer_due:  # a change came: its frame now, whatever the flow control says
            self._answer_due = False
            self._answer_frame()
            return
        now = time.perf_counter()
        try:
            if self.speed is None:
                self._run_for(FAST_BUDGET_S)
            else:
                period = self.session.scenario.integration.control_period
                self._owed_ticks += (now - self._last_wall) * self.speed / period
                # none while the frame answering a change has run ahead of the clock (the
                # ticks owed are then negative until the clock catches up)
                ticks = min(int(self._owed_ticks), 20_000)
                if ticks > 0:
                    self._owed_ticks -= ticks
                    self._take(self.session.advance(ticks))
        except FormationLabError as exc:  # pragma: no cover - the engine reports, not raises
            # logged too: a page that pauses itself says why in the server's log as well
            LOG.warning("a frame failed, the page paused: %s", exc)
            self._error(str(exc))
            self.pause()
        self._last_wall = now
        unpainted = self._sent - self.painted.seq
        if (
            unpainted < self._in_flight(now)
            or now - self._sent_at > RESEND_S
            or self.session.finished
        ):
            self._sent_at = now
            self._send()

    def _in_flight(self, now: float) -> int:
        """Frames the browser may have unpainted: IN_FLIGHT, fewer when it paints slowly (a
        large team in a software-rendered page, ~0.1 s a frame: the frames queued ahead of
        the one answering a change are what that change waits for), never fewer than 2 (one
        painted while the next travels: the browser never waits for the server)."""
        seq = self.painted.seq
        if seq > self._paints[0]:
            if self._paints[1] > 0:  # the mean time per frame painted, smoothed
                each = (now - self._paints[1]) / (seq - self._paints[0])
                self._paint_s = each if self._paint_s == 0 else 0.7 * self._paint_s + 0.3 * each
            self._paints = (seq, now)
        if self._paint_s <= 0:
            return IN_FLIGHT
        return max(2, min(IN_FLIGHT, 1 + int(BACKLOG_S / self._paint_s)))

    def _run_for(self, budget: float) -> None:
        """As fast as possible: engine calls of about FAST_CHUNK_S each, for ``budget`` s,
        each chunk taken at once and logged into buffers the calls reuse (fresh memory for
        ~10 MB a call cost the server a third of its time in page faults)."""
        start = time.perf_counter()
        every = self.session.loaded.timing.log_every
        while not self.session.finished and time.perf_counter() - start < budget:
            t = time.perf_counter()
            rows = -(-self._fast_ticks // every) + 1
            n = self.session.loaded.n_robots
            # two buffers in turn: the session sums a chunk's metrics from one while the
            # next chunk's ticks run into the other
            if (
                self._scratch is None
                or len(self._scratch[0]) < rows
                or self._scratch[0].shape[1] != n
            ):
                self._scratch = [np.empty((2 * rows, n, len(LOG_COLUMNS))) for _ in range(2)]
            self._scratch.reverse()
            self._take(self.session.advance(self._fast_ticks, out=self._scratch[0]))
            spent = time.perf_counter() - t
            if spent < FAST_CHUNK_S / 2:
                self._fast_ticks = min(self._fast_ticks * 2, 100_000)
            elif spent > FAST_CHUNK_S * 2:
                self._fast_ticks = max(1, self._fast_ticks // 2)

    def _take(self, chunk: Any) -> None:
        """Keep what the next frame sent draws of a chunk's rows (and stream them, with a
        stream): its last row, and the few rows the series take of it (copies: the chunk
        may be in a buffer the next chunk reuses)."""
        if self._stream is not None:
            self._stream.publish(self.session, chunk)
        self._moved = True
        if len(chunk.t):
            keep = _spread(len(chunk.t), SERIES_POINTS)
            self._pending.append(Chunk(chunk.t[keep], chunk.log[keep], chunk.frame[keep]))
            self._last_row = chunk.log[-1].copy()

    def _push(self, chunk: Any) -> None:
        """Take a chunk and draw it now (a single step, a paused page)."""
        self._take(chunk)
        self._send(force=True)

    def _send(self, force: bool = False, answer: bool = False) -> None:
        """Draw what was simulated since the last frame sent: the team every frame, the
        series, trails and status a few times a second, the metrics every few seconds. A
        frame that ``answer``s a change carries the team only (the rest follows with the
        next frame): the metrics of a long run of 200 robots take 50-340 ms (measured, 17 s
        into large-team), a wait the change's frame would have behind them."""
        now = time.perf_counter()
        done = force or self.session.finished or not self.playing
        if answer and not done:
            if self._moved:
                self._draw_team()
            return
        trail = False
        if self._pending and (done or now - self._series_at >= SERIES_S):
            self._series_at = now
            self._stream_series(self._pending)
            self._pending = []
            trail = True
        pose = None
        if self._moved:
            pose = self._draw_team()
            self._mark_switches()
        if trail:  # the trails grow with the series, where the team stands
            self.trails.add((pose or self.session.pose()).hand)
            self.trail_src.data = self.trails.data(self.trail_colors)
        if done or now - self._status_at >= STATUS_S:
            self._status_at = now
            self._show_status()
        if now >= self._metrics_due or self.session.finished:
            self._show_metrics()
            # the metrics of a long run cost more: never more than 5 % of the time on them
            self._metrics_due = now + max(METRICS_S, 20 * (time.perf_counter() - now))

    def _stream_series(self, chunks: list[Any], points: int = SERIES_POINTS) -> None:
        """Append a few rows of ``chunks`` (``points``, evenly spaced, the newest included)
        to the series; only those rows are copied (a fast run's chunks are large)."""
        sizes = np.array([len(c.t) for c in chunks])
        rows = _spread(int(sizes.sum()), points)
        which = np.searchsorted(np.cumsum(sizes), rows, side="right")
        within = rows - (np.cumsum(sizes) - sizes)[which]
        sub = np.stack([chunks[c].log[r] for c, r in zip(which, within, strict=True)])
        t = np.array([chunks[c].t[r] for c, r in zip(which, within, strict=True)])
        e = formation_error(sub)
        s = shape_error(sub, self.edges) if len(self.edges) else np.zeros_like(e)
        floor = 1e-12
        self.err_src.stream(
            {"t": t, "e": np.maximum(e, floor), "shape": np.maximum(s, floor)},
            rollover=SERIES,
        )
        h = sub[:, :, [COL["hx"], COL["hy"]]] - sub[:, :, [COL["hx_d"], COL["hy_d"]]]
        robot_e = np.hypot(h[..., 0], h[..., 1])
        self.robot_err_src.stream(
            {"t": t, **{f"e{i}": np.maximum(robot_e[:, i], floor) for i in range(self.shown)}},
            rollover=SERIES,
        )
        self.motion_src.stream(
            {
                "t": t,
                **{
                    f"{k}{i}": sub[:, i, COL[col]]
                    for i in range(self.shown)
                    for k, col in (("th", "theta"), ("v", "v"), ("F", "F"), ("tau", "tau"))
                },
            },
            rollover=SERIES,
        )

    def _draw_team(self) -> Any:
        """The team where the run stands (:meth:`Session.pose`: at every tick, logged or
        not), with the desired points and links of the last row logged; only what moves is
        sent once the team is on the page (its colours and numbers stay), in single precision
        (drawn, never computed with). Returns the pose drawn."""
        pose = self.session.pose()
        self._moved = False
        x, y, th = pose.body[:, 0], pose.body[:, 1], pose.body[:, 2]
        r = self.radius
        n = len(x)
        team = {
            "x": x.astype(np.float32),
            "y": y.astype(np.float32),
            "hx": (x + r * np.cos(th)).astype(np.float32),
            "hy": (y + r * np.sin(th)).astype(np.float32),
            "seq": np.full(n, self._sent + 1, dtype=np.int32),
            "gen": np.full(n, self._changes, dtype=np.int32),
        }
        if len(self.robot_src.data["label"]) == n:
            self.robot_src.data.update(team)
        else:
            self.robot_src.data = {**team, "r": r, "c": self.colors,
                                   "label": [str(i + 1) for i in range(n)]}  # fmt: skip
        self._sent += 1
        last = self._last_row
        if last is None:
            return pose
        self.slot_src.data = {
            "x": last[:, COL["hx_d"]].astype(np.float32),
            "y": last[:, COL["hy_d"]].astype(np.float32),
        }
        # a robot out of the formation (failed, or not joined yet) has no slot and no links
        held = np.isfinite(last[:, COL["hx_d"]])
        ends = self._links[held[self._links[:, 0]] & held[self._links[:, 1]]]
        hand = pose.hand.astype(np.float32)
        self.edge_src.data = {
            "x0": hand[ends[:, 0], 0], "y0": hand[ends[:, 0], 1],
            "x1": hand[ends[:, 1], 0], "y1": hand[ends[:, 1], 1],
        }  # fmt: skip
        return pose

    def _mark_switches(self) -> None:
        for t in self.session.switch_times[self._fired :]:
            self.err_fig.add_layout(
                Span(
                    location=float(t), dimension="height", line_color="#2ca02c", line_dash="dashed"
                )
            )
            self._fired += 1

    def _replay(self) -> None:
        """Redraw the run so far (after the plots were rebuilt)."""
        so_far = self.session.logged()
        if so_far is not None:
            self._stream_series([so_far], points=SERIES)
            self._last_row = so_far.log[-1].copy()  # not a view holding the run
            self._draw_team()

    # ----------------------------------------------------------------------- text

    def _show_status(self) -> None:
        s = self.session
        state = (
            "diverged"
            if s.diverged
            else "finished"
            if s.finished
            else ("playing" if self.playing else "paused")
        )
        t, tick = s.time, s.tick
        if s.diverged:  # the run stops where it diverged
            t = s.diverged_at
            tick = round(t / s.scenario.integration.control_period)
        self.status.object = (
            f"**t = {t:.2f} s** · tick {tick} · {state} · "
            f"{s.scenario.n_robots} robots · {s.scenario.law.name} law"
        )

    def _show_verdict(self, fresh: bool = False) -> None:
        """The predictor's verdict for the setting in force, then what is responsible when
        it does not converge well (a few more models), then its critical values T* and τ*
        (a search, the slowest): each computed beside the frames as soon as the one before
        is shown, each shown as it comes (a newer change supersedes them all); all at once
        without an executor or a live page. ``fresh``: a new scenario (loaded, reset,
        restarted), whose pane starts empty rather than with the last verdict struck.

        Never computed in the server's thread while it serves a page: the first page
        arrives without it (the server asked for it when it started, so it is usually
        ready before the page is drawn), and a page opened or reloaded with a large team
        would hold every page's frames for as long as its prediction takes."""
        self._asked += 1
        doc = pn.state.curdoc
        if self._predictor is None or doc is None or doc.session_context is None:
            scenario = self.session.scenario
            self.verdict.object = "".join(stage(scenario) for stage in VERDICT_STAGES)
            return
        last = "" if fresh else self.verdict.object.split("  \n", 1)[-1]
        self.verdict.object = "*predicting…*  \n" + last
        # the searches asked for an older setting and not started yet are dropped: a dragged
        # slider queued one per step, each seconds of the searcher's process (a search under
        # way finishes; its answer is superseded)
        for future in self._searches:
            future.cancel()
        self._searches = []
        # A setting of this page still in the predictor: the newest goes next, not each one
        # in turn (a dragged slider asks dozens of times; each costs a 200-robot team ~0.5 s
        # of prediction and seconds of search, on the CPUs the page and its browser share).
        if not self._predicting:
            self._predict(doc)

    def _predict(self, doc: Any) -> None:
        """The verdict pane's parts for the setting in force, one after the other (see
        :meth:`_show_verdict`); superseded by a newer one at a part's end."""
        scenario, asked = self.session.scenario, self._asked
        self._predicting, self._started = True, asked
        # (what computes the next part, where); the first part replaces the pane's text
        stages = [(_verdict_text, self._predictor), (_responsible_text, self._predictor),
                  (_bounds_text, self._searcher), (_loss_text, self._searcher)]  # fmt: skip

        def shown(text: str, k: int) -> None:
            if asked != self._asked:  # superseded by a newer change or scenario
                if stages[k][1] is self._predictor:  # it held the predictor: the newest now
                    self._predicting = False
                if not self._predicting and self._started != self._asked:
                    self._predict(doc)
                return
            first = stages[k][0] is _verdict_text
            self.verdict.object = text if first else self.verdict.object + text
            if k + 1 < len(stages):
                # a search in the searcher's process does not hold back the next verdict
                self._predicting = stages[k + 1][1] is self._predictor
                ask(k + 1)
            else:
                self._predicting = False

        def ask(k: int) -> None:
            job, where = stages[k]

            def done(future: Future) -> None:
                if future.cancelled():  # the server is stopping, or a newer setting came
                    return
                if future.exception() is not None:
                    LOG.error("the predictor failed: %s", future.exception())
                    text = f"  \npredictor failed: {future.exception()}"
                else:
                    text = future.result()
                try:
                    doc.add_next_tick_callback(partial(shown, text, k))
                except Exception:  # the page closed meanwhile
                    LOG.debug("verdict for a closed page dropped")

            future = where.submit(job, scenario)
            if where is self._searcher and where is not self._predictor:
                self._searches = [f for f in self._searches if not f.done()] + [future]
            future.add_done_callback(done)

        ask(0)

    def _show_metrics(self) -> None:
        """The run's metrics so far (a few headline ones; the files have them all)."""
        team = self.session.team_metrics()
        keys = (
            "final_error_m",
            "max_error_m",
            "settling_time_s",
            "min_separation_m",
            "min_clearance_m",
            "collisions",
            "diverged",
            "saturated_fraction",
        )
        rows = [f"| {k} | {_cell(team.get(k))} |" for k in keys if k in team]
        self.metrics.object = "\n".join(["| metric (so far) | value |", "| --- | --- |", *rows])

    def _error(self, text: str, kind: str = "error") -> None:
        self.message.object = f"{kind}: {text}"
        self.message.visible = True

    # ----------------------------------------------------------------------- files

    def _saved_yaml(self) -> io.StringIO:
        return io.StringIO(
            yaml.safe_dump(self.session.scenario_data(), sort_keys=False, allow_unicode=True)
        )

    def _run_file(self, name: str) -> io.BytesIO:
        """Write the run so far into the work folder and hand one of its files over."""
        import tempfile

        from formationlab.viz.report import save_figures, write_report

        result = self.session.result()
        folder = Path(tempfile.mkdtemp(prefix="session-", dir=self.workdir))
        result.write_files(folder)
        if name == "report.html":
            write_report(result, folder, save_figures(result, folder))
        return io.BytesIO((folder / name).read_bytes())


#: The predictor process's last compiled scenario: the next one, usually the same scenario with
#: one value changed, compiles reusing its pieces (a scenario arrives without its compiled
#: form; see Scenario.__getstate__).
_LAST_COMPILED: list[Any] = []


def _compile_after_last(scenario: Any) -> None:
    """Compile ``scenario`` lending the pieces of this process's last one."""
    scenario.compile(previous=_LAST_COMPILED[0] if _LAST_COMPILED else None)
    _LAST_COMPILED[:] = [scenario.compile()]


#: The predictor process's last prediction, with its scenario: the verdict pane's second part
#: asks again for the prediction its first part made.
_LAST_PREDICTION: list[Any] = []


def _prediction(scenario: Any) -> Any:
    """The prediction for ``scenario`` (compiled reusing this process's last scenario)."""
    from formationlab.analysis import predict

    if _LAST_PREDICTION and _LAST_PREDICTION[0] == scenario:
        return _LAST_PREDICTION[1]
    _compile_after_last(scenario)
    p = predict(scenario)
    _LAST_PREDICTION[:] = [scenario, p]
    return p


def warm_predictor(scenario: Any = None) -> int:
    """A predictor process's first job: import the analysis, and predict ``scenario`` (kept:
    the page that opens it asks for that verdict next). Returns the process id.

    Examples
    --------
    >>> import os
    >>> import formationlab as fl
    >>> warm_predictor(fl.get_scenario("line-forward")) == os.getpid()  # here, in this process
    True
    """
    import os

    import formationlab.analysis.bounds
    import formationlab.analysis.loss  # noqa: F401  (imported for later jobs)

    if scenario is not None:
        _verdict_text(scenario)
    return os.getpid()


def _verdict_text(scenario: Any) -> str:
    """The verdict pane's first part: the prediction (verdict, decay, oscillation)."""
    try:
        p = _prediction(scenario)
    except FormationLabError as exc:
        return f"predictor: {exc}"
    return f"**predicted: {p.verdict}**  \n" + "  \n".join(p.explain([]).splitlines())


def _responsible_text(scenario: Any) -> str:
    """The verdict pane's second part, when the setting does not converge well: what the
    verdict becomes without each suspect factor, and the one responsible. Empty otherwise
    (for a large team the suspects are most of the work: 3 more models of 101 modes each).
    """
    try:
        p = _prediction(scenario)
    except FormationLabError:
        return ""  # the first part said why
    if p.verdict == "converges":
        return ""
    suspects = p.suspects()
    lines = [f"{what}: {other.summary()}" for what, other in suspects]
    responsible = p.responsible(suspects)
    if responsible:
        lines.append(f"**responsible: {responsible}**")
    return "".join(f"  \n{line}" for line in lines)


def _bounds_text(scenario: Any) -> str:
    """The verdict pane's second part: T*, τ*, and a warning near either."""
    from formationlab.analysis.bounds import critical_values, within

    try:
        _compile_after_last(scenario)
        b = critical_values(scenario)
    except FormationLabError as exc:
        return f"  \ncritical values: {exc}"
    g = scenario.compile().timing
    latency = max(g.latency_own, g.latency_neighbour)

    def show(name: str, bound: float | None, now: float) -> str:
        if bound is None:
            return f"{name}: none below 10 s"
        if bound == 0:
            return f"{name}: none converges"
        near = " — **within 10 %**" if within(now, bound) else ""
        return f"{name} = {bound:.4g} s (now {now:g} s){near}"

    return (
        "  \n**critical:** "
        + show("T*", b.control_period, g.control_period)
        + " · "
        + show("τ*", b.latency, latency)
    )


def _loss_text(scenario: Any) -> str:
    """The verdict pane's last part, under packet loss: its mean-square stability (without
    the critical loss, a scan of a few dozen solves). Empty without loss."""
    if not scenario.comms.loss:
        return ""
    from formationlab.analysis.loss import mean_square

    try:
        ms = mean_square(scenario, critical=False)
    except FormationLabError as exc:
        return f"  \nmean square: {exc}"
    head = f"  \n**under {ms.loss:g} packet loss (mean square):** "
    if ms.stable is None:
        return head + f"not computed — {ms.why}"
    rate = ms.decay_rate_per_s
    if ms.stable:
        return head + f"stable, RMS error ×1/e every {1 / rate:.3g} s"
    return (
        head
        + "**diverges** — the spread of the runs grows"
        + (f", ×e every {-1 / rate:.3g} s" if rate < 0 else "")
    )


#: The verdict pane's parts, in the order they are computed and shown.
VERDICT_STAGES = (_verdict_text, _responsible_text, _bounds_text, _loss_text)


def _spread(total: int, points: int) -> np.ndarray:
    """Indices of ``points`` rows of ``total`` (≥ 1), evenly spaced, the last included."""
    return np.unique(np.linspace(total - 1, 0, min(points, total)).round().astype(int))


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "—" if value is None else str(value)


def _decode(data: bytes | None) -> str:
    if not data:
        return ""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return "\x00not utf-8"  # refused by the YAML reader with its own message
