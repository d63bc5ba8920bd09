"""Animations of a run: a GIF (Pillow) or an mp4 (ffmpeg), drawn without pyplot.

Each frame shows the world, the robots to scale as discs with a heading tick, their trails,
the desired slots joined by the topology edges, and the time. The rows of the log are
subsampled evenly to at most ``max_frames`` frames (first and last row always included), so
the playback speed is ``duration / (frames / fps)`` times real time (written in the frame).

The figure is rendered with the Agg canvas directly, without ``FuncAnimation``: the static part
(axes, ticks, world, title) is drawn once and kept as a pixel buffer, and each frame restores
it and draws only the handful of moving artists (trails, discs, headings, slots, clock) on
top. GIF frames share one palette built from the last frame (which holds every colour: all
trails are drawn), so encoding is a cheap lookup.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.transforms import ScaledTranslation
from PIL import Image

from formationlab.errors import ConfigError, FormationLabError
from formationlab.metrics import LOG_COLUMNS, formation_error
from formationlab.result import SimulationResult
from formationlab.rundir import atomic_path
from formationlab.viz._common import (
    FORMATION_COLOR,
    LABEL_ROBOTS,
    draw_world,
    figure_size,
    robot_color,
    run_title,
    view_limits,
)

__all__ = ["AnimationError", "animate", "find_ffmpeg", "frame_rows"]

_X, _Y, _TH = (LOG_COLUMNS.index(c) for c in ("x", "y", "theta"))
_HXD, _HYD = LOG_COLUMNS.index("hx_d"), LOG_COLUMNS.index("hy_d")

#: Trail points drawn per robot at most (the trail is subsampled to this many rows).
_TRAIL_POINTS = 600


class AnimationError(FormationLabError):
    """An animation could not be written (e.g. no ffmpeg for an mp4).

    Examples
    --------
    >>> from formationlab.errors import FormationLabError
    >>> issubclass(AnimationError, FormationLabError)
    True
    """


def frame_rows(n_rows: int, max_frames: int) -> np.ndarray:
    """Evenly spaced row indices, at most ``max_frames``, first and last row included.

    Examples
    --------
    >>> frame_rows(10, 4).tolist()
    [0, 3, 6, 9]
    >>> frame_rows(3, 200).tolist()
    [0, 1, 2]
    """
    if max_frames < 2:
        raise ConfigError("max_frames", max_frames, "an integer >= 2")
    count = min(n_rows, int(max_frames))
    return np.unique(np.round(np.linspace(0, n_rows - 1, count)).astype(np.int64))


def find_ffmpeg() -> str | None:
    """Path of an ffmpeg executable: on ``PATH``, else the one in ``imageio-ffmpeg``, else None.

    Examples
    --------
    >>> exe = find_ffmpeg()  # None when there is none: mp4 animations then fail
    >>> exe is None or Path(exe).exists()
    True
    """
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # type: ignore[import-not-found]
    except ImportError:
        return None
    try:
        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:
        return None


class _Scene:
    """The figure and the artists updated per frame."""

    def __init__(self, result: SimulationResult, dpi: float, size: float, speedup: float) -> None:
        self.result = result
        limits = view_limits([result], min_ratio=0.5, max_ratio=1.0)
        ratio = (limits[3] - limits[2]) / (limits[1] - limits[0])
        long_side = min(size / np.sqrt(ratio), 1.4 * size)  # about size² of area
        w, h = figure_size(limits, long_side, extra_h=0.35, min_ratio=0.5, max_ratio=1.0)
        # Whole pixels, even (what H.264 wants).
        w, h = (2 * round(v * dpi / 2) / dpi for v in (w, h))
        self.fig = Figure(figsize=(w, h), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0.085, 0.08, 0.89, 0.84))
        self.ax = ax
        draw_world(ax, result.world, legend=False)
        ax.set_xlim(limits[0], limits[1])
        ax.set_ylim(limits[2], limits[3])
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=7)
        ax.set_xlabel("x [m]", fontsize=8, labelpad=1)
        ax.set_ylabel("y [m]", fontsize=8, labelpad=1)
        ax.grid(True, lw=0.4, alpha=0.35)
        ax.set_title(run_title(result), fontsize=9, loc="left")
        ax.set_title(f"{speedup:.3g}× real time", fontsize=8, loc="right", color="#555555")
        n = result.n_robots
        colors = np.array([to_rgba(robot_color(i)) for i in range(n)])
        self.trails = LineCollection([], colors=colors, linewidths=1.0, alpha=0.75, zorder=3)
        ax.add_collection(self.trails, autolim=False)
        self.edges = LineCollection([], colors=FORMATION_COLOR, linewidths=0.8,
                                    alpha=0.5 if n <= LABEL_ROBOTS else 0.2,
                                    zorder=3.5)  # fmt: skip
        ax.add_collection(self.edges, autolim=False)
        self.slots = ax.scatter(
            np.zeros(n), np.zeros(n), s=14 if n <= 50 else 4, marker="D", facecolors="white",
            edgecolors=colors, linewidths=1.0, zorder=4,
        )  # fmt: skip
        face = colors.copy()
        face[:, 3] = 0.85
        r = result.radius
        self.discs = EllipseCollection(
            2 * r, 2 * r, np.zeros(n), units="xy", offsets=np.zeros((n, 2)),
            offset_transform=ax.transData, facecolors=face, edgecolors=colors, linewidths=0.8,
            zorder=5,
        )  # fmt: skip
        ax.add_collection(self.discs, autolim=False)
        self.heading = LineCollection([], colors="black", linewidths=1.0, zorder=5.1)
        ax.add_collection(self.heading, autolim=False)
        # Robot numbers as mathtext markers (cached paths: far cheaper to draw than texts),
        # shifted up-right of the disc by a fixed offset in points.
        self.numbers = []
        if n <= LABEL_ROBOTS:
            shift = ax.transData + ScaledTranslation(6 / 72, 6 / 72, self.fig.dpi_scale_trans)
            self.numbers = [
                ax.plot([0.0], [0.0], ls="", marker=f"${i + 1}$", ms=5 if i < 9 else 8,
                        color=robot_color(i), transform=shift, zorder=7)[0]
                for i in range(n)
            ]  # fmt: skip
        ax.text(  # the clock's box, static; its text (below) has none: cheaper per frame
            0.99, 0.985, " " * 44, transform=ax.transAxes, ha="right", va="top", fontsize=7.5,
            family="monospace", zorder=8,
            bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "#cccccc", "alpha": 0.9},
        )  # fmt: skip
        self.clock = ax.text(
            0.99, 0.985, "", transform=ax.transAxes, ha="right", va="top", fontsize=7.5,
            family="monospace", zorder=8.1,
        )  # fmt: skip
        self.dynamic = [self.trails, self.edges, self.slots, self.discs, self.heading,
                        *self.numbers, self.clock]  # fmt: skip
        for artist in self.dynamic:
            artist.set_animated(True)
        self.canvas.draw()  # everything static, once
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.error = formation_error(result.log)
        stride = max(1, result.n_rows // _TRAIL_POINTS)
        self.trail_rows = np.arange(0, result.n_rows, stride)
        self.x = result.log[:, :, _X]
        self.y = result.log[:, :, _Y]
        self.theta = result.log[:, :, _TH]

    def update(self, row: int) -> None:
        res = self.result
        x, y, th = self.x[row], self.y[row], self.theta[row]
        rows = self.trail_rows[self.trail_rows < row]
        rows = np.append(rows, row)
        self.trails.set_segments(
            [np.column_stack([self.x[rows, i], self.y[rows, i]]) for i in range(res.n_robots)]
        )
        hx, hy = res.log[row, :, _HXD], res.log[row, :, _HYD]
        self.slots.set_offsets(np.column_stack([hx, hy]))
        if res.edges.size:
            a, b = res.edges[:, 0], res.edges[:, 1]
            self.edges.set_segments(
                np.stack([np.column_stack([hx[a], hy[a]]), np.column_stack([hx[b], hy[b]])], 1)
            )
        self.discs.set_offsets(np.column_stack([x, y]))
        tick = 1.7 * res.radius
        tips = np.column_stack([x + tick * np.cos(th), y + tick * np.sin(th)])
        self.heading.set_segments(np.stack([np.column_stack([x, y]), tips], axis=1))
        for i, label in enumerate(self.numbers):
            label.set_data([x[i] + 0.7 * res.radius[i]], [y[i] + 0.7 * res.radius[i]])
        t = res.t[row]
        text = f"t = {t:6.1f} s  e = {self.error[row]:8.2e} m"
        if res.switch_times:
            fired = sum(1 for s in res.switch_times if s is not None and s <= t + 1e-9)
            text += f"  S {fired}/{len(res.switch_times)}"
        else:
            text += " " * 7
        self.clock.set_text(text)

    def render(self) -> np.ndarray:
        self.canvas.restore_region(self.background)
        for artist in self.dynamic:
            self.ax.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()


def animate(
    result: SimulationResult,
    path: str | os.PathLike[str],
    fps: float = 20,
    max_frames: int = 200,
    *,
    dpi: float = 80,
    size: float = 6.0,
) -> Path:
    """Write an animation of ``result`` to ``path`` (.gif, or .mp4 with ffmpeg) and return it.

    Parameters
    ----------
    result : SimulationResult
    path : path-like
        Ends in ``.gif`` (written with Pillow) or ``.mp4`` (H.264 through ffmpeg: on ``PATH``
        or from the ``imageio-ffmpeg`` package, see :func:`find_ffmpeg`).
    fps : float, default 20
        Frames per second of the playback.
    max_frames : int, default 200
        Rows are subsampled evenly to at most this many frames (>= 2).
    dpi, size : float
        Resolution and the figure's long side in inches (default 6 in at 80 dpi: 480 px).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ConfigError
        For another suffix, ``fps <= 0`` or ``max_frames < 2``.
    AnimationError
        For an mp4 when no ffmpeg is found (nothing is written), or when ffmpeg fails.

    Examples
    --------
    A five-frame GIF of a one-second run, small:

    >>> import tempfile
    >>> import formationlab as fl
    >>> tmp = tempfile.TemporaryDirectory()
    >>> res = fl.simulate("line-forward", integration__duration=1.0)
    >>> gif = animate(res, Path(tmp.name) / "team.gif", max_frames=5, dpi=30, size=3.0)
    >>> gif.name, Image.open(gif).n_frames
    ('team.gif', 5)
    >>> tmp.cleanup()
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ConfigError("path", str(path), "a file name ending in .gif or .mp4")
    if not fps > 0:
        raise ConfigError("fps", fps, "frames per second > 0")
    rows = frame_rows(result.n_rows, max_frames)
    ffmpeg = None
    if suffix == ".mp4":
        ffmpeg = find_ffmpeg()
        if ffmpeg is None:
            raise AnimationError(
                f"cannot write {path}: mp4 needs ffmpeg, and none was found on PATH nor in the "
                "imageio-ffmpeg package (pip install imageio-ffmpeg), or write a .gif instead"
            )
    playback = len(rows) / fps
    speedup = result.duration / playback if playback > 0 else 1.0
    scene = _Scene(result, dpi=dpi, size=size, speedup=speedup)
    path.parent.mkdir(parents=True, exist_ok=True)
    if ffmpeg is not None:
        _write_mp4(scene, rows, fps, path, ffmpeg)
    else:
        _write_gif(scene, rows, fps, path)
    return path


def _write_gif(scene: _Scene, rows: np.ndarray, fps: float, path: Path) -> None:
    scene.update(int(rows[-1]))
    palette = Image.fromarray(scene.render()).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    frames = []
    for row in rows:
        scene.update(int(row))
        image = Image.fromarray(scene.render())
        frames.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    duration = max(20, round(1000.0 / fps / 10) * 10)  # GIF delays are in 1/100 s
    with atomic_path(path) as tmp:  # a killed run leaves no half-written file
        frames[0].save(
            tmp, format="GIF", save_all=True, append_images=frames[1:], duration=duration,
            loop=0, optimize=False, disposal=1,
        )  # fmt: skip


def _write_mp4(scene: _Scene, rows: np.ndarray, fps: float, path: Path, ffmpeg: str) -> None:
    scene.update(int(rows[0]))
    first = scene.render()
    h, w = first.shape[:2]
    with atomic_path(path) as tmp:  # a killed or failed ffmpeg leaves no half-written file
        cmd = [
            ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
            "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-",
            "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white", "-c:v", "libx264",
            "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(tmp),
        ]  # fmt: skip
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        assert proc.stdin is not None
        try:
            proc.stdin.write(first.tobytes())
            for row in rows[1:]:
                scene.update(int(row))
                proc.stdin.write(scene.render().tobytes())
            proc.stdin.close()
        except BrokenPipeError:
            pass
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
        if proc.wait() != 0:
            raise AnimationError(f"ffmpeg failed writing {path}: {err.strip()[:300]}")
