"""Plots, animation and HTML reports (formationlab.viz): files, artists, self-containment."""

from __future__ import annotations

import base64
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image, ImageSequence

import formationlab as fl
from formationlab.errors import ConfigError
from formationlab.metrics import LOG_COLUMNS
from formationlab.result import SimulationResult
from formationlab.viz import (
    FIGURE_FILES,
    AnimationError,
    animate,
    format_value,
    plot_compare,
    plot_compare_trajectories,
    plot_errors,
    plot_heading_speed,
    plot_inputs,
    plot_trajectories,
    save_figures,
    write_compare_report,
    write_report,
)
from formationlab.viz import animation as animation_module
from formationlab.viz._common import PALETTE, relative_heading
from formationlab.viz.animation import frame_rows

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# A short run with a wall + door, an obstacle and three time-triggered switches, of which
# the last one (t = 1000 s) never fires.
SCENARIO = {
    "name": "viz-test",
    "description": "door, obstacle and three switches (one never fires)",
    "robots": {"count": 4},
    "law": {"name": "coupled"},
    "formation": {"shape": "wedge", "spacing": 2.0},
    "motion": {
        "kind": "path",
        "cruise_speed": 1.0,
        "max_accel": 0.5,
        "path": [{"kind": "forward", "distance": 12.0}],
    },
    "world": {
        "walls": [
            {
                "name": "wall",
                "start": [8, -10],
                "end": [8, 10],
                "doors": [{"name": "door", "at": 10, "width": 4.0}],
            }
        ],
        "obstacles": [{"name": "box", "center": [6, 8], "size": [2, 2]}],
    },
    "plan": [
        {"trigger": {"kind": "time", "at": 2.0}, "formation": {"shape": "column"}},
        {"trigger": {"kind": "time", "at": 9.0}, "formation": {"shape": "wedge"}},
        {"trigger": {"kind": "time", "at": 1000.0}, "formation": {"shape": "line"}},
    ],
    "initial": {"offset": [-0.5, 0.2]},
    "integration": {"duration": 16.0},
}


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return fl.simulate(SCENARIO)


@pytest.fixture(scope="module")
def plain() -> SimulationResult:
    """No world, no plan: three robots settling onto a static line."""
    return fl.simulate(
        {"name": "plain", "robots": {"count": 3}, "initial": {"offset": [0.4, -0.3]},
         "integration": {"duration": 8.0}}
    )  # fmt: skip


@pytest.fixture(scope="module")
def figures(result: SimulationResult, tmp_path_factory: pytest.TempPathFactory) -> dict:
    return save_figures(result, tmp_path_factory.mktemp("figures"))


def _lines(fig: Figure, gid: str, axes: int = 0) -> list:
    return [line for line in fig.axes[axes].lines if line.get_gid() == gid]


def _collections(fig: Figure, gid: str) -> list:
    return [c for c in fig.axes[0].collections if c.get_gid() == gid]


# --------------------------------------------------------------------------- figures


def test_scenario_fires_two_of_three_switches(result: SimulationResult) -> None:
    assert result.switch_times[:2] == [2.0, 9.0] and result.switch_times[2] is None
    assert result.world is not None


def test_save_figures_writes_valid_pngs_of_the_figure_size(
    result: SimulationResult, figures: dict
) -> None:
    assert list(figures) == list(FIGURE_FILES)
    makers = {"trajectories": plot_trajectories, "errors": plot_errors,
              "heading_speed": plot_heading_speed, "inputs": plot_inputs}  # fmt: skip
    for name, path in figures.items():
        assert path.name == FIGURE_FILES[name]
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        w, h = makers[name](result).get_size_inches() * 100  # saved at dpi 100
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert image.format == "PNG"
            assert image.size == (round(w), round(h))


def test_trajectories_have_one_path_and_hand_path_per_robot(result: SimulationResult) -> None:
    fig = plot_trajectories(result)
    paths = _lines(fig, "robot-path")
    assert [p.get_label() for p in paths] == ["robot 1", "robot 2", "robot 3", "robot 4"]
    assert [p.get_color() for p in paths] == list(PALETTE[:4])
    np.testing.assert_array_equal(paths[2].get_xdata(), result.column("x")[:, 2])
    hands = _lines(fig, "hand-path")
    assert len(hands) == 4 and all(h.get_linestyle() == "--" for h in hands)
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert "viz-test" in ax.get_title(loc="left") and "coupled" in ax.get_title(loc="left")
    legend = fig.legends[0] if fig.legends else ax.get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert {"robot 1", "robot 4", "wall", "door gap", "obstacle", "desired formation"} <= set(texts)


def test_trajectories_draw_world_robots_and_numbers(result: SimulationResult) -> None:
    fig = plot_trajectories(result)
    ax = fig.axes[0]
    walls = _lines(fig, "wall")
    assert len(walls) == 2  # the wall is split by its door gap
    gap = sorted(float(np.min(np.abs(w.get_ydata()))) for w in walls)
    assert gap == pytest.approx([2.0, 2.0])  # a 4 m door centred at y = 0
    assert len([p for p in ax.patches if p.get_gid() == "obstacle"]) == 1
    for gid in ("robots-start", "robots-end"):
        (discs,) = _collections(fig, gid)
        assert len(discs.get_offsets()) == 4
    numbers = [t.get_text() for t in ax.texts if t.get_gid() == "robot-number"]
    assert sorted(numbers) == ["1", "1", "2", "2", "3", "3", "4", "4"]


def test_formation_drawn_at_start_each_fired_switch_and_end(
    result: SimulationResult, plain: SimulationResult
) -> None:
    fired = sum(s is not None for s in result.switch_times)
    slots = _collections(plot_trajectories(result), "formation-slots")
    assert len(slots) == 2 + fired == 4
    # Each drawing is the desired hand points of its row: the first at t = 0.
    np.testing.assert_allclose(
        slots[0].get_offsets(), result.log[0, :, [LOG_COLUMNS.index("hx_d"),
                                                 LOG_COLUMNS.index("hy_d")]].T
    )  # fmt: skip
    assert len(_collections(plot_trajectories(plain), "formation-slots")) == 2
    assert len(_collections(plot_trajectories(result, formations=False), "formation-slots")) == 0


def test_trajectories_into_a_given_axes(result: SimulationResult) -> None:
    fig = Figure()
    ax = fig.add_subplot()
    assert plot_trajectories(result, ax=ax) is fig
    assert len([ln for ln in ax.lines if ln.get_gid() == "robot-path"]) == 4


def test_errors_plot_marks_switches_and_settling(result: SimulationResult) -> None:
    fig = plot_errors(result)
    top, bottom = fig.axes
    assert len(_lines(fig, "formation-error")) == 1 and len(_lines(fig, "shape-error")) == 1
    assert len([ln for ln in bottom.lines if ln.get_gid() == "robot-error"]) == 4
    switches = [ln.get_xdata()[0] for ln in top.lines if ln.get_gid() == "switch-line"]
    assert switches == [2.0, 9.0]
    settle = [ln for ln in top.lines if ln.get_gid() == "settling-time"]
    ts = result.metrics()["team"]["settling_time_s"]
    assert ts is not None and len(settle) == 1 and settle[0].get_xdata()[0] == ts
    assert top.get_yscale() == "log"  # the error decays over many decades


def test_heading_speed_and_inputs_have_one_line_per_robot(result: SimulationResult) -> None:
    fig = plot_heading_speed(result)
    assert len(_lines(fig, "heading", 0)) == 4 and len(_lines(fig, "speed", 1)) == 4
    assert len(_lines(fig, "reference-speed", 1)) == 1
    fig = plot_inputs(result)
    force, torque = _lines(fig, "force", 0), _lines(fig, "torque", 1)
    assert len(force) == 4 and len(torque) == 4
    assert all(ln.get_drawstyle() == "steps-post" for ln in force + torque)
    np.testing.assert_array_equal(torque[1].get_ydata(), result.column("tau")[:, 1])


def test_relative_heading_starts_in_half_open_range(result: SimulationResult) -> None:
    rel = relative_heading(result)
    assert np.all(rel[0] > -np.pi) and np.all(rel[0] <= np.pi)
    wrapped = relative_heading(result, wrap=True)
    finite = wrapped[np.isfinite(wrapped)]
    assert np.all(finite > -np.pi - 1e-12) and np.all(finite <= np.pi + 1e-12)


def test_plots_survive_a_diverged_log() -> None:
    rows, n = 40, 3
    t = np.linspace(0.0, 3.9, rows)
    log = np.zeros((rows, n, len(LOG_COLUMNS)))
    log[:, :, LOG_COLUMNS.index("y")] = np.arange(n) * 2.0
    log[:, :, LOG_COLUMNS.index("hx")] = np.exp(t)[:, None]
    log[-5:, :, :] = np.nan
    log[-6, 0, :] = np.inf
    r = SimulationResult(
        t=t, log=log, frame=np.zeros((rows, 9)), radius=np.full(n, 0.3),
        edges=np.array([[0, 1], [1, 2], [2, 0]]), diverged=True, diverged_at=3.9,
        switch_times=[], scenario={"name": "blow-up"},
    )  # fmt: skip
    for make in (plot_trajectories, plot_errors, plot_heading_speed, plot_inputs):
        make(r).savefig(Path("/dev/null"), format="png", dpi=40)


# --------------------------------------------------------------------------- animation


def test_frame_rows_are_even_and_bounded() -> None:
    rows = frame_rows(1601, 200)
    assert len(rows) == 200 and rows[0] == 0 and rows[-1] == 1600
    assert np.all(np.diff(rows) > 0)
    assert frame_rows(5, 200).tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(ConfigError):
        frame_rows(10, 1)


def test_gif_frames_read_back(result: SimulationResult, tmp_path: Path) -> None:
    path = animate(result, tmp_path / "run.gif", fps=10, max_frames=24)
    assert path == tmp_path / "run.gif"
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        frames = [frame.copy() for frame in ImageSequence.Iterator(gif)]
        assert 1 < len(frames) <= 24
        assert gif.info.get("duration") == 100  # 10 fps
    first, last = (np.asarray(f.convert("RGB")) for f in (frames[0], frames[-1]))
    assert first.shape == last.shape and not np.array_equal(first, last)


def test_mp4_without_ffmpeg_is_a_clear_error(
    result: SimulationResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(animation_module, "find_ffmpeg", lambda: None)
    with pytest.raises(AnimationError, match="ffmpeg"):
        animate(result, tmp_path / "run.mp4")
    assert not any(tmp_path.iterdir())
    with pytest.raises(ConfigError, match=r"\.gif or \.mp4"):
        animate(result, tmp_path / "run.avi")


# --------------------------------------------------------------------------- reports


class _Resources(HTMLParser):
    """Every URL-bearing attribute of a page, and its <img> sources."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.urls: list[tuple[str, str, str]] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.add(tag)
        for key, value in attrs:
            if key in ("src", "href", "srcset", "data", "action", "poster"):
                self.urls.append((tag, key, value or ""))
            if tag == "img" and key == "src":
                self.images.append(value or "")


def _check_self_contained(text: str) -> _Resources:
    page = _Resources()
    page.feed(text)
    assert not {"script", "link", "iframe", "object", "embed"} & page.tags
    assert 'src="http' not in text and "url(" not in text and "@import" not in text
    assert all(tag == "img" and key == "src" for tag, key, _ in page.urls)
    assert page.images
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1], validate=True)[:8] == PNG_SIGNATURE
    return page


def test_report_is_self_contained_with_metrics_plan_and_scenario(
    result: SimulationResult, tmp_path: Path
) -> None:
    path = write_report(result, tmp_path / "out")
    assert path == tmp_path / "out" / "report.html"
    for name in FIGURE_FILES.values():
        assert (tmp_path / "out" / name).read_bytes()[:8] == PNG_SIGNATURE
    text = path.read_text(encoding="utf-8")
    page = _check_self_contained(text)
    assert len(page.images) == len(FIGURE_FILES)
    team = result.metrics()["team"]
    assert "<h1>viz-test</h1>" in text and SCENARIO["description"] in text
    final = re.search(r"final_error_m</td><td[^>]*>([^<]*)</td>", text)
    assert final is not None and final.group(1) == format_value(team["final_error_m"])
    assert format_value(team["max_error_m"]) in text
    per_robot = re.search(r'id="robot-metrics">.*?<tbody>(.*?)</tbody>', text, re.S)
    assert per_robot is not None and per_robot.group(1).count("<tr>") == 4
    plan = re.search(r'id="plan">.*?<tbody>(.*?)</tbody>', text, re.S)
    assert plan is not None and plan.group(1).count("<tr") == 3
    assert "at t = 2 s" in plan.group(1) and ">2 s<" in plan.group(1) and "never" in plan.group(1)
    assert '<pre id="scenario-yaml">name: viz-test' in text


def test_report_embeds_given_images_and_is_reproducible(
    result: SimulationResult, figures: dict, tmp_path: Path
) -> None:
    images = {"errors": figures["errors"], "trajectories": figures["trajectories"]}
    one = write_report(result, tmp_path / "a", images).read_text(encoding="utf-8")
    two = write_report(result, tmp_path / "b", images).read_text(encoding="utf-8")
    assert one == two  # no date, no absolute paths
    page = _check_self_contained(one)
    # Known figures keep their canonical order whatever the dict order.
    expected = [base64.b64encode(figures[k].read_bytes()).decode() for k in FIGURE_FILES
                if k in images]  # fmt: skip
    assert [src.split(",", 1)[1] for src in page.images] == expected
    assert not (tmp_path / "a" / "inputs.png").exists()


def test_format_value() -> None:
    assert format_value(None) == "—" and format_value(False) == "no"
    assert format_value(12) == "12" and format_value(0.123456) == "0.1235"
    assert format_value(float("nan")) == "NaN" and format_value(float("inf")) == "∞"


@pytest.fixture(scope="module")
def gains() -> list[SimulationResult]:
    base = {"name": "gains", "robots": {"count": 3}, "initial": {"offset": [0.5, 0.0]},
            "integration": {"duration": 6.0}}  # fmt: skip
    return list(fl.simulate_batch([{**base, "law": {"name": "coupled", "kg": kg}}
                                   for kg in (0.5, 1.0, 4.0)]))  # fmt: skip


def test_compare_plots_have_one_curve_per_result(gains: list[SimulationResult]) -> None:
    labels = ["kg=0.5", "kg=1", "kg=4"]
    fig = plot_compare(gains, labels)
    curves = _lines(fig, "compare-curve")
    assert [c.get_label() for c in curves] == labels
    assert len({c.get_color() for c in curves}) == 3
    fig = plot_compare_trajectories(gains, labels)
    paths = _lines(fig, "compare-path")
    assert len(paths) == 9 and [p.get_label() for p in paths[::3]] == labels
    with pytest.raises(ConfigError):
        plot_compare(gains, labels[:2])


def test_compare_report_has_three_rows_and_embedded_figures(
    gains: list[SimulationResult], tmp_path: Path
) -> None:
    labels = ["kg=0.5", "kg=1", "kg=4"]
    rows = [{"label": lab, "final_error_m": r.metrics()["team"]["final_error_m"]}
            for lab, r in zip(labels, gains, strict=True)]  # fmt: skip
    path = write_compare_report(gains, labels, rows, tmp_path)
    for name in ("compare_errors.png", "compare_trajectories.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG_SIGNATURE
    text = path.read_text(encoding="utf-8")
    page = _check_self_contained(text)
    assert len(page.images) == 2
    table = re.search(r'id="compare-metrics">.*?<tbody>(.*?)</tbody>', text, re.S)
    assert table is not None and table.group(1).count("<tr>") == 3
    for lab, row in zip(labels, rows, strict=True):
        assert f"<td>{lab}</td>" in table.group(1)
        assert format_value(row["final_error_m"]) in table.group(1)
    differs = re.search(r'id="compare-differences">.*?<tbody>(.*?)</tbody>', text, re.S)
    assert differs is not None and "law.kg" in differs.group(1)
