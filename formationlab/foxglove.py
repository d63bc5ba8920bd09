"""Runs as MCAP files for Foxglove, written through foxglove-sdk with its well-known schemas.

``formationlab export RUN_DIR --to mcap`` (and ``formationlab run … --mcap``) turn a run's
files into one ``.mcap`` file (:data:`MCAP_FILE` in the run folder by default) that the
Foxglove app opens as it is: the world, the robots and the formation in the 3D panel, the
errors and inputs in the Plot panel, the plan's switches in the Log panel. Nothing here writes
a byte of the file format by hand: the channels, the schemas (``foxglove.SceneUpdate``,
``foxglove.FrameTransform``, ``foxglove.Log`` as protobuf; the time series as JSON with a JSON
Schema) and the MCAP writer are foxglove-sdk's (the ``foxglove`` extra:
``pip install formationlab[foxglove]``).

Conventions (REP-103, DESIGN §2): SI units, the fixed frame ``map`` is the world's x, y plane
with z up; robot i (1-based) is the frame ``robot_<i>``, its origin the body's centre, x its
heading; the formation frame is ``formation``. Every message's log time is the **simulation
time** ``t`` of its logged row, in nanoseconds from 0 (Foxglove shows it as a date in January
1970), and the messages of a file are written in time order. Topics (:func:`topics`):

``/tf`` (``foxglove.FrameTransform``)
    ``map → robot_<i>`` at every logged row, one message per robot: x, y of the body, yaw θ as
    the quaternion ``(0, 0, sin θ/2, cos θ/2)``.
``/formation/frame`` (``foxglove.FrameTransform``)
    ``map → formation``: the formation frame's reference point and heading ψ.
``/world`` (``foxglove.SceneUpdate``)
    Walls (boxes 0.1 m thick, 0.5 m high, the door gaps left open), doors (a green line across
    the gap) and obstacles (their outline, extruded like walls), in ``map``.
``/robots`` (``foxglove.SceneUpdate``)
    One entity per robot, frame-locked to ``robot_<i>`` (it moves with ``/tf``): a disc of the
    robot's radius, an arrow along its heading, its number, and its hand point when that is
    fixed in the robot's frame (:func:`body_offsets`: L ahead for the unicycle).
``/formation`` (``foxglove.SceneUpdate``)
    At every logged row, in ``map``: the topology's edges between the hand points ``h`` (and
    the hand points themselves when they are not drawn with the robots).
``/formation/slots`` (``foxglove.SceneUpdate``)
    The desired hand points ``h_d`` (translucent spheres) with the same edges, frame-locked to
    ``formation``: the shape the team is asked to hold, written when it changes (every row of
    a plan's morph, :func:`changed_rows`).
``/world``, ``/robots`` and ``/formation/slots`` are also written at t = 0 and every
:data:`KEYFRAME_S` seconds of simulation time, so that a panel opened (or a time seeked to)
anywhere has them.
``/metrics`` (JSON, schema ``formationlab.TeamMetrics``)
    ``formation_error`` (e(t), m) and ``shape_error`` (m) at every logged row.
``/robot_<i>/state`` (JSON, schema ``formationlab.RobotState``)
    Robot i at every logged row: ``error`` (‖h − h_d‖, m), ``x, y, theta, v, omega, F, tau,
    nu_x, nu_y`` (the columns of ``trajectory.parquet``, same units), and ``clearance`` (m) in
    a run with a world. Non-finite values (a diverged run) are ``null``.
``/events`` (``foxglove.Log``)
    The run (at t = 0), each plan switch when it fired, each timed event when it acted, each
    contact of a robot with the world, the divergence, the end of the run.

The resolved scenario is attached to the file (``scenario.yaml``) and summarised in its
``formationlab`` metadata record.

Examples
--------
>>> import tempfile
>>> from formationlab.simulation import simulate
>>> folder = Path(tempfile.mkdtemp())
>>> run = simulate("line-forward", integration__duration=1.0).save(folder / "run")
>>> summary = export_run(run)
>>> summary.path.name, summary.messages["/tf"] == 101 * 5
('run.mcap', True)
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import yaml

from formationlab.errors import ConfigError, FormationLabError, UnknownNameError
from formationlab.layout import LOG_BODY, LOG_DESIRED, LOG_F, LOG_HAND, LOG_NU, LOG_TAU
from formationlab.metrics import formation_error, robot_errors, shape_error
from formationlab.result import SCENARIO_FILE, TRAJECTORY_FILE, SimulationResult

__all__ = [
    "FORMATS",
    "KEYFRAME_S",
    "LIVE_PERIOD_S",
    "MCAP_FILE",
    "ROBOT_FIELDS",
    "TEAM_FIELDS",
    "ExportSummary",
    "LiveStream",
    "RunEvent",
    "body_offsets",
    "changed_rows",
    "export_run",
    "formation_scene",
    "json_rows",
    "keyframe_rows",
    "layout",
    "load_run",
    "require_sdk",
    "robot_scene",
    "robot_series",
    "run_events",
    "slot_offsets",
    "slots_scene",
    "team_series",
    "time_ns",
    "topics",
    "world_scene",
    "write_mcap",
    "yaw_quaternion",
]

#: The file ``export`` writes into the run folder when no ``--out`` is given (and ``run
#: --mcap`` beside the run's other files).
MCAP_FILE = "run.mcap"
#: Formats ``formationlab export --to`` writes.
FORMATS: tuple[str, ...] = ("mcap",)
#: ``/world`` and ``/robots`` are written again every this many seconds of simulation time.
KEYFRAME_S = 1.0
#: Fields of ``/robot_<i>/state`` (then ``clearance`` in a run with a world).
ROBOT_FIELDS: tuple[str, ...] = (
    "error", "x", "y", "theta", "v", "omega", "F", "tau", "nu_x", "nu_y",
)  # fmt: skip
#: Fields of ``/metrics``.
TEAM_FIELDS: tuple[str, ...] = ("formation_error", "shape_error")

_NS = 1_000_000_000
#: The robots' colours: the plots' (matplotlib's tab10, cycling).
_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)  # fmt: skip
_WALL_THICKNESS = 0.1
_WALL_HEIGHT = 0.5
_DISC_HEIGHT = 0.2
_POINT_Z = 0.25  # hand points and slots, above the discs
_ROBOT_UNITS = {
    "error": "‖h − h_d‖ [m]", "x": "body x [m]", "y": "body y [m]", "theta": "heading θ [rad]",
    "v": "forward speed [m/s]", "omega": "turn rate ω [rad/s]", "F": "body force [N]",
    "tau": "body torque [N·m]", "nu_x": "law output ν_x [m/s²]", "nu_y": "law output ν_y [m/s²]",
    "clearance": "disc-to-world clearance [m]",
}  # fmt: skip
_TEAM_UNITS = {
    "formation_error": "e(t) = sqrt(mean_i ‖h_i − h_i^d‖²) [m]",
    "shape_error": "sqrt(mean over edges ‖h̃_i − h̃_j‖²) [m]",
}


def require_sdk(field: str = "foxglove") -> ModuleType:
    """The foxglove-sdk package, or a one-line ConfigError saying how to install it.

    Parameters
    ----------
    field : str
        Names what needed it in the message (``"--mcap"``, ``"--to"``).

    Returns
    -------
    module
        ``foxglove``.

    Examples
    --------
    >>> require_sdk().__name__
    'foxglove'
    """
    try:
        import foxglove
        import foxglove.channels  # the typed channels
        import foxglove.messages
    except ImportError as exc:
        raise ConfigError(
            field, exc.name, "foxglove-sdk installed", "pip install formationlab[foxglove]"
        ) from None
    return foxglove


# --------------------------------------------------------------------------- arrays


def time_ns(t: Any) -> np.ndarray:
    """Simulation times in seconds as integer nanoseconds (the messages' log times).

    Parameters
    ----------
    t : array_like
        Seconds, ≥ 0.

    Returns
    -------
    numpy.ndarray
        int64 nanoseconds, rounded to the nearest.

    Examples
    --------
    >>> time_ns([0.0, 0.01, 95.0]).tolist()
    [0, 10000000, 95000000000]
    """
    return np.rint(np.asarray(t, dtype=np.float64) * _NS).astype(np.int64)


def yaw_quaternion(theta: Any) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` of rotations by ``theta`` about z (REP-103 yaw).

    Parameters
    ----------
    theta : array_like
        Angles in radians, any shape (not wrapped: the quaternion does not care).

    Returns
    -------
    numpy.ndarray
        ``theta.shape + (4,)``.

    Examples
    --------
    >>> yaw_quaternion(np.pi / 2).round(6).tolist()
    [0.0, 0.0, 0.707107, 0.707107]
    """
    half = 0.5 * np.asarray(theta, dtype=np.float64)
    zero = np.zeros_like(half)
    return np.stack([zero, zero, np.sin(half), np.cos(half)], axis=-1)


def keyframe_rows(t: Any, period: float = KEYFRAME_S) -> np.ndarray:
    """Rows at which the static scene is written: the first row at or after each multiple of
    ``period`` seconds from the first row's time.

    Parameters
    ----------
    t : array_like
        Row times in seconds, increasing.
    period : float
        Seconds between two writes (> 0).

    Returns
    -------
    numpy.ndarray
        Increasing int64 row indices, starting with 0.

    Examples
    --------
    >>> keyframe_rows([0.0, 0.4, 0.8, 1.2, 1.6, 2.0], period=1.0).tolist()
    [0, 3, 5]
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0, dtype=np.int64)
    marks = t[0] + period * np.arange(math.floor((t[-1] - t[0]) / period + 1e-9) + 1)
    rows = np.searchsorted(t, marks - 1e-9 * period, side="left")
    return np.unique(rows[rows < t.size]).astype(np.int64)


def robot_series(result: SimulationResult) -> tuple[tuple[str, ...], np.ndarray]:
    """The fields of ``/robot_<i>/state``: names, and values ``(rows, N, fields)``.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    names : tuple of str
        :data:`ROBOT_FIELDS`, then ``clearance`` when the run has one.
    values : numpy.ndarray
        float64.

    Examples
    --------
    >>> log = np.zeros((2, 1, 19)); log[:, 0, 9] = 3.0    # hand point 3 m off its slot
    >>> r = SimulationResult(t=[0.0, 0.1], log=log, frame=np.zeros((2, 9)), radius=[0.3],
    ...     edges=np.zeros((0, 2), int), diverged=False, diverged_at=None, switch_times=[],
    ...     scenario={})
    >>> names, values = robot_series(r)
    >>> names[:3], values.shape, float(values[0, 0, 0])
    (('error', 'x', 'y'), (2, 1, 10), 3.0)
    """
    log = result.log
    columns = [
        robot_errors(log),
        *(log[:, :, LOG_BODY + k] for k in range(5)),
        log[:, :, LOG_F],
        log[:, :, LOG_TAU],
        log[:, :, LOG_NU],
        log[:, :, LOG_NU + 1],
    ]
    names = ROBOT_FIELDS
    if result.clearance is not None:
        columns.append(result.clearance)
        names = (*names, "clearance")
    return names, np.stack(columns, axis=-1)


def team_series(result: SimulationResult) -> tuple[tuple[str, ...], np.ndarray]:
    """The fields of ``/metrics``: :data:`TEAM_FIELDS` and their values ``(rows, 2)``.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    names : tuple of str
    values : numpy.ndarray
        float64; the shape error is NaN (written ``null``) without edges.

    Examples
    --------
    >>> log = np.zeros((1, 2, 19)); log[0, 0, 9:11] = (3.0, 4.0)
    >>> r = SimulationResult(t=[0.0], log=log, frame=np.zeros((1, 9)), radius=[0.3, 0.3],
    ...     edges=np.array([[0, 1]]), diverged=False, diverged_at=None, switch_times=[],
    ...     scenario={})
    >>> team_series(r)[1].round(4).tolist()
    [[3.5355, 5.0]]
    """
    values = np.stack([formation_error(result.log), shape_error(result.log, result.edges)], -1)
    return TEAM_FIELDS, values


def json_rows(names: Sequence[str], values: Any) -> list[bytes]:
    """One JSON object per row of ``values`` (``(rows, len(names))``), as UTF-8 bytes:
    floats with 17 significant digits (they read back exactly), non-finite values as
    ``null``.

    Parameters
    ----------
    names : sequence of str
        The keys, in order.
    values : array_like
        ``(rows, len(names))`` numbers.

    Returns
    -------
    list of bytes

    Examples
    --------
    >>> json_rows(["a", "b"], [[0.5, 2.0], [float("nan"), 0.25]])
    [b'{"a":0.5,"b":2}', b'{"a":null,"b":0.25}']
    """
    array = np.asarray(values, dtype=np.float64).reshape(-1, len(names))
    # %.17g: exact, and twice as fast as repr's shortest form (measured)
    template = "{" + ",".join(f"{json.dumps(name)}:%.17g" for name in names) + "}"
    rows = array.tolist()
    if np.all(np.isfinite(array)):
        return [(template % tuple(row)).encode() for row in rows]
    finite = np.isfinite(array).all(axis=1).tolist()
    return [
        (template % tuple(row)).encode()
        if ok
        else json.dumps(
            {n: v if math.isfinite(v) else None for n, v in zip(names, row, strict=True)},
            separators=(",", ":"),
        ).encode()
        for row, ok in zip(rows, finite, strict=True)
    ]


# --------------------------------------------------------------------------- events


@dataclass(frozen=True)
class RunEvent:
    """One message of ``/events`` (a ``foxglove.Log``).

    Attributes
    ----------
    t : float
        When, simulation time in seconds.
    level : str
        How severe: a ``foxglove.messages.LogLevel`` name (``"Info"``, ``"Warning"``, …).
    name : str
        What it comes from (``formationlab.run``, ``formationlab.plan``, …).
    message : str
        The text.

    Examples
    --------
    >>> RunEvent(30.88, "Info", "formationlab.plan", "switch 1 fired").level
    'Info'
    """

    t: float
    level: str
    name: str
    message: str


def _robots_text(robots: Iterable[int]) -> str:
    robots = list(robots)
    return ("robot " if len(robots) == 1 else "robots ") + ", ".join(map(str, robots))


def _trigger_text(trigger: dict[str, Any]) -> str:
    kind = trigger.get("kind", "time")
    if kind == "time":
        return f"at t ≥ {float(trigger.get('at') or 0.0):g} s"
    who = _robots_text(trigger.get("robots") or [1])
    distance = float(trigger.get("distance") or 0.0)
    feature = trigger.get("feature")
    if kind == "near":
        return f"{who} within {distance:g} m of {feature}"
    return f"{who} {distance:g} m past {feature}"


def _setting_text(values: dict[str, Any]) -> str:
    return ", ".join(f"{key}={json.dumps(value)}" for key, value in values.items()) or "as before"


def run_events(result: SimulationResult) -> list[RunEvent]:
    """The messages of ``/events`` for a run, in time order.

    The run's start (t = 0), each plan switch that fired and each timed event that acted (at
    the time it did), each contact of a robot's disc with the world (the first row of each
    stretch with a negative clearance), the divergence, and the end of the run.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    list of RunEvent

    Examples
    --------
    >>> log = np.zeros((3, 1, 19))
    >>> plan = [{"trigger": {"kind": "time", "at": 0.5}, "formation": {"shape": "column"},
    ...          "transition": 2.0}]
    >>> r = SimulationResult(t=[0.0, 0.5, 1.0], log=log, frame=np.zeros((3, 9)), radius=[0.3],
    ...     edges=np.zeros((0, 2), int), diverged=False, diverged_at=None, switch_times=[0.5],
    ...     scenario={"name": "demo", "plan": plan})
    >>> [(e.t, e.name) for e in run_events(r)]
    [(0.0, 'formationlab.run'), (0.5, 'formationlab.plan'), (1.0, 'formationlab.run')]
    >>> run_events(r)[1].message
    'switch 1 fired: at t ≥ 0.5 s → formation shape="column" (morph over 2 s)'
    """
    sc = result.scenario
    law = (sc.get("law") or {}).get("name")
    start = f"{sc.get('name') or 'run'}: {result.n_robots} robots" + (f", {law} law" if law else "")
    events = [RunEvent(float(result.t[0]), "Info", "formationlab.run", start)]
    plan = sc.get("plan") or []
    for k, (switch, fired) in enumerate(zip(plan, result.switch_times, strict=False), 1):
        if fired is None:
            continue
        text = (
            f"switch {k} fired: {_trigger_text(switch.get('trigger') or {})} → formation "
            f"{_setting_text(switch.get('formation') or {})}"
        )
        if switch.get("transition") is not None:
            text += f" (morph over {float(switch['transition']):g} s)"
        events.append(RunEvent(fired, "Info", "formationlab.plan", text))
    timed = sc.get("events") or []
    order = sorted(range(len(timed)), key=lambda k: (float(timed[k].get("at", 0.0)), k))
    for k, acted in zip(order, result.event_times, strict=False):
        if acted is None:
            continue
        item = timed[k]
        if item.get("fails"):
            text = f"event {k + 1} acted: robot {item['robot']} fails ({item['fails']})"
        elif item.get("joins") is not None:
            text = f"event {k + 1} acted: robot {item['robot']} joins at {list(item['joins'])}"
        else:
            text = f"event {k + 1} acted: set {_setting_text(item.get('set') or {})}"
        events.append(RunEvent(acted, "Info", "formationlab.events", text))
    if result.clearance is not None:
        inside = result.clearance < 0
        begins = inside & ~np.vstack([np.zeros((1, result.n_robots), bool), inside[:-1]])
        for row, robot in zip(*np.nonzero(begins), strict=True):
            gap = float(result.clearance[row, robot])
            text = f"robot {robot + 1} touches the world (clearance {gap:.3g} m)"
            events.append(RunEvent(float(result.t[row]), "Warning", "formationlab.world", text))
    end = float(result.t[-1])
    if result.diverged:
        at = end if result.diverged_at is None else result.diverged_at
        text = f"the team diverged at t = {at:g} s (the engine stopped it)"
        events.append(RunEvent(at, "Error", "formationlab.run", text))
    error = float(formation_error(result.log[-1:])[0])
    text = f"end of the run at t = {end:g} s: formation error {error:.3g} m"
    events.append(RunEvent(end, "Info", "formationlab.run", text))
    return sorted(events, key=lambda e: e.t)


# --------------------------------------------------------------------------- scenes


def _color(fg: ModuleType, hex_color: str, alpha: float = 1.0) -> Any:
    r, g, b = (int(hex_color[k : k + 2], 16) / 255 for k in (1, 3, 5))
    return fg.messages.Color(r=r, g=g, b=b, a=alpha)


def _timestamp(fg: ModuleType, ns: int) -> Any:
    return fg.messages.Timestamp(int(ns) // _NS, int(ns) % _NS)


def _pose(fg: ModuleType, x: float, y: float, z: float, yaw: float = 0.0) -> Any:
    m = fg.messages
    q = m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return m.Pose(position=m.Vector3(x=x, y=y, z=z), orientation=q)


def _boxes(fg: ModuleType, segments: Iterable[Sequence[Sequence[float]]], color: Any) -> list:
    """Each segment ``((x0, y0), (x1, y1))`` as a box standing on the floor."""
    m = fg.messages
    cubes = []
    for (x0, y0), (x1, y1) in segments:
        length = math.hypot(x1 - x0, y1 - y0)
        yaw = math.atan2(y1 - y0, x1 - x0)
        pose = _pose(fg, (x0 + x1) / 2, (y0 + y1) / 2, _WALL_HEIGHT / 2, yaw)
        size = m.Vector3(x=length + _WALL_THICKNESS, y=_WALL_THICKNESS, z=_WALL_HEIGHT)
        cubes.append(m.CubePrimitive(pose=pose, size=size, color=color))
    return cubes


def _line(fg: ModuleType, points: Iterable[Sequence[float]], color: Any, kind: str) -> Any:
    m = fg.messages
    return m.LinePrimitive(
        type=getattr(m.LinePrimitiveLineType, kind),
        pose=_pose(fg, 0.0, 0.0, 0.0),
        thickness=0.05,
        points=[m.Point3(x=float(p[0]), y=float(p[1]), z=0.01) for p in points],
        color=color,
    )


def world_scene(world: dict[str, Any] | None, ns: int = 0) -> Any:
    """The ``/world`` message: a ``foxglove.SceneUpdate`` of the world's walls, doors and
    obstacles (read from ``world.json``'s GeoJSON features), one entity per feature, in ``map``.

    Parameters
    ----------
    world : dict or None
        ``SimulationResult.world`` (None: a run without a world, no entities).
    ns : int
        The entities' timestamp, nanoseconds of simulation time.

    Returns
    -------
    foxglove.messages.SceneUpdate

    Examples
    --------
    >>> door = {"features": [{"properties": {"kind": "door", "name": "door"},
    ...     "geometry": {"type": "LineString", "coordinates": [[20, -1.6], [20, 1.6]]}}]}
    >>> len(world_scene(door).encode()) > 0
    True
    """
    fg = require_sdk()
    m = fg.messages
    stamp = _timestamp(fg, ns)
    entities = []
    for k, feature in enumerate((world or {}).get("features") or [], 1):
        props = feature.get("properties") or {}
        geometry = feature.get("geometry") or {}
        kind, coords = props.get("kind"), geometry.get("coordinates") or []
        name = props.get("name") or f"{kind}{k}"
        parts: dict[str, list] = {}
        if kind == "wall":
            parts["cubes"] = _boxes(fg, coords, _color(fg, "#3a3a3a"))
        elif kind == "door":
            parts["lines"] = [_line(fg, coords, _color(fg, "#2e8b57"), "LineStrip")]
        elif kind == "obstacle" and coords:
            ring = coords[0]
            parts["cubes"] = _boxes(fg, itertools.pairwise(ring), _color(fg, "#505050"))
            parts["lines"] = [_line(fg, ring, _color(fg, "#b0b0b0"), "LineStrip")]
        else:
            continue
        entities.append(m.SceneEntity(timestamp=stamp, frame_id="map", id=f"{kind}:{name}",
                                      metadata=[m.KeyValuePair(key="kind", value=str(kind))],
                                      **parts))  # fmt: skip
    return m.SceneUpdate(entities=entities)


def body_offsets(result: SimulationResult, tol: float = 1e-9) -> np.ndarray | None:
    """Each robot's hand point in its own frame ``robot_<i>``, when it stays fixed there for the
    whole run (``(L, 0)`` for the unicycle, the centre for the double integrator).

    Parameters
    ----------
    result : SimulationResult
    tol : float
        How far (m) the hand point may move in the robot's frame and still count as fixed.

    Returns
    -------
    numpy.ndarray or None
        ``(N, 2)`` metres; None when a hand point moves in its robot's frame (or a value is
        not finite).

    Examples
    --------
    >>> log = np.zeros((2, 1, 19)); log[:, 0, 2] = (0.0, np.pi / 2)   # θ
    >>> log[:, 0, 9:11] = ((0.5, 0.0), (0.0, 0.5))                     # h = p + 0.5 m ahead
    >>> r = SimulationResult(t=[0.0, 1.0], log=log, frame=np.zeros((2, 9)), radius=[0.3],
    ...     edges=np.zeros((0, 2), int), diverged=False, diverged_at=None, switch_times=[],
    ...     scenario={})
    >>> body_offsets(r).round(12).tolist()
    [[0.5, 0.0]]
    """
    log = result.log
    theta = log[:, :, LOG_BODY + 2]
    with np.errstate(invalid="ignore", over="ignore"):
        d = log[:, :, LOG_HAND : LOG_HAND + 2] - log[:, :, LOG_BODY : LOG_BODY + 2]
        c, s = np.cos(theta), np.sin(theta)
        local = np.stack([c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]], -1)
        if not np.all(np.isfinite(local)) or np.max(np.abs(local - local[0])) > tol:
            return None
    return local[0]


def slot_offsets(result: SimulationResult) -> np.ndarray:
    """The desired hand points in the formation frame, ``R(ψ)ᵀ (h_d − p)``: the shape the team
    is asked to hold, constant between a plan's transitions.

    Parameters
    ----------
    result : SimulationResult

    Returns
    -------
    numpy.ndarray
        ``(rows, N, 2)`` metres.

    Examples
    --------
    >>> log = np.zeros((1, 1, 19)); log[0, 0, 13:15] = (1.0, 3.0)   # h_d
    >>> frame = np.zeros((1, 9)); frame[0, [0, 1, 6]] = (1.0, 1.0, np.pi / 2)   # p, ψ
    >>> r = SimulationResult(t=[0.0], log=log, frame=frame, radius=[0.3],
    ...     edges=np.zeros((0, 2), int), diverged=False, diverged_at=None, switch_times=[],
    ...     scenario={})
    >>> slot_offsets(r).round(12).tolist()   # 2 m ahead of the reference point
    [[[2.0, 0.0]]]
    """
    fr = result.frame
    with np.errstate(invalid="ignore", over="ignore"):
        d = result.log[:, :, LOG_DESIRED : LOG_DESIRED + 2] - fr[:, None, 0:2]
        c, s = np.cos(fr[:, 6])[:, None], np.sin(fr[:, 6])[:, None]
        return np.stack([c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]], -1)


def changed_rows(values: Any, tol: float = 1e-6) -> np.ndarray:
    """Rows at which ``values`` (``(rows, …)``) differ by more than ``tol`` from the last row
    kept, the first row included: where a scene that only changes now and then is written.

    Parameters
    ----------
    values : array_like
    tol : float

    Returns
    -------
    numpy.ndarray
        Increasing int64 row indices.

    Examples
    --------
    >>> changed_rows([0.0, 0.0, 1.0, 1.0 + 1e-9, 2.0]).tolist()
    [0, 2, 4]
    """
    array = np.asarray(values, dtype=np.float64)
    flat = array.reshape(array.shape[0], -1)
    step = np.max(np.abs(np.diff(flat, axis=0)), axis=1, initial=0.0)
    candidates = np.flatnonzero(~(step <= 0.0)) + 1  # rows that moved at all (or NaN)
    kept, last = [0], flat[0] if len(flat) else None
    for k in candidates.tolist():
        if not np.max(np.abs(flat[k] - last), initial=0.0) <= tol:
            kept.append(k)
            last = flat[k]
    return np.asarray(kept if len(flat) else [], dtype=np.int64)


def robot_scene(radius: Any, hand: Any = None, ns: int = 0) -> Any:
    """The ``/robots`` message: one entity per robot, frame-locked to ``robot_<i>`` (so it
    moves with ``/tf``): a disc of the robot's radius, an arrow along its heading (+x), its
    number above it, and its hand point when it is fixed in the robot's frame.

    Parameters
    ----------
    radius : array_like
        ``(N,)`` disc radii in metres.
    hand : array_like, optional
        ``(N, 2)`` hand points in the robots' frames (:func:`body_offsets`).
    ns : int
        The entities' timestamp, nanoseconds of simulation time.

    Returns
    -------
    foxglove.messages.SceneUpdate

    Examples
    --------
    >>> len(robot_scene([0.3, 0.3], hand=[[0.5, 0.0], [0.5, 0.0]]).encode()) > 0
    True
    """
    fg = require_sdk()
    m = fg.messages
    stamp = _timestamp(fg, ns)
    style = _Style(fg, len(radius))
    entities = []
    for i, r in enumerate(np.asarray(radius, dtype=np.float64).tolist()):
        disc = m.CylinderPrimitive(
            pose=_pose(fg, 0.0, 0.0, _DISC_HEIGHT / 2),
            size=m.Vector3(x=2 * r, y=2 * r, z=_DISC_HEIGHT),
            bottom_scale=1.0,
            top_scale=1.0,
            color=_color(fg, _PALETTE[i % len(_PALETTE)], 0.8),
        )
        arrow = m.ArrowPrimitive(
            pose=_pose(fg, 0.0, 0.0, _DISC_HEIGHT + 0.02),
            shaft_length=1.2 * r,
            shaft_diameter=0.2 * r,
            head_length=0.5 * r,
            head_diameter=0.5 * r,
            color=_color(fg, "#ffffff"),
        )
        label = m.TextPrimitive(
            pose=_pose(fg, 0.0, 0.0, _DISC_HEIGHT + 0.4),
            billboard=True,
            font_size=14.0,
            scale_invariant=True,
            color=style.hand_colors[i],
            text=str(i + 1),
        )
        spheres = [] if hand is None else _spheres(fg, style, [hand[i]], [style.hand_colors[i]])
        entities.append(m.SceneEntity(
            timestamp=stamp, frame_id=f"robot_{i + 1}", id=f"robot_{i + 1}", frame_locked=True,
            cylinders=[disc], arrows=[arrow], texts=[label], spheres=spheres,
        ))  # fmt: skip
    return m.SceneUpdate(entities=entities)


def slots_scene(offsets: Any, edges: Any, ns: int = 0) -> Any:
    """The ``/formation/slots`` message: the desired hand points (translucent spheres) and
    the topology's edges between them, frame-locked to ``formation``.

    Parameters
    ----------
    offsets : array_like
        ``(N, 2)`` slots in the formation frame, metres (a row of :func:`slot_offsets`).
    edges : array_like
        ``(E, 2)`` 0-based robot pairs (the run's topology).
    ns : int
        The entity's timestamp, nanoseconds of simulation time.

    Returns
    -------
    foxglove.messages.SceneUpdate

    Examples
    --------
    >>> len(slots_scene([[0.0, 0.0], [-2.0, 1.0]], [[0, 1]]).encode()) > 0
    True
    """
    fg = require_sdk()
    points = np.asarray(offsets, dtype=np.float64).tolist()
    style = _Style(fg, len(points))
    index = np.asarray(edges, dtype=np.int64).reshape(-1).tolist()
    entity = fg.messages.SceneEntity(
        timestamp=_timestamp(fg, ns), frame_id="formation", id="slots", frame_locked=True,
        spheres=_spheres(fg, style, points, style.slot_colors, style.slot_size),
        lines=_edges(fg, style, points, index, style.slot_edge_color),
    )  # fmt: skip
    return fg.messages.SceneUpdate(entities=[entity])


def formation_scene(hand: Any, edges: Any, ns: int = 0, spheres: bool = True) -> Any:
    """The ``/formation`` message of one row: the topology's edges between the hand points
    (and the hand points, when they are not drawn with the robots), in ``map``.

    Parameters
    ----------
    hand : array_like
        ``(N, 2)`` hand points ``h`` in metres.
    edges : array_like
        ``(E, 2)`` 0-based robot pairs (the run's topology).
    ns : int
        The entity's timestamp, nanoseconds of simulation time.
    spheres : bool
        Draw the hand points too.

    Returns
    -------
    foxglove.messages.SceneUpdate

    Examples
    --------
    >>> len(formation_scene([[0.0, 0.0], [1.0, 0.0]], [[0, 1]]).encode()) > 0
    True
    """
    fg = require_sdk()
    points = np.asarray(hand, dtype=np.float64).tolist()
    index = np.asarray(edges, dtype=np.int64).reshape(-1).tolist()
    style = _Style(fg, len(points))
    return _formation_update(fg, style, _timestamp(fg, ns), points, index, spheres)


class _Style:
    """The colours and sizes of the scenes, built once per file."""

    def __init__(self, fg: ModuleType, n: int):
        m = fg.messages
        self.hand_colors = [_color(fg, _PALETTE[i % len(_PALETTE)]) for i in range(n)]
        self.slot_colors = [_color(fg, _PALETTE[i % len(_PALETTE)], 0.35) for i in range(n)]
        self.hand_size = m.Vector3(x=0.16, y=0.16, z=0.16)
        self.slot_size = m.Vector3(x=0.3, y=0.3, z=0.3)
        self.edge_color = _color(fg, "#222222", 0.9)
        self.slot_edge_color = _color(fg, "#222222", 0.25)
        self.identity = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        self.origin = _pose(fg, 0.0, 0.0, 0.0)


def _spheres(
    fg: ModuleType, style: _Style, points: list, colors: list, size: Any = None
) -> list[Any]:
    m = fg.messages
    size = style.hand_size if size is None else size
    return [
        m.SpherePrimitive(
            pose=m.Pose(position=m.Vector3(x=x, y=y, z=_POINT_Z), orientation=style.identity),
            size=size,
            color=color,
        )
        for (x, y), color in zip(points, colors, strict=True)
    ]


def _edges(fg: ModuleType, style: _Style, points: list, index: list[int], color: Any) -> list:
    if not index:
        return []
    m = fg.messages
    return [m.LinePrimitive(
        type=m.LinePrimitiveLineType.LineList, pose=style.origin, thickness=0.04,
        points=[m.Point3(x=x, y=y, z=_POINT_Z) for x, y in points], color=color, indices=index,
    )]  # fmt: skip


def _formation_update(
    fg: ModuleType, style: _Style, stamp: Any, hand: list, index: list[int], spheres: bool
) -> Any:
    m = fg.messages
    entity = m.SceneEntity(
        timestamp=stamp, frame_id="map", id="hand_points",
        spheres=_spheres(fg, style, hand, style.hand_colors) if spheres else [],
        lines=_edges(fg, style, hand, index, style.edge_color),
    )  # fmt: skip
    return m.SceneUpdate(entities=[entity])


# --------------------------------------------------------------------------- the file


def topics(n_robots: int) -> dict[str, str]:
    """Every topic of an exported run and its schema name.

    Parameters
    ----------
    n_robots : int

    Returns
    -------
    dict
        topic → schema name.

    Examples
    --------
    >>> sorted(topics(2))[:4]
    ['/events', '/formation', '/formation/frame', '/formation/slots']
    >>> topics(2)["/robot_2/state"]
    'formationlab.RobotState'
    """
    names = {
        "/world": "foxglove.SceneUpdate",
        "/robots": "foxglove.SceneUpdate",
        "/tf": "foxglove.FrameTransform",
        "/formation/frame": "foxglove.FrameTransform",
        "/formation/slots": "foxglove.SceneUpdate",
        "/formation": "foxglove.SceneUpdate",
        "/metrics": "formationlab.TeamMetrics",
        "/events": "foxglove.Log",
    }
    names.update({f"/robot_{i}/state": "formationlab.RobotState" for i in range(1, n_robots + 1)})
    return names


def _json_schema(title: str, names: Sequence[str], units: dict[str, str]) -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {n: {"type": ["number", "null"], "description": units[n]} for n in names},
    }


@dataclass
class _Channels:
    """The channels of one file (or one live stream), in their own foxglove Context, and the
    messages logged on each."""

    fg: ModuleType
    context: Any
    n_robots: int
    robot_fields: tuple[str, ...] = ROBOT_FIELDS
    counts: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        ch, fg, ctx = self.fg.channels, self.fg, self.context
        self.world = ch.SceneUpdateChannel("/world", context=ctx)
        self.robots = ch.SceneUpdateChannel("/robots", context=ctx)
        self.tf = ch.FrameTransformChannel("/tf", context=ctx)
        self.frame = ch.FrameTransformChannel("/formation/frame", context=ctx)
        self.slots = ch.SceneUpdateChannel("/formation/slots", context=ctx)
        self.formation = ch.SceneUpdateChannel("/formation", context=ctx)
        team = _json_schema("formationlab.TeamMetrics", TEAM_FIELDS, _TEAM_UNITS)
        self.metrics = fg.Channel("/metrics", schema=team, context=ctx)
        self.events = ch.LogChannel("/events", context=ctx)
        robot = _json_schema("formationlab.RobotState", self.robot_fields, _ROBOT_UNITS)
        self.state = [
            fg.Channel(f"/robot_{i}/state", schema=robot, context=ctx)
            for i in range(1, self.n_robots + 1)
        ]
        self.counts = dict.fromkeys(topics(self.n_robots), 0)

    def close(self) -> None:
        for channel in (self.world, self.robots, self.tf, self.frame, self.slots,
                        self.formation, self.metrics, self.events, *self.state):  # fmt: skip
            channel.close()

    def log_event(self, event: RunEvent) -> None:
        m = self.fg.messages
        ns = int(time_ns(event.t))
        level = getattr(m.LogLevel, event.level)
        log = m.Log(timestamp=_timestamp(self.fg, ns), level=level, message=event.message,
                    name=event.name)  # fmt: skip
        self.events.log(log, log_time=ns)
        self.counts["/events"] += 1

    def log_scene(self, topic: str, update: Any, ns: int) -> None:
        channel = {"/world": self.world, "/robots": self.robots, "/formation/slots": self.slots}
        channel[topic].log(update, log_time=ns)
        self.counts[topic] += 1


@dataclass
class _Rows:
    """What the per-row messages need, prepared with numpy and turned into Python lists once
    (the loop that writes the messages does no arithmetic)."""

    ns: list[int]
    sec: list[int]
    nsec: list[int]
    x: list[list[float]]
    y: list[list[float]]
    qz: list[list[float]]
    qw: list[list[float]]
    hand: list[list[list[float]]]
    frame: list[list[float]]  # px, py, qz, qw
    team: list[bytes]
    state: list[list[bytes]]  # [robot][row]
    robot_fields: tuple[str, ...]

    @classmethod
    def of(cls, result: SimulationResult, rows: np.ndarray) -> _Rows:
        log = result.log[rows]
        ns = time_ns(result.t[rows])
        q = yaw_quaternion(log[:, :, LOG_BODY + 2])
        fr = result.frame[rows]
        fq = yaw_quaternion(fr[:, 6])
        names, values = robot_series(result)
        team_names, team = team_series(result)
        return cls(
            ns=ns.tolist(),
            sec=(ns // _NS).tolist(),
            nsec=(ns % _NS).tolist(),
            x=log[:, :, LOG_BODY].tolist(),
            y=log[:, :, LOG_BODY + 1].tolist(),
            qz=q[..., 2].tolist(),
            qw=q[..., 3].tolist(),
            hand=log[:, :, LOG_HAND : LOG_HAND + 2].tolist(),
            frame=np.column_stack([fr[:, 0], fr[:, 1], fq[:, 2], fq[:, 3]]).tolist(),
            team=json_rows(team_names, team[rows]),
            state=[json_rows(names, values[rows, i]) for i in range(result.n_robots)],
            robot_fields=names,
        )


def _log_rows(
    ch: _Channels, rows: _Rows, edges: np.ndarray, before: dict[int, list], spheres: bool
) -> None:
    """Log every row's messages, in time order; ``before[k]`` is called just before row k's."""
    fg = ch.fg
    m = fg.messages
    n = ch.n_robots
    names = [f"robot_{i}" for i in range(1, n + 1)]
    style = _Style(fg, n)
    index = edges.reshape(-1).tolist()
    tf_log, frame_log, formation_log = ch.tf.log, ch.frame.log, ch.formation.log
    # the JSON channels' bytes go to the SDK's channel as they are (Channel.log would only
    # check their type again, 57 000 times for the door crossing)
    metrics_log = ch.metrics.base.log
    state_logs = [c.base.log for c in ch.state]
    FrameTransform, Vector3, Quaternion, Timestamp = (
        m.FrameTransform, m.Vector3, m.Quaternion, m.Timestamp,
    )  # fmt: skip
    for k, lt in enumerate(rows.ns):
        for action in before.get(k, ()):
            action()
        stamp = Timestamp(rows.sec[k], rows.nsec[k])
        xs, ys, qzs, qws = rows.x[k], rows.y[k], rows.qz[k], rows.qw[k]
        for i in range(n):
            tf_log(FrameTransform(
                timestamp=stamp, parent_frame_id="map", child_frame_id=names[i],
                translation=Vector3(x=xs[i], y=ys[i], z=0.0),
                rotation=Quaternion(x=0.0, y=0.0, z=qzs[i], w=qws[i]),
            ), log_time=lt)  # fmt: skip
            state_logs[i](rows.state[i][k], lt)
        px, py, fz, fw = rows.frame[k]
        frame_log(FrameTransform(
            timestamp=stamp, parent_frame_id="map", child_frame_id="formation",
            translation=Vector3(x=px, y=py, z=0.0), rotation=Quaternion(x=0.0, y=0.0, z=fz, w=fw),
        ), log_time=lt)  # fmt: skip
        formation_log(_formation_update(fg, style, stamp, rows.hand[k], index, spheres),
                      log_time=lt)  # fmt: skip
        metrics_log(rows.team[k], lt)
    count = len(rows.ns)
    for topic, per_row in (("/tf", n), ("/formation/frame", 1), ("/formation", 1), ("/metrics", 1)):
        ch.counts[topic] += count * per_row
    for i in range(1, n + 1):
        ch.counts[f"/robot_{i}/state"] += count


def _check_every(every: Any, field_name: str) -> int:
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise ConfigError(field_name, every, "a whole number ≥ 1 (write one logged row in K)")
    return int(every)


def _scheduled(result: SimulationResult, rows: np.ndarray, ch: _Channels, keyframe: float,
               hand: np.ndarray | None) -> dict[int, list]:  # fmt: skip
    """What is written just before row k (of the rows written) besides its own messages:
    the events that happened since the row before, the static scene at keyframes, the slots
    when they changed. Index ``len(rows)``: after the last row."""
    t = result.t[rows]
    ns = time_ns(t).tolist()
    before: dict[int, list] = {}
    for event in run_events(result):
        at = int(np.searchsorted(t, event.t - 1e-12, side="left"))
        before.setdefault(at, []).append(lambda e=event: ch.log_event(e))
    offsets = slot_offsets(result)[rows]

    def static(k: int) -> None:
        ch.log_scene("/world", world_scene(result.world, ns[k]), ns[k])
        ch.log_scene("/robots", robot_scene(result.radius, hand, ns[k]), ns[k])

    def slots(k: int) -> None:
        ch.log_scene("/formation/slots", slots_scene(offsets[k], result.edges, ns[k]), ns[k])

    keys = keyframe_rows(t, keyframe)
    for k in keys.tolist():
        before.setdefault(k, []).append(lambda k=k: static(k))
    for k in np.union1d(keys, changed_rows(offsets)).tolist():
        before.setdefault(k, []).append(lambda k=k: slots(k))
    return before


def write_mcap(
    result: SimulationResult,
    path: str | os.PathLike[str],
    *,
    every: int = 1,
    keyframe: float = KEYFRAME_S,
) -> dict[str, int]:
    """Write a run as an MCAP file at ``path`` (created or replaced as it is: no transaction,
    see :func:`export_run` for one).

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : path-like
        The file to write.
    every : int
        Write one logged row in ``every`` (rows 0, K, 2K, …); events keep their own times.
    keyframe : float
        Seconds between two writes of ``/world`` and ``/robots`` (> 0).

    Returns
    -------
    dict
        Messages written per topic (:func:`topics`).

    Examples
    --------
    >>> import tempfile
    >>> log = np.zeros((3, 2, 19)); log[:, 1, 0] = 2.0
    >>> r = SimulationResult(t=[0.0, 0.5, 1.0], log=log, frame=np.zeros((3, 9)),
    ...     radius=[0.3, 0.3], edges=np.array([[0, 1]]), diverged=False, diverged_at=None,
    ...     switch_times=[], scenario={"name": "demo"})
    >>> counts = write_mcap(r, Path(tempfile.mkdtemp()) / "demo.mcap")
    >>> counts["/tf"], counts["/robot_2/state"], counts["/world"], counts["/events"]
    (6, 3, 2, 2)
    """
    fg = require_sdk()
    every = _check_every(every, "every")
    if not (isinstance(keyframe, int | float) and math.isfinite(keyframe) and keyframe > 0):
        raise ConfigError("keyframe", keyframe, "a number of seconds > 0")
    rows = np.arange(0, result.n_rows, every)
    prepared = _Rows.of(result, rows)
    hand = body_offsets(result)
    context = fg.Context()
    with fg.open_mcap(Path(path), allow_overwrite=True, context=context) as writer:
        ch = _Channels(fg, context, result.n_robots, robot_fields=prepared.robot_fields)
        try:
            _write_header(writer, result)
            before = _scheduled(result, rows, ch, keyframe, hand)
            _log_rows(ch, prepared, result.edges, before, spheres=hand is None)
            for action in before.get(len(rows), ()):
                action()  # events after the last row written
        finally:
            ch.close()
    return ch.counts


def _write_header(writer: Any, result: SimulationResult) -> None:
    """The resolved scenario as an attachment, and a metadata record summarising the run."""
    from formationlab import __version__

    sc = result.scenario
    text = yaml.safe_dump(sc, sort_keys=False).encode()
    writer.attach(log_time=0, create_time=0, name=SCENARIO_FILE, media_type="application/yaml",
                  data=text)  # fmt: skip
    writer.write_metadata("formationlab", {
        "formationlab_version": __version__,
        "scenario": str(sc.get("name") or ""),
        "law": str((sc.get("law") or {}).get("name") or ""),
        "n_robots": str(result.n_robots),
        "time": "simulation time: log time 0 is t = 0 s of the run",
        "frames": "map (fixed, z up), robot_<i> (1-based, x forward), formation",
        "diverged": json.dumps(result.diverged),
    })  # fmt: skip


# --------------------------------------------------------------------------- export


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_run` wrote.

    Attributes
    ----------
    path : pathlib.Path
        The file (absolute).
    size : int
        Its size in bytes.
    messages : dict
        Messages written per topic.
    seconds : float
        How long it took, reading the run included.

    Examples
    --------
    >>> summary = ExportSummary(Path("run.mcap"), 1000, {"/tf": 10, "/events": 2}, 0.1)
    >>> summary.total
    12
    """

    path: Path
    size: int
    messages: dict[str, int]
    seconds: float

    @property
    def total(self) -> int:
        """Messages written in all."""
        return sum(self.messages.values())


_RUN_DIR = "a run folder (formationlab run --out)"


def _check_run_dir(run_dir: str | os.PathLike[str], field_name: str) -> Path:
    """The run folder, if it looks like one (its files are not read)."""
    text = os.fspath(run_dir)
    folder = Path(text)
    if not str(text).strip():
        raise ConfigError(field_name, text, _RUN_DIR, "it is empty")
    if not folder.exists():
        raise ConfigError(field_name, text, _RUN_DIR, "no such folder")
    if not folder.is_dir():
        raise ConfigError(field_name, text, _RUN_DIR, "it is a file")
    for name in (TRAJECTORY_FILE, SCENARIO_FILE):
        if not (folder / name).is_file():
            raise ConfigError(field_name, text, _RUN_DIR, f"it has no {name}")
    return folder


def load_run(run_dir: str | os.PathLike[str], field_name: str = "run_dir") -> SimulationResult:
    """Read a run folder (``formationlab run --out``), or raise a one-line ConfigError.

    Parameters
    ----------
    run_dir : path-like
        A folder holding ``trajectory.parquet`` and ``scenario.yaml``.
    field_name : str
        Names the folder in error messages (``RUN_DIR`` on the command line).

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> import tempfile
    >>> load_run(tempfile.mkdtemp(), "RUN_DIR")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: RUN_DIR: got '...', expected ... (it has no trajectory.parquet)
    """
    folder = _check_run_dir(run_dir, field_name)
    text, expected = os.fspath(run_dir), _RUN_DIR
    try:
        return SimulationResult.load(folder)
    except FormationLabError as exc:
        raise ConfigError(field_name, text, expected, f"cannot read it: {exc}") from None
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ConfigError(field_name, text, expected, f"cannot read it: {first}") from None


def export_run(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    to: str = "mcap",
    every: int = 1,
    fields: tuple[str, str, str, str] = ("run_dir", "out", "to", "every"),
) -> ExportSummary:
    """Export a run folder to one file, all or nothing (``formationlab export``).

    The output is written to a temporary file beside it, which replaces ``out`` only when it
    is complete (:class:`~formationlab.rundir.OutputFile`): a failure, an interrupt or bad
    input leaves no file and no previous file changed.

    Parameters
    ----------
    run_dir : path-like
        The run folder.
    out : path-like, optional
        The file to write; default ``RUN_DIR/run.mcap`` (:data:`MCAP_FILE`).
    to : str
        The format, one of :data:`FORMATS`.
    every : int
        Write one logged row in ``every``.
    fields : tuple of str
        How error messages name ``run_dir``, ``out``, ``to`` and ``every``.

    Returns
    -------
    ExportSummary

    Examples
    --------
    >>> names = ("RUN_DIR", "--out", "--to", "--every")
    >>> export_run("no/such/run", to="mcp", fields=names)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    formationlab.errors.UnknownNameError: --to: got 'mcp', expected one of mcap (did you ...?)
    """
    from formationlab.rundir import OutputFile, check_path

    run_field, out_field, to_field, every_field = fields
    start = time.perf_counter()
    if to not in FORMATS:
        raise UnknownNameError(to_field, to, FORMATS)
    every = _check_every(every, every_field)
    require_sdk(to_field)
    _check_run_dir(run_dir, run_field)
    target = Path(run_dir) / MCAP_FILE if out is None else out
    check_path(target, out_field, kind="file")  # before the run is read
    result = load_run(run_dir, run_field)
    with OutputFile(target, field=out_field) as written:
        counts = write_mcap(result, written.path, every=every)
    path = Path(os.path.abspath(target))
    return ExportSummary(path, path.stat().st_size, counts, time.perf_counter() - start)


# --------------------------------------------------------------------------- live


#: A live stream sends at most one row per this many seconds of simulation time (50 rows/s).
LIVE_PERIOD_S = 0.02


class LiveStream:
    """A live session streamed to Foxglove through foxglove-sdk's WebSocket server
    (``formationlab dashboard --foxglove``): the topics of an exported file, as they happen.

    The stream follows the session that last published to it: a new session, or a session
    that went back in time (reset, or a change that restarts it), starts the stream again, and
    the stream's clock moves on to the next whole second (``/events`` says so) so that the
    Foxglove timeline never runs backwards. Its log times are therefore the simulation time
    plus the whole seconds of the runs before.

    Parameters
    ----------
    host : str
        Where the server listens; default loopback only.
    port : int
        Its port (0: any free one; :attr:`port` tells which).
    name : str
        The server's name, shown by Foxglove.

    Examples
    --------
    >>> from formationlab.session import Session
    >>> session = Session("line-forward")
    >>> stream = LiveStream(port=0)
    >>> stream.publish(session, session.advance(10))   # t = 0 … 0.09 s: one row per 20 ms
    5
    >>> stream.url.startswith("ws://127.0.0.1:")
    True
    >>> stream.close()
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, *, name: str = "formationlab"):
        fg = require_sdk("--foxglove")
        self._fg = fg
        self.host = host
        self.context = fg.Context()
        try:
            self.server = fg.start_server(name=name, host=host, port=port, context=self.context)
        except RuntimeError as exc:  # the SDK's FoxgloveError: the port is taken, say
            why = str(exc).removeprefix("FoxgloveError: ")
            raise ConfigError("--foxglove-port", port, "a free port", why) from None
        self._session: Any = None  # the session streaming, and its loaded scenario
        self._compiled: Any = None
        self._world: dict[str, Any] | None = None
        self._channels: _Channels | None = None
        self._offset = 0.0  # whole seconds added to the simulation time
        self._last = -math.inf  # simulation time of the last row sent
        self._end = 0.0  # stream time of the last row sent
        self._next_key = -math.inf  # stream time of the next static scene
        self._slots: np.ndarray | None = None  # the slots last sent
        self._fired = 0  # plan switches reported

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.port)

    @property
    def url(self) -> str:
        """The WebSocket address to open in Foxglove."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def app_url(self) -> str | None:
        """A link that opens the stream in the Foxglove web app (None once closed)."""
        return self.server.app_url()

    def _start(self, session: Any) -> None:
        """A new run on the stream: its channels, the clock moved on, a line on ``/events``."""
        from formationlab.world import to_geojson

        compiled = session.loaded
        if self._channels is not None:
            self._channels.close()
            self._offset = float(math.floor(self._end) + 1)
        self._session, self._compiled = session, compiled
        self._world = None
        if not compiled.geometry.empty:
            self._world = to_geojson(compiled.scenario.world, compiled.geometry, compiled.radius)
        fields = ROBOT_FIELDS + (() if self._world is None else ("clearance",))
        self._channels = _Channels(self._fg, self.context, compiled.n_robots, fields)
        self._last, self._next_key, self._slots, self._fired = -math.inf, -math.inf, None, 0
        sc = compiled.scenario
        text = f"live: {sc.name}: {compiled.n_robots} robots, {sc.law.name} law"
        if self._offset:
            text += f" (stream time = simulation time + {self._offset:g} s)"
        self._channels.log_event(RunEvent(self._offset, "Info", "formationlab.run", text))

    def note(self, session: Any, text: str) -> None:
        """An Info line on ``/events`` at the stream's current time (a change in the page),
        if ``session`` is the one streaming."""
        if session is self._session and self._channels is not None:
            self._channels.log_event(RunEvent(self._end, "Info", "formationlab.events", text))

    def publish(self, session: Any, chunk: Any) -> int:
        """Send a chunk of a session's rows (``Session.advance``), at most one row per
        :data:`LIVE_PERIOD_S` of simulation time; returns the rows sent.

        Parameters
        ----------
        session : formationlab.session.Session
        chunk : formationlab.session.Chunk

        Returns
        -------
        int
        """
        from formationlab.world import clearance

        t = np.asarray(chunk.t, dtype=np.float64)
        if t.size == 0:
            return 0
        if session is not self._session or t[0] <= self._last:
            self._start(session)
        compiled, ch = self._compiled, self._channels
        assert ch is not None
        # one row per LIVE_PERIOD_S: the first row of each period not sent yet
        period = np.floor(t / LIVE_PERIOD_S + 1e-9)
        keep = np.flatnonzero(np.diff(period, prepend=np.floor(self._last / LIVE_PERIOD_S + 1e-9)))
        if keep.size == 0:
            return 0
        log = chunk.log[keep]
        gap = None
        if self._world is not None:
            gap = clearance(compiled.geometry, log[:, :, LOG_BODY : LOG_BODY + 2], compiled.radius)
        rows = SimulationResult(
            t=t[keep] + self._offset, log=log, frame=chunk.frame[keep], radius=compiled.radius,
            edges=compiled.topology.edges(), diverged=False, diverged_at=None, switch_times=[],
            scenario={}, world=self._world, clearance=gap,
        )  # fmt: skip
        prepared = _Rows.of(rows, np.arange(len(keep)))
        _log_rows(ch, prepared, rows.edges, self._live_extras(session, rows, prepared.ns), True)
        self._last, self._end = float(t[keep[-1]]), float(rows.t[-1])
        return int(keep.size)

    def _live_extras(self, session: Any, rows: SimulationResult, ns: list[int]) -> dict:
        """What goes before each row sent: the static scene every :data:`KEYFRAME_S` (so that
        a late joiner sees it), the slots when they changed, the plan's switches that fired."""
        ch = self._channels
        assert ch is not None
        offsets = slot_offsets(rows)

        def static(k: int) -> None:
            ch.log_scene("/world", world_scene(self._world, ns[k]), ns[k])
            ch.log_scene("/robots", robot_scene(rows.radius, None, ns[k]), ns[k])

        def slots(k: int) -> None:
            ch.log_scene("/formation/slots", slots_scene(offsets[k], rows.edges, ns[k]), ns[k])

        before: dict[int, list] = {}
        keys = []
        for k, at in enumerate(rows.t.tolist()):
            if at >= self._next_key:
                self._next_key = (math.floor(at / KEYFRAME_S + 1e-9) + 1) * KEYFRAME_S
                keys.append(k)
                before.setdefault(k, []).append(lambda k=k: static(k))
        previous = offsets[:1] if self._slots is None else self._slots[None]
        changed = changed_rows(np.concatenate([previous, offsets]))[1:] - 1
        for k in np.union1d(keys, changed).astype(int).tolist():
            before.setdefault(k, []).append(lambda k=k: slots(k))
        self._slots = offsets[-1]
        fired, plan = session.switch_times, self._compiled.scenario.plan
        for j in range(self._fired, len(fired)):
            trigger = _trigger_text(plan[j].trigger.model_dump()) if j < len(plan) else "?"
            text = f"switch {j + 1} fired: {trigger}"
            event = RunEvent(fired[j] + self._offset, "Info", "formationlab.plan", text)
            before.setdefault(0, []).append(lambda e=event: ch.log_event(e))
        self._fired = len(fired)
        return before

    def close(self) -> None:
        """Stop the server."""
        if self._channels is not None:
            self._channels.close()
            self._channels = None
        self.server.stop()


# --------------------------------------------------------------------------- layout


def layout(n_robots: int = 5) -> dict[str, Any]:
    """A Foxglove layout for exported runs (``docs/foxglove-layout.json`` is ``layout()``):
    a 3D panel in ``map`` showing ``/world``, ``/robots`` and the formation, a Plot panel
    of the errors, a Plot panel of robot 1's inputs, and a Log panel of ``/events``.

    The layout format is the one the Foxglove app exports and imports (``configById`` and a
    ``layout`` tree of ``first``/``second`` splits).

    Parameters
    ----------
    n_robots : int
        Robots whose errors the error plot lists.

    Returns
    -------
    dict
        JSON data.

    Examples
    --------
    >>> data = layout(3)
    >>> sorted(data["configById"])
    ['3D!formationlab', 'Plot!errors', 'Plot!inputs', 'RosOut!events']
    >>> [p["value"] for p in data["configById"]["Plot!errors"]["paths"]][-1]
    '/robot_3/state.error'
    """

    def series(value: str, label: str) -> dict[str, Any]:
        return {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}

    def plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
        return {
            "foxglovePanelTitle": title,
            "paths": paths,
            "showXAxisLabels": True,
            "showYAxisLabels": True,
            "showLegend": True,
            "legendDisplay": "floating",
            "showPlotValuesInLegend": False,
            "isSynced": True,
            "xAxisVal": "timestamp",
            "sidebarDimension": 240,
        }

    errors = [
        series("/metrics.formation_error", "formation error e(t) [m]"),
        series("/metrics.shape_error", "shape error [m]"),
        *(series(f"/robot_{i}/state.error", f"robot {i} ‖h − h_d‖ [m]")
          for i in range(1, n_robots + 1)),
    ]  # fmt: skip
    inputs = [
        series("/robot_1/state.F", "robot 1 F [N]"),
        series("/robot_1/state.tau", "robot 1 τ [N·m]"),
        series("/robot_1/state.nu_x", "robot 1 ν_x [m/s²]"),
        series("/robot_1/state.nu_y", "robot 1 ν_y [m/s²]"),
    ]
    three_d = {
        "foxglovePanelTitle": "team",
        "followTf": "map",
        "followMode": "follow-pose",
        "cameraState": {
            "perspective": False, "distance": 60.0, "phi": 0.0, "thetaOffset": 0.0,
            "targetOffset": [20.0, 0.0, 0.0], "target": [0.0, 0.0, 0.0],
            "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0, "near": 0.5, "far": 5000.0,
        },
        "scene": {"transforms": {"showLabel": False, "axisSize": 0.5}},
        "transforms": {"frame:formation": {"visible": False}},
        "topics": {
            topic: {"visible": True}
            for topic in ("/world", "/robots", "/formation", "/formation/slots")
        },
        "layers": {
            "grid": {
                "layerId": "foxglove.Grid", "instanceId": "grid", "label": "Grid",
                "visible": True, "frameId": "map", "size": 100, "divisions": 100, "lineWidth": 1,
                "color": "#248eff40", "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 1,
            }
        },
    }  # fmt: skip
    log = {"foxglovePanelTitle": "events", "topicToRender": "/events", "minLogLevel": 1,
           "searchTerms": []}  # fmt: skip
    return {
        "configById": {
            "3D!formationlab": three_d,
            "Plot!errors": plot("errors", errors),
            "Plot!inputs": plot("robot 1 inputs", inputs),
            "RosOut!events": log,
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {
            "direction": "row",
            "first": "3D!formationlab",
            "second": {
                "direction": "column",
                "first": "Plot!errors",
                "second": {
                    "direction": "column",
                    "first": "Plot!inputs",
                    "second": "RosOut!events",
                    "splitPercentage": 60,
                },
                "splitPercentage": 45,
            },
            "splitPercentage": 60,
        },
    }
