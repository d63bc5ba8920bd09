"""Automatic planning: a route and the formation switches along it, from a goal and the map.

A scenario may give a goal instead of a path and ask for the plan::

    motion: {kind: goal, start: [0, 0, 0], goal: [80, 0], cruise_speed: 0.5}
    plan: auto          # or plan: {auto: {margin: 0.3, shapes: [wedge, column, line]}}

:func:`expand` (called when the scenario is validated) turns that into an ordinary scenario: a
``waypoints`` path and a list of ``near``/``past`` switches, so the engine, the dashboard and
sweeps see a hand-written plan, and ``scenario.yaml`` replays it. The planner's report
(:class:`PlanReport`: route, switches, the reason of every choice, the clearances it expects) is
kept in ``motion.autoplan`` and written to ``world.json`` by ``run``.

How it decides (docs/planning.md):

1. **Doors.** A visibility graph (networkx shortest path over the vertices of the world buffered
   by shapely) for one robot finds which doors the route crosses; a door narrower than one
   robot's diameter plus twice the margin (plus the narrowest allowed shape) has no plan
   (:class:`~formationlab.errors.ConfigError` naming the door and the widths). The route crosses
   every door straight, along the wall's normal.
2. **Legs.** Between doors, the route is a shortest path with the obstacles buffered by the
   formation's half-width, the robot radius and the preferred clearance (then the margin): the
   team goes around as a team. Where no such route exists, or it is more than ``detour`` longer
   than a route through obstacles no wider than the formation, the team splits into two lanes
   round them (:func:`_lane_candidate`); where neither exists the leg is planned for the
   narrowest allowed shape: the team squeezes.
3. **Switches.** Along the smoothed path the reference formation's clearance is computed; where
   it drops below the margin, the least-deforming allowed shape that keeps the margin is taken,
   the morph is timed so that it ends ``allowance`` before the narrow part at cruise speed
   (``near`` trigger) and the original shape comes back once every robot is ``allowance`` clear
   (``past`` trigger). The whole plan is then replayed on the reference (triggers included):
   the clearances it reports are the ones the team has when it tracks perfectly.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import Field, ValidationError

from formationlab._schema import NonNegFloat, PosFloat, Strict
from formationlab.errors import ConfigError

__all__ = [
    "AutoOptions",
    "PlanReport",
    "arrival_time",
    "deformed_time",
    "expand",
    "is_auto",
    "plan_scenario",
    "random_world",
    "review",
]

#: Shapes whose arms open with ``half_angle_deg`` (the planner narrows them by closing the arms).
_ANGLE_SHAPES = ("wedge", "vee", "echelon_left", "echelon_right", "j")
#: Sampling step of the reference when the plan is checked [s].
_SAMPLE_S = 0.05
#: The planner's attempts: (allowance for smoothed corners cutting inside the polyline [m],
#: longest corner ramp [m]; the paper's obstacle route uses 3 m). A plan that does not keep
#: the margin on the reference is tried again with the next.
_ATTEMPTS = ((0.3, 3.0), (0.8, 3.0), (0.3, 1.5), (1.2, 2.0))
#: Segments per quarter circle of the buffered world's rounded corners.
_QUAD_SEGS = 2
#: Time the team keeps at the end of the path before the run stops [s].
_SETTLE_S = 10.0


class AutoOptions(Strict):
    """Options of ``plan: {auto: {...}}``.

    Examples
    --------
    >>> AutoOptions().margin, AutoOptions().shapes
    (0.3, ['wedge', 'column', 'line'])
    >>> AutoOptions.model_validate({"margin": 0.5, "shapes": ["column"]}).shapes
    ['column']
    """

    margin: PosFloat = Field(
        0.3, description="least clearance planned between a robot's disc and the world [m]"
    )
    clearance: NonNegFloat = Field(
        2.0,
        description="preferred clearance around obstacles, kept (or 3/4, 1/2, 1/4 of it) where "
        "the route gets at most 1 % longer [m]",
    )
    shapes: list[str] = Field(
        default_factory=lambda: ["wedge", "column", "line"],
        description="shapes the team may take (the scenario's own shape is always allowed)",
    )
    allowance: NonNegFloat = Field(
        1.0,
        description="a morph ends this far before the narrow part, and restores this far after [m]",
    )
    split: bool = Field(
        True,
        description="whether the team may split into two lanes round an obstacle no wider "
        "than the formation",
    )
    detour: NonNegFloat = Field(
        0.25,
        description="going around as a team is preferred to splitting into two lanes unless it "
        "makes the leg this fraction longer",
    )


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------


@dataclass
class PlanReport:
    """What the planner found: route, switches, reasons, expected clearances.

    Attributes
    ----------
    route : list of (x, y)
        The waypoints of the path, start first.
    corner_length : float
        The ``waypoints`` primitive's corner ramps [m].
    switches : list of dict
        The plan (``trigger``, ``formation``, ``transition``), as the scenario holds it.
    decisions : list of dict
        One per door or obstacle zone and leg: ``feature``, ``decision``, ``reason``.
    expected : dict
        Replayed on the reference: ``min_clearance_m``, ``min_separation_m`` (disc to disc),
        ``per_feature_m`` (least clearance to each feature), ``fired_at_s`` (each switch),
        ``deformed_s`` (time in a deformed shape), ``path_length_m``, ``path_duration_s``.
    margin : float

    Examples
    --------
    >>> rep = plan_scenario(random_world(3))
    >>> rep.expected["min_clearance_m"] >= rep.margin
    True
    >>> sorted(rep.to_dict())[:3]
    ['corner_length', 'decisions', 'expected']
    """

    route: list[tuple[float, float]]
    corner_length: float
    switches: list[dict[str, Any]]
    decisions: list[dict[str, Any]]
    expected: dict[str, Any]
    margin: float
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    world: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (what ``motion.autoplan`` and ``world.json`` hold).

        Examples
        --------
        >>> rep = plan_scenario(random_world(3))
        >>> PlanReport.from_dict(rep.to_dict()).route == rep.route
        True
        """
        return _plain(
            {
                "route": [list(p) for p in self.route],
                "corner_length": self.corner_length,
                "switches": self.switches,
                "decisions": self.decisions,
                "expected": self.expected,
                "margin": self.margin,
                "start": list(self.start),
            }
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], world: dict[str, Any] | None = None) -> PlanReport:
        """The report back from :meth:`to_dict`'s data.

        Examples
        --------
        >>> rep = PlanReport.from_dict({"route": [[0, 0], [5, 0]], "corner_length": 1.0,
        ...     "switches": [], "decisions": [], "expected": {}, "margin": 0.3})
        >>> rep.route
        [(0.0, 0.0), (5.0, 0.0)]
        """
        return cls(
            route=[(float(x), float(y)) for x, y in data["route"]],
            corner_length=float(data["corner_length"]),
            switches=list(data["switches"]),
            decisions=list(data["decisions"]),
            expected=dict(data["expected"]),
            margin=float(data["margin"]),
            start=tuple(data.get("start", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
            world=dict(world or {}),
        )

    def plot(self, ax: Any = None) -> Any:
        """The world, the route and the planned switches on a matplotlib axes (Agg).

        Examples
        --------
        >>> rep = plan_scenario(random_world(3))
        >>> fig = rep.plot().figure
        >>> len(fig.axes)
        1
        """
        import matplotlib

        if ax is None:
            matplotlib.use("Agg", force=False)
            import matplotlib.pyplot as plt

            fig, ax = plt.subplots(figsize=(10, 4))
            fig.tight_layout()
        from formationlab.world import World, compile_world

        geometry = compile_world(World.model_validate(self.world or {}))
        for f in geometry.features.values():
            if f.kind == "wall":
                for s in f.segments:
                    ax.plot([s[0], s[2]], [s[1], s[3]], color="0.2", lw=2)
            elif f.kind == "obstacle":
                ring = np.vstack([f.vertices, f.vertices[:1]])
                ax.fill(ring[:, 0], ring[:, 1], color="0.6")
                ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=1)
            else:
                ax.plot(f.vertices[:, 0], f.vertices[:, 1], color="tab:green", lw=1, ls=":")
        pts = np.array([self.start[:2], *self.route]) if self.route else np.empty((0, 2))
        ax.plot(pts[:, 0], pts[:, 1], "o--", color="tab:blue", ms=3, lw=0.8, label="waypoints")
        if self.route:
            from formationlab.reference import PathMotion

            motion = PathMotion(
                [{"kind": "waypoints", "points": self.route, "corner_length": self.corner_length}],
                start=self.start,
            )
            path = motion.sample(np.linspace(0.0, motion.duration, 600))
            ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.5, label="smoothed path")
        labels = self.expected.get("shapes", [])
        for k, where in enumerate(self.expected.get("fired_xy", [])):
            if where is not None:
                sw = self.switches[k]
                text = labels[k] if k < len(labels) else _formation_text(sw["formation"])
                ax.plot(*where, marker="v", color="tab:red", ms=7)
                ax.annotate(
                    f"{k + 1}: {text}",
                    where,
                    fontsize=7,
                    xytext=(3, 6),
                    textcoords="offset points",
                )
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        clear = self.expected.get("min_clearance_m")
        ax.set_title(
            f"auto plan: {len(self.switches)} switches, expected clearance "
            f"{clear:.2f} m (margin {self.margin:g} m)"
            if clear is not None
            else "auto plan"
        )
        ax.legend(loc="best", fontsize=7)
        return ax


def _formation_text(formation: dict[str, Any]) -> str:
    if formation.get("shape") == "custom":
        return "custom slots"
    return ", ".join(
        f"{v:g}°" if k == "half_angle_deg" else str(v)
        for k, v in formation.items()
        if k in ("shape", "half_angle_deg")
    )


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --------------------------------------------------------------------------------------------
# the team
# --------------------------------------------------------------------------------------------


@dataclass
class _Team:
    n: int
    radius: np.ndarray  # (N,)
    hand: np.ndarray  # (N,) L of each robot
    formation: dict[str, Any]  # the scenario's formation, resolved
    offsets: np.ndarray  # (N, 2) its slots

    @property
    def r(self) -> float:
        return float(self.radius.max())

    def bodies(self, offsets: np.ndarray) -> np.ndarray:
        """Body centres in the formation frame (the hand point is L ahead of the body)."""
        out = np.array(offsets, dtype=float)
        out[:, 0] -= self.hand
        return out


@dataclass
class _Candidate:
    formation: dict[str, Any]  # the switch's formation keys
    offsets: np.ndarray
    deformation: float  # largest slot displacement from the original [m]
    lateral: float  # extent across the direction of travel [m]
    label: str
    split: str | None = None  # two lanes round this obstacle: only for the zone passing it
    split_at: float = math.nan  # when the frame passes closest to that obstacle [s]


def _team(sc: Any) -> _Team:
    from formationlab.formations import shape_offsets

    f = sc.formation
    offsets = shape_offsets(
        f.shape,
        sc.n_robots,
        f.spacing,
        half_angle_deg=f.half_angle_deg,
        offsets=f.offsets,
        centre=f.centre,
    )
    return _Team(
        n=sc.n_robots,
        radius=np.array([r.radius for r in sc.robots]),
        hand=np.array([r.L for r in sc.robots]),
        formation=f.model_dump(mode="json"),
        offsets=offsets,
    )


def _candidates(team: _Team, opts: AutoOptions) -> list[_Candidate]:
    """The allowed shapes, least deformation first (the original first)."""
    import scipy.optimize

    from formationlab.formations import SHAPES, min_robots, min_slot_separation, shape_offsets

    f = team.formation
    need = 2.0 * team.r + opts.margin
    out: list[_Candidate] = []
    names = [f["shape"]] + [s for s in opts.shapes if s != f["shape"]]
    for name in names:
        SHAPES.get(name)  # unknown names: did you mean
        if (name == "custom" and name != f["shape"]) or team.n < min_robots(name):
            continue
        if name in _ANGLE_SHAPES:
            top = f["half_angle_deg"] if name == f["shape"] else 45.0
            angles = [top, *np.arange(math.floor(top * 2) / 2, 0.4, -0.5)]
        else:
            angles = [f["half_angle_deg"]]
        for angle in dict.fromkeys(float(a) for a in angles):
            if name == f["shape"] and name != "custom":
                keys = {"shape": name, "half_angle_deg": angle} if name in _ANGLE_SHAPES else {}
                offsets = shape_offsets(
                    name, team.n, f["spacing"], half_angle_deg=angle, centre=f["centre"]
                )
            elif name == f["shape"]:
                keys, offsets = {}, team.offsets
            else:
                raw = shape_offsets(
                    name, team.n, f["spacing"], half_angle_deg=angle, centre=f["centre"]
                )
                # the slots assigned so that the morph moves the team least (no crossings)
                # (squared distances: the straight slot paths of such an assignment never cross)
                cost = ((team.offsets[:, None] - raw[None]) ** 2).sum(axis=2)
                _, slot = scipy.optimize.linear_sum_assignment(cost)
                assigned = raw[slot]
                offsets = shape_offsets("custom", team.n, offsets=assigned, centre=f["centre"])
                keys = {"shape": "custom", "offsets": [[float(x), float(y)] for x, y in offsets]}
            if min_slot_separation(team.bodies(offsets)) < need and (keys or out):
                continue
            label = name + (f" {angle:g}°" if name in _ANGLE_SHAPES else "")
            out.append(
                _Candidate(
                    formation=keys,
                    offsets=offsets,
                    deformation=float(np.linalg.norm(offsets - team.offsets, axis=1).max()),
                    lateral=float(np.ptp(offsets[:, 1])),
                    label=label,
                )
            )
    out.sort(key=lambda c: c.deformation)
    return out


def _lane_candidate(
    team: _Team, opts: AutoOptions, feature: Any, frame: np.ndarray, t: np.ndarray, slack: float
) -> _Candidate | None:
    """Two lanes either side of an obstacle the route splits round, or None.

    Every robot keeps its place along the formation and moves across it to the lane on its
    side (the split that moves the team least); robots of one lane keep at least the
    formation's minimum distance apart, the front one where it was. The lanes clear the
    obstacle by a robot's radius, the margin and ``slack`` all the while it is alongside the
    team, and the formation's reference point stays where the centre rule puts it: the leader
    on its lane (``leader``), or the slots' mean on the path (``centroid``).
    """
    from formationlab.formations import min_slot_separation, shape_offsets
    from formationlab.world import point_segment_distance

    f = team.formation
    reach = team.r + opts.margin + slack
    rel = feature.vertices[None] - frame[:, None, :2]
    c, s = np.cos(frame[:, 6])[:, None], np.sin(frame[:, 6])[:, None]
    along = c * rel[..., 0] + s * rel[..., 1]
    across = -s * rel[..., 0] + c * rel[..., 1]
    bodies = team.bodies(team.offsets)
    length = float(np.ptp(bodies[:, 0]))
    alongside = (along.max(axis=1) >= bodies[:, 0].min() - length - 2 * reach) & (
        along.min(axis=1) <= bodies[:, 0].max() + 2 * reach
    )
    if not alongside.any() or team.n < 2:
        return None
    top = float(across[alongside].max()) + reach  # the left lane at or left of this
    bottom = float(across[alongside].min()) - reach  # the right lane at or right of this
    order = np.argsort(-team.offsets[:, 1], kind="stable")
    gap = max(2.0 * team.r + opts.margin + 0.2, 0.5 * f["spacing"])
    best: tuple[float, np.ndarray] | None = None
    for k in range(1, team.n):
        left, right = order[:k], order[k:]
        if f["centre"] == "leader":
            if 0 in left and top <= 0.0:
                y_left, y_right = 0.0, bottom
            elif 0 in right and bottom >= 0.0:
                y_left, y_right = top, 0.0
            else:
                continue
        elif k * top + (team.n - k) * bottom >= 0.0:
            y_left, y_right = top, -k * top / (team.n - k)
        else:
            y_left, y_right = -(team.n - k) * bottom / k, bottom
        slots = team.offsets.copy()
        for lane, y in ((left, y_left), (right, y_right)):
            slots[lane, 1] = y
            front = lane[np.argsort(-slots[lane, 0], kind="stable")]
            for a, b in itertools.pairwise(front):
                slots[b, 0] = min(slots[b, 0], slots[a, 0] - gap)
        slots = shape_offsets("custom", team.n, offsets=slots, centre=f["centre"])
        if slots[left, 1].min() < top - 1e-9 or slots[right, 1].max() > bottom + 1e-9:
            continue
        moved = float(np.linalg.norm(slots - team.offsets, axis=1).max())
        if best is None or moved < best[0] - 1e-9:
            best = (moved, slots)
    if best is None or min_slot_separation(team.bodies(best[1])) < 2.0 * team.r + opts.margin:
        return None
    moved, slots = best
    closest = int(np.argmin(point_segment_distance(frame[:, :2], feature.segments)))
    return _Candidate(
        formation={"shape": "custom", "offsets": [[float(x), float(y)] for x, y in slots]},
        offsets=slots,
        deformation=moved,
        lateral=float(np.ptp(slots[:, 1])),
        label=f"two lanes round {feature.name!r}",
        split=feature.name,
        split_at=float(t[closest]),
    )


def _morph_time(a: np.ndarray, b: np.ndarray, speed: float) -> float:
    """A morph slow enough that no robot moves faster than the cruise speed in the frame and
    none falls back faster than 0.8 of it (the quintic blend peaks at 1.875 × the mean)."""
    delta = b - a
    moved = float(np.linalg.norm(delta, axis=1).max())
    back = float(max(0.0, -delta[:, 0].min()))
    t = max(4.0, 1.875 * moved / speed, 1.875 * back / (0.8 * speed))
    return math.ceil(t * 2.0) / 2.0


# --------------------------------------------------------------------------------------------
# the route
# --------------------------------------------------------------------------------------------


def _wall_lines(world: Any, closed: set[str]) -> list[Any]:
    """Solid wall pieces as shapely lines; the doors in ``closed`` filled in."""
    import shapely

    from formationlab.world import compile_world

    geometry = compile_world(world)
    lines = []
    for f in geometry.features.values():
        if f.kind == "wall":
            lines.extend(shapely.LineString([s[:2], s[2:]]) for s in f.segments)
        elif f.kind == "door" and f.name in closed:
            lines.append(shapely.LineString(f.vertices))
    return lines


def _blocked(
    world: Any,
    wall_buffer: float,
    obstacle_buffer: float | list[float | None],
    closed: set[str],
) -> Any:
    """The world's walls and obstacles grown by their buffers (one per obstacle, None to leave
    it out, or one for all)."""
    import shapely

    if not isinstance(obstacle_buffer, list):
        obstacle_buffer = [obstacle_buffer] * len(world.obstacles)

    # round buffers drawn as polygons circumscribing the true buffer (every edge outside it),
    # with few vertices per corner (long segments, long corner ramps)
    grow = 1.0 / math.cos(math.pi / (4 * _QUAD_SEGS))
    parts = [
        line.buffer(wall_buffer * grow, quad_segs=_QUAD_SEGS) for line in _wall_lines(world, closed)
    ]
    parts += [
        shapely.Polygon(o.vertices()).buffer(grown * grow, quad_segs=_QUAD_SEGS)
        for o, grown in zip(world.obstacles, obstacle_buffer, strict=True)
        if grown is not None  # left out: the frame's path may cross it
    ]
    return shapely.union_all(parts) if parts else shapely.GeometryCollection()


def _shortest(a: np.ndarray, b: np.ndarray, blocked: Any) -> list[np.ndarray] | None:
    """Shortest polyline from ``a`` to ``b`` outside ``blocked`` (visibility graph), or None."""
    import networkx as nx
    import shapely

    if blocked.is_empty:
        return [a, b]
    shapely.prepare(blocked)
    if shapely.contains_xy(blocked, *a) or shapely.contains_xy(blocked, *b):
        return None
    if not blocked.intersects(shapely.LineString([a, b])):
        return [a, b]
    outer = blocked.buffer(0.02, join_style="mitre", mitre_limit=1.5)
    polys = getattr(outer, "geoms", [outer])
    verts = [np.asarray(ring.coords)[:-1] for p in polys for ring in [p.exterior, *p.interiors]]
    nodes = np.vstack([a, b, *verts])
    keep = ~shapely.contains_xy(blocked, nodes[:, 0], nodes[:, 1])
    keep[:2] = True
    nodes = nodes[keep]
    i, j = np.triu_indices(len(nodes), k=1)
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    free = ~shapely.intersects(lines, blocked)
    graph = nx.Graph()
    length = np.hypot(*(nodes[i] - nodes[j]).T)
    graph.add_weighted_edges_from(
        zip(i[free].tolist(), j[free].tolist(), length[free].tolist(), strict=True)
    )
    if 0 not in graph or 1 not in graph:
        return None
    try:
        path = nx.dijkstra_path(graph, 0, 1)
    except nx.NetworkXNoPath:
        return None
    return [nodes[k] for k in path]


def _polyline_length(points: list[np.ndarray]) -> float:
    return float(sum(np.hypot(*(q - p)) for p, q in itertools.pairwise(points)))


def _door_index(world: Any) -> dict[str, tuple[str, Any, Any, Any]]:
    """Door name → (field path, door, wall unit vector, centre)."""
    out = {}
    for w, wall in enumerate(world.walls):
        wname = wall.name or f"wall{w + 1}"
        start, end = np.asarray(wall.start, float), np.asarray(wall.end, float)
        unit = (end - start) / np.linalg.norm(end - start)
        for d, door in enumerate(sorted(wall.doors, key=lambda x: x.at)):
            index = wall.doors.index(door)
            name = door.name or f"{wname}.door{d + 1}"
            field_path = f"world.walls[{w + 1}].doors[{index + 1}].width"
            out[name] = (field_path, door, unit, start + door.at * unit)
    return out


def _crossings(points: list[np.ndarray], doors: dict, geometry: Any) -> list[str]:
    """Doors whose gap the polyline crosses, in order."""
    import shapely

    found: list[tuple[float, str]] = []
    travelled = 0.0
    for p, q in itertools.pairwise(points):
        seg = shapely.LineString([p, q])
        for name in doors:
            gap = shapely.LineString(geometry.features[name].vertices)
            hit = seg.intersection(gap)
            if not hit.is_empty:
                c = np.asarray(hit.centroid.coords[0])
                found.append((travelled + float(np.hypot(*(c - p))), name))
        travelled += float(np.hypot(*(q - p)))
    seen: list[str] = []
    for _, name in sorted(found):
        if name not in seen:
            seen.append(name)
    return seen


def _route(
    sc: Any,
    team: _Team,
    cands: list[_Candidate],
    opts: AutoOptions,
    decisions: list,
    tune: tuple[float, float],
    split: bool,
):
    """Waypoints (start excluded) of the route to the goal, the doors it crosses and the
    obstacles the team splits into two lanes round."""
    from formationlab.world import compile_world

    mo = sc.motion
    start = np.array(mo.start[:2], dtype=float)
    goal = np.array(mo.goal, dtype=float)
    world = sc.world
    geometry = compile_world(world)
    doors = _door_index(world)
    r, m = team.r, opts.margin
    narrowest = min(cands, key=lambda c: c.lateral)
    # 1. which doors: one robot's route; doors too narrow for the narrowest shape are closed
    need = {n: narrowest.lateral + 2 * r + 2 * m for n in doors}
    closed = {n for n, (_, door, _, _) in doors.items() if door.width < need[n]}
    single = _shortest(start, goal, _blocked(world, r + m, r + m, closed))
    if single is None:
        opened = _shortest(start, goal, _blocked(world, 1e-3, r + m, set()))
        if opened is not None:
            for name in _crossings(opened, doors, geometry):
                if name in closed:
                    path, door, _, _ = doors[name]
                    raise ConfigError(
                        path,
                        door.width,
                        f"a door at least {need[name]:.3g} m wide: no plan through door "
                        f"{name!r} ({door.width:g} m) for one robot of {2 * r:g} m diameter with a "
                        f"{m:g} m margin each side (narrowest allowed shape {narrowest.label}, "
                        f"{narrowest.lateral:.3g} m across)",
                    )
        raise ConfigError(
            "motion.goal",
            list(mo.goal),
            f"a goal one robot can reach from the start with a {m:g} m margin (no plan)",
        )
    crossed = _crossings(single, doors, geometry)
    # 2. anchors: straight through every door along the wall's normal, from where the front
    # robot is `allowance` before the wall until the rear robot of the door's shape is past it
    clear = opts.allowance + r + m
    tangent = 1.2 * tune[1] + 2.0  # a corner's tangent length (≤ 90° turns), and room
    front = float(team.bodies(team.offsets)[:, 0].max())
    anchors: list[tuple[np.ndarray, np.ndarray, str]] = []
    previous = start
    for name in crossed:
        path, door, unit, centre = doors[name]
        shape = next((c for c in cands if c.lateral + 2 * r + 2 * m <= door.width), narrowest)
        before = max(front, float(team.bodies(shape.offsets)[:, 0].max())) + clear + tangent
        after = -float(team.bodies(shape.offsets)[:, 0].min()) + clear + tangent
        normal = np.array([-unit[1], unit[0]])
        if normal @ (centre - previous) < 0:
            normal = -normal
        p_in, p_out = centre - before * normal, centre + after * normal
        if anchors and (p_in - anchors[-1][1]) @ normal < 1.0:
            raise ConfigError(
                path,
                door.width,
                f"a door the planner can reach straight: door {name!r} is too close behind "
                f"door {anchors[-1][2]!r} to cross both straight (no plan)",
            )
        anchors.append((p_in, p_out, name))
        previous = centre
    # 3. legs between the anchors: as a team if it can, else squeezed
    full_half = float(np.abs(team.offsets[:, 1]).max())
    thin_half = float(np.abs(narrowest.offsets[:, 1]).max())
    # a lead-in along the start heading, so that the frame does not pivot in place at the start
    heading = np.array([math.cos(mo.start[2]), math.sin(mo.start[2])])
    first = anchors[0][0] if anchors else goal
    lead = start + min(4.0, 0.3 * float(np.hypot(*(first - start)))) * heading
    full_buffer = full_half + r + m + tune[0]
    import shapely

    lead_in = (
        not _blocked(world, full_buffer, full_buffer, set()).intersects(
            shapely.LineString([start, lead])
        )
        and float((first - start) @ heading) > 0.0
    )
    ends = [lead if lead_in else start, *[p for a in anchors for p in a[:2]], goal]
    points: list[np.ndarray] = [lead] if lead_in else []
    lanes: list[str] = []
    for k in range(0, len(ends), 2):
        a, b = ends[k], ends[k + 1]
        label = "start" if k == 0 else f"after {anchors[k // 2 - 1][2]}"
        label += " → " + ("goal" if k + 1 == len(ends) - 1 else f"before {anchors[k // 2][2]}")
        leg, round_ = _leg(
            a,
            b,
            world,
            full_half,
            thin_half,
            r,
            opts,
            label,
            narrowest,
            decisions,
            tune[0],
            split,
            team.formation["centre"],
        )
        lanes.extend(round_)
        points.extend(leg[1:] if k == 0 else leg)
        if k + 2 < len(ends):
            name = anchors[k // 2][2]
            decisions.append(
                {
                    "feature": name,
                    "decision": "cross straight",
                    "reason": f"the route crosses door {name!r} ({doors[name][1].width:g} m) "
                    "straight along the wall's normal",
                }
            )
    cleaned: list[np.ndarray] = []
    for p in points:
        if np.hypot(*(p - (cleaned[-1] if cleaned else start))) > 1e-6:
            cleaned.append(p)
    return cleaned, crossed, lanes


def _leg(
    a, b, world, full_half, thin_half, r, opts, label, narrowest, decisions, allow, split, centre
):
    """One leg's polyline and the obstacles the team splits into two lanes round (if any)."""
    wall_full = full_half + r + opts.margin + allow
    tight = _shortest(a, b, _blocked(world, wall_full, wall_full, set()))
    through, lanes = (
        _through(a, b, world, full_half, wall_full, r + opts.margin + allow, centre)
        if split
        else (None, [])
    )
    if tight is not None and (
        through is None
        or _polyline_length(tight) <= (1.0 + opts.detour) * _polyline_length(through)
    ):
        # the most room (down from the preferred clearance) for at most 1 % more path
        how = f"{opts.margin:g} m"
        for share in (1.0, 0.75, 0.5, 0.25):
            extra = max(0.0, share * opts.clearance - opts.margin)
            if extra <= 0.0:
                break
            roomy = _shortest(a, b, _blocked(world, wall_full, wall_full + extra, set()))
            if roomy is not None and _polyline_length(roomy) <= 1.01 * _polyline_length(tight):
                tight, how = roomy, f"{share * opts.clearance:g} m"
                break
        if len(tight) > 2:
            decisions.append(
                {
                    "feature": label,
                    "decision": "around as a team",
                    "reason": f"a route clear of the obstacles for the full formation "
                    f"({2 * full_half:.3g} m across) with {how} to spare exists",
                }
            )
        return tight, []
    if through is not None:
        names = ", ".join(repr(name) for name in lanes)
        why = (
            f"no route is clear for the full formation ({2 * full_half:.3g} m across)"
            if tight is None
            else f"going around as a team is {_polyline_length(tight):.1f} m against "
            f"{_polyline_length(through):.1f} m through (more than {opts.detour:.0%} longer)"
        )
        decisions.append(
            {
                "feature": label,
                "decision": "split lanes",
                "reason": f"{why}; the team splits into two lanes round {names}, no wider "
                "than the formation, and joins again past it",
            }
        )
        return through, lanes
    wall_thin = thin_half + r + opts.margin + allow
    squeezed = _shortest(a, b, _blocked(world, wall_thin, wall_thin, set()))
    if squeezed is None:
        raise ConfigError(
            "world",
            label,
            f"room for the team: no route {label} even as a {narrowest.label} "
            f"({2 * thin_half:.3g} m across) with a {opts.margin:g} m margin (no plan)",
        )
    decisions.append(
        {
            "feature": label,
            "decision": "squeeze",
            "reason": f"no route is clear for the full formation ({2 * full_half:.3g} m across); "
            f"the team narrows where the world is closer than the margin",
        }
    )
    return squeezed, []


def _through(a, b, world, full_half: float, full: float, one: float, centre: str):
    """A route on which the team splits round obstacles no wider than itself (across the
    leg), or ``(None, [])``. With the leader as the reference point the path keeps those
    obstacles one robot's clearance ``one`` away (the leader's lane follows it); with the
    centroid it may cross them (the lanes balance either side). Other obstacles keep ``full``,
    the walls ``full`` if there is room, else ``one`` (the lanes are checked against them)."""
    import shapely

    along = (b - a) / max(float(np.hypot(*(b - a))), 1e-12)
    across = np.array([-along[1], along[0]])
    narrow = [
        float(np.ptp(np.asarray(o.vertices()) @ across)) <= 2.0 * full_half for o in world.obstacles
    ]
    if full_half <= 0.0 or not any(narrow):
        return None, []
    buffers = [(one if centre == "leader" else None) if k else full for k in narrow]
    route = _shortest(a, b, _blocked(world, full, buffers, set()))
    if route is None:
        route = _shortest(a, b, _blocked(world, one, buffers, set()))
    if route is None:
        return None, []
    line = shapely.LineString(route)
    lanes = [
        o.name or f"obstacle{k + 1}"
        for k, o in enumerate(world.obstacles)
        if narrow[k] and shapely.Polygon(o.vertices()).buffer(full).intersects(line)
    ]
    return (route, lanes) if lanes else (None, [])


def _corner_length(start: np.ndarray, points: list[np.ndarray], longest: float = 3.0) -> float:
    """The longest corner ramp (≤ 3 m) whose tangents fit on every segment."""
    from formationlab.reference.geometry import smooth_corner

    verts = np.vstack([start, *points])
    seg = np.diff(verts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    units = seg / lengths[:, None]
    turns = np.arctan2(
        units[:-1, 0] * units[1:, 1] - units[:-1, 1] * units[1:, 0],
        (units[:-1] * units[1:]).sum(axis=1),
    )
    per_metre = np.array([0.0, *(smooth_corner(float(t), 1.0)[0] for t in turns), 0.0])
    need = per_metre[:-1] + per_metre[1:]
    fits = np.where(need > 0, lengths / np.where(need > 0, need, 1.0), np.inf)
    return float(min(longest, 0.98 * float(fits.min())))


# --------------------------------------------------------------------------------------------
# replaying a plan on the reference
# --------------------------------------------------------------------------------------------


def _sigma(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u)


def _place(frame: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Frame-relative points ``(T, N, 2)`` or ``(N, 2)`` → world ``(T, N, 2)``."""
    c, s = np.cos(frame[:, 6])[:, None], np.sin(frame[:, 6])[:, None]
    local = np.broadcast_to(local, (len(frame), *local.shape[-2:]))
    x = frame[:, None, 0] + c * local[..., 0] - s * local[..., 1]
    y = frame[:, None, 1] + s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y], axis=-1)


def _condition(trig: dict, bodies: np.ndarray, t: np.ndarray, geometry, direction) -> np.ndarray:
    from formationlab.world import point_segment_distance

    idx = [r - 1 for r in trig.get("robots", [1])]
    if trig["kind"] == "time":
        return t >= trig["at"]
    feature = geometry.features[trig["feature"]]
    pts = bodies[:, idx].reshape(-1, 2)
    if trig["kind"] == "near":
        d = point_segment_distance(pts, feature.segments).reshape(len(t), len(idx))
        return (d <= trig["distance"]).all(axis=1)
    far = feature.vertices[np.argmax(feature.vertices @ direction)]
    ahead = ((pts - far) @ direction).reshape(len(t), len(idx))
    return (ahead >= trig["distance"]).all(axis=1)


def _replay(
    frame, t, team: _Team, shapes: list[np.ndarray], switches: list[dict], geometry, direction
) -> dict[str, Any]:
    """The plan on the reference: firing times, slots over time, bodies, clearances."""
    from formationlab.world import clearance

    fired: list[float | None] = []
    arm = 0.0
    for k, sw in enumerate(switches):
        bodies = _place(frame, team.bodies(shapes[k]))
        ok = _condition(sw["trigger"], bodies, t, geometry, direction) & (t >= arm - 1e-9)
        hit = np.flatnonzero(ok)
        if not len(hit):
            fired.extend([None] * (len(switches) - k))
            break
        fired.append(float(t[hit[0]]))
        arm = float(t[hit[0]]) + sw["transition"]
    slots = np.broadcast_to(shapes[0], (len(t), *shapes[0].shape)).copy()
    for k, at in enumerate(fired):
        if at is None:
            break
        u = _sigma((t - at) / switches[k]["transition"])[:, None, None]
        after = t >= at
        slots[after] = ((1 - u) * shapes[k] + u * shapes[k + 1])[after]
    local = slots.copy()
    local[..., 0] -= team.hand
    bodies = _place(frame, local)
    world_gap = clearance(geometry, bodies, team.radius) if not geometry.empty else None
    diff = bodies[:, :, None] - bodies[:, None]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    reach = team.radius[:, None] + team.radius[None]
    iu = np.triu_indices(team.n, k=1)
    pair_gap = (dist - reach)[:, iu[0], iu[1]].min(axis=1)
    return {"fired": fired, "bodies": bodies, "world_gap": world_gap, "pair_gap": pair_gap}


def _per_feature(geometry, bodies: np.ndarray, radius: np.ndarray) -> dict[str, float]:
    from formationlab.world import point_segment_distance

    pts = bodies.reshape(-1, 2)
    rad = np.broadcast_to(radius, bodies.shape[:-1]).reshape(-1)
    out = {}
    for name, f in geometry.features.items():
        if f.kind == "door":
            continue
        out[name] = round(float((point_segment_distance(pts, f.segments) - rad).min()), 4)
    return out


# --------------------------------------------------------------------------------------------
# the switches
# --------------------------------------------------------------------------------------------


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(
        zip(
            np.flatnonzero(edges == 1).tolist(),
            (np.flatnonzero(edges == -1) - 1).tolist(),
            strict=True,
        )
    )


def _zone_feature(geometry, bodies: np.ndarray, radius, margin: float, crossed: list[str]):
    """The feature a zone is about: a crossed door whose wall is too close, else the closest
    obstacle, else the closest wall."""
    from formationlab.world import point_segment_distance

    pts = bodies.reshape(-1, 2)
    rad = np.broadcast_to(radius, bodies.shape[:-1]).reshape(-1)
    best: dict[str, float] = {}
    for name, f in geometry.features.items():
        if f.kind != "door":
            best[name] = float((point_segment_distance(pts, f.segments) - rad).min())
    walls = {n for n, f in geometry.features.items() if f.kind == "wall" and best[n] < margin}
    for name in crossed:
        f = geometry.features[name]
        gap = point_segment_distance(pts, f.segments) - rad
        if gap.min() <= 0.5 and any(_owns(geometry, w, f) for w in walls):
            return name
    obstacles = [n for n, f in geometry.features.items() if f.kind == "obstacle"]
    pool = [n for n in obstacles if best[n] < margin] or [n for n in best if best[n] < margin]
    return min(pool, key=lambda n: best[n]) if pool else min(best, key=lambda n: best[n])


def _owns(geometry, wall: str, door) -> bool:
    """Whether ``door`` is a gap of ``wall`` (one of its posts ends a piece of the wall)."""
    segs = geometry.features[wall].segments.reshape(-1, 2)
    return bool(
        np.min(np.hypot(*(segs - door.vertices[0]).T)) < 1e-6
        or np.min(np.hypot(*(segs - door.vertices[1]).T)) < 1e-6
    )


def _schedule(frame, t, team, cands, opts, geometry, doors, direction, speed, crossed, decisions):
    """Zones where the original shape is too close, the shape for each, the triggers."""
    from formationlab.world import clearance

    def gap_of(c: _Candidate) -> np.ndarray:
        if geometry.empty:
            return np.full(len(t), np.inf)
        return clearance(geometry, _place(frame, team.bodies(c.offsets)), team.radius).min(axis=1)

    class _Lazy(dict):  # each candidate's clearance along the path, computed when asked
        def __missing__(self, k: int) -> np.ndarray:
            self[k] = gap_of(cands[k])
            return self[k]

    gaps = _Lazy()
    pad = opts.allowance / speed
    zones: list[list[float]] = []
    for ia, ib in _runs(gaps[0] < opts.margin):
        zones.append([float(t[ia]) - pad, float(t[ib]) + pad])

    def choose(lo: float, hi: float) -> int | None:
        inside = (t >= lo) & (t <= hi)
        for k in range(1, len(cands)):
            if cands[k].split is not None and not lo <= cands[k].split_at <= hi:
                continue  # two lanes round an obstacle this zone does not pass
            if gaps[k][inside].min() >= opts.margin:
                return k
        return None

    plan: list[dict[str, Any]] = []  # {lo, hi, cand}
    for lo, hi in zones:
        k = choose(lo, hi)
        if k is None:
            plan.append({"lo": lo, "hi": hi, "cand": k})
            break
        if plan:
            prev = plan[-1]
            back = _morph_time(cands[prev["cand"]].offsets, team.offsets, speed)
            ahead = _morph_time(team.offsets, cands[k].offsets, speed) if k else 0.0
            if lo - ahead < prev["hi"] + back + pad:
                prev.update(hi=hi, cand=choose(prev["lo"], hi))
                if prev["cand"] is None:
                    break
                continue
        plan.append({"lo": lo, "hi": hi, "cand": k})
    switches: list[dict[str, Any]] = []
    shapes = [team.offsets]
    for zone in plan:
        lo, hi, k = zone["lo"], zone["hi"], zone["cand"]
        inside = (t >= lo) & (t <= hi)
        bodies0 = _place(frame[inside], team.bodies(team.offsets))
        name = _zone_feature(geometry, bodies0, team.radius, opts.margin, crossed)
        if k is None:
            raise _no_shape(name, geometry, doors, team, cands, opts, gaps, inside)
        cand = cands[k]
        t_in = _morph_time(team.offsets, cand.offsets, speed)
        t_out = _morph_time(cand.offsets, team.offsets, speed)
        # the morphs themselves clear too: start the narrowing earlier, the restore later,
        # until every blended slot keeps the margin
        fire_in = max(0.0, lo - t_in)
        while (
            fire_in > 0.0
            and _blend_gap(frame, t, team, team.offsets, cand.offsets, fire_in, t_in, geometry)
            < opts.margin
        ):
            fire_in = max(0.0, fire_in - 0.5)
        # the restore waits until every robot of the narrow shape is past the feature (so a
        # `past` trigger can say when), and until its morph keeps the margin all along
        far = _far_vertex(geometry.features[name], direction)
        past = np.flatnonzero(
            (t >= hi)
            & (
                ((_place(frame, team.bodies(cand.offsets)) - far) @ direction).min(axis=1)
                >= opts.allowance
            )
        )
        fire_out = float(t[past[0]]) if len(past) else hi
        while (
            fire_out < t[-1]
            and _blend_gap(frame, t, team, cand.offsets, team.offsets, fire_out, t_out, geometry)
            < opts.margin
        ):
            fire_out += 0.5
        i_in = int(np.searchsorted(t, fire_in))
        i_out = min(int(np.searchsorted(t, fire_out)), len(t) - 1)
        near = _near_trigger(frame, t, team, geometry, name, i_in)
        past = _past_trigger(frame, t, team, cand, geometry, name, i_out, direction)
        switches.append({"trigger": near, "formation": cand.formation, "transition": t_in})
        back = {k2: team.formation[k2] for k2 in ("shape", "spacing", "half_angle_deg")}
        switches.append({"trigger": past, "formation": back, "transition": t_out})
        shapes += [cand.offsets, team.offsets]
        kind = geometry.features[name].kind
        what = (
            f"door {name!r} ({geometry.features[name].width:g} m)"
            if kind == "door"
            else (f"{kind} {name!r}")
        )
        keep = (
            "" if k == 0 else f" ({cands[0].label} would come within {gaps[0][inside].min():.2f} m)"
        )
        decisions.append(
            {
                "feature": name,
                "decision": cand.label,
                "reason": f"{what}: the least-deforming allowed shape that keeps the "
                f"{opts.margin:g} m margin{keep}; morph {t_in:g} s, done "
                f"{opts.allowance:g} m before the narrow part, restored when every robot is "
                f"{opts.allowance:g} m clear",
            }
        )
        zone.update(t_in=t_in, t_out=t_out, fire_in=fire_in, fire_out=float(t[i_out]))
    return switches, shapes, plan


def _blend_gap(frame, t, team, a, b, at: float, duration: float, geometry) -> float:
    """Least clearance of the slots morphing from ``a`` to ``b`` from ``at`` for ``duration``."""
    from formationlab.world import clearance

    if geometry.empty:
        return math.inf
    inside = (t >= at) & (t <= at + duration)
    if not inside.any():
        return math.inf
    u = _sigma((t[inside] - at) / duration)[:, None, None]
    local = (1 - u) * a + u * b
    local[..., 0] -= team.hand
    return float(clearance(geometry, _place(frame[inside], local), team.radius).min())


def _near_trigger(frame, t, team, geometry, name, i_in) -> dict[str, Any]:
    from formationlab.world import point_segment_distance

    if i_in <= 0:
        return {"kind": "time", "at": 0.0}
    bodies = _place(frame[i_in : i_in + 1], team.bodies(team.offsets))[0]
    d = point_segment_distance(bodies, geometry.features[name].segments)
    robot = int(np.argmin(d))
    return {
        "kind": "near",
        "robots": [robot + 1],
        "feature": name,
        "distance": math.ceil(float(d[robot]) * 1000) / 1000,
    }


def _far_vertex(feature: Any, direction: np.ndarray) -> np.ndarray:
    """The feature's vertex farthest along the travel direction (what `past` measures from)."""
    return feature.vertices[np.argmax(feature.vertices @ direction)]


def _past_trigger(frame, t, team, cand, geometry, name, i_out, direction) -> dict[str, Any]:
    feature = geometry.features[name]
    far = feature.vertices[np.argmax(feature.vertices @ direction)]
    bodies = _place(frame[i_out : i_out + 1], team.bodies(cand.offsets))[0]
    ahead = float(((bodies - far) @ direction).min())
    if ahead < 0.0:  # the feature is not behind the team along the travel direction
        return {"kind": "time", "at": round(float(t[i_out]), 3)}
    return {
        "kind": "past",
        "robots": list(range(1, team.n + 1)),
        "feature": name,
        "distance": math.floor(ahead * 1000) / 1000,
    }


def _no_shape(name, geometry, doors, team, cands, opts, gaps, inside) -> ConfigError:
    f = geometry.features[name]
    best = max(range(len(cands)), key=lambda k: gaps[k][inside].min())
    got = gaps[best][inside].min()
    if f.kind == "door":
        path, door, _, _ = doors[name]
        return ConfigError(
            path,
            door.width,
            f"a door the team passes with a {opts.margin:g} m margin: no plan through door "
            f"{name!r} ({f.width:g} m) — the best allowed shape ({cands[best].label}) comes "
            f"within {got:.2f} m",
        )
    return ConfigError(
        "world",
        name,
        f"room to pass {f.kind} {name!r} with a {opts.margin:g} m margin: no plan — the best "
        f"allowed shape ({cands[best].label}) comes within {got:.2f} m",
    )


# --------------------------------------------------------------------------------------------
# the public entry points
# --------------------------------------------------------------------------------------------


def _options(raw: Any) -> AutoOptions:
    if raw == "auto":
        return AutoOptions()
    if isinstance(raw, dict) and set(raw) == {"auto"}:
        inner = raw["auto"]
        if inner is None:
            return AutoOptions()
        if not isinstance(inner, dict):
            raise ConfigError("plan.auto", inner, "a mapping of planner options")
        try:
            return AutoOptions.model_validate(inner)
        except ValidationError as exc:
            from formationlab.scenario import ScenarioError, _convert

            errors = [_convert(e, AutoOptions, prefix=("plan", "auto")) for e in exc.errors()]
            raise ScenarioError(errors) from None
    raise ConfigError("plan", raw, "a list of switches, auto, or {auto: {...}}")


def is_auto(data: Any) -> bool:
    """Whether scenario data asks for planning: ``motion.kind: goal`` or ``plan: auto``, or a
    planned scenario (``motion.autoplan``) whose planning inputs (robots, formation, world,
    start, goal, speeds, options) were changed since, e.g. by ``--set world.…``.

    Examples
    --------
    >>> is_auto({"plan": "auto"}), is_auto({"plan": []})
    (True, False)
    """
    if not isinstance(data, dict):
        return False
    plan = data.get("plan")
    motion = data.get("motion")
    auto_plan = plan == "auto" or (isinstance(plan, dict) and "auto" in plan)
    if auto_plan or (isinstance(motion, dict) and motion.get("kind") == "goal"):
        return True
    record = motion.get("autoplan") if isinstance(motion, dict) else None
    if not isinstance(record, dict) or "inputs" not in record:
        return False
    try:
        options = (record.get("request") or {}).get("options")
        return _fingerprint(_base(data)[0], options) != record["inputs"]
    except (ConfigError, ValidationError, KeyError, TypeError, ValueError):
        return True  # let the planner report what is wrong


def _base(data: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """Every section but the motion and the plan validated as usual; the motion's data."""
    from formationlab.scenario import Scenario, ScenarioError, _convert

    motion = dict(data.get("motion") or {})
    base = {
        **data,
        "motion": {**motion, "kind": "static", "goal": None, "path": [], "autoplan": None},
        "plan": [],
    }
    base.pop("events", None)
    try:
        return Scenario.model_validate(base), motion
    except ValidationError as exc:
        errors: list[ConfigError] = []
        for e in exc.errors(include_url=False):
            converted = _convert(e, Scenario)
            errors.extend(converted if isinstance(converted, list) else [converted])
        raise ScenarioError(errors) from None


def _fingerprint(sc: Any, options: Any) -> str:
    """A digest of what the plan was made from (changing any of it plans again)."""
    import hashlib
    import json

    mo = sc.motion
    what = {
        "robots": [r.model_dump(mode="json") for r in sc.robots],
        "formation": sc.formation.model_dump(mode="json"),
        "world": sc.world.model_dump(mode="json"),
        "motion": [list(mo.start), mo.cruise_speed, mo.max_accel],
        "options": options,
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def plan_scenario(data: dict[str, Any]) -> PlanReport:
    """Plan a scenario given as data with a goal (and ``plan: auto``): the report only.

    Examples
    --------
    >>> sc = random_world(1)
    >>> rep = plan_scenario(sc)
    >>> rep.route[-1] == tuple(sc["motion"]["goal"]), rep.expected["min_clearance_m"] > 0.3
    (True, True)
    """
    _, report = _expand(data)
    return report


def review(scenario: Any) -> PlanReport:
    """The plan of any scenario with a path, replayed on its reference (hand-made or planned).

    An auto-planned scenario gives its stored report; any other is replayed as the planner
    checks its own plans (triggers on the reference's robot discs, morphs, clearances), with
    no reasons.

    Examples
    --------
    >>> import formationlab as fl
    >>> rep = review(fl.get_scenario("door-crossing"))
    >>> rep.expected["fired_at_s"], rep.expected["min_clearance_m"]
    ([30.9, 62.65], 0.2647)
    """
    from formationlab.planning import travel_direction
    from formationlab.reference import PathMotion
    from formationlab.simulation import to_scenario

    sc = to_scenario(scenario)
    world_data = sc.world.model_dump(mode="json")
    if sc.motion.autoplan is not None:
        return PlanReport.from_dict(sc.motion.autoplan, world=world_data)
    if sc.motion.kind != "path":
        raise ConfigError("motion.kind", sc.motion.kind, "a path (or goal) to review")
    c = sc.compile()
    mo = sc.motion
    reference = PathMotion(
        mo.path,
        start=mo.start,
        cruise_speed=mo.cruise_speed,
        max_accel=mo.max_accel,
        field="motion.path",
    )
    t = np.arange(0.0, sc.integration.duration + 1e-9, _SAMPLE_S)
    frame = reference.sample(t)
    direction = travel_direction(c.frame[0, :2], c.frame[-1, :2], mo.start[2])
    switches = [sw.model_dump(mode="json") for sw in sc.plan]
    team = _team(sc)
    replay = _replay(frame, t, team, list(c.shapes), switches, c.geometry, direction)
    path = [p if isinstance(p, dict) else {"kind": getattr(p, "kind", "")} for p in mo.path]
    report = _report(
        sc,
        path,
        float("nan"),
        switches,
        [],
        replay,
        frame,
        t,
        team,
        c.geometry,
        reference,
        AutoOptions(),
        world_data,
    )
    report.margin = float("nan")
    return report


def expand(data: dict[str, Any]) -> dict[str, Any]:
    """Scenario data with ``motion.kind: goal`` / ``plan: auto`` → the concrete scenario data.

    The motion becomes a ``path`` with one ``waypoints`` primitive (the goal kept in
    ``motion.goal``, the report in ``motion.autoplan``), ``plan: auto`` a list of switches, and
    ``integration.duration`` (if not given) the path's duration plus 10 s, rounded up to 5 s.
    Raises :class:`~formationlab.errors.ConfigError` where no plan exists.

    Examples
    --------
    >>> out = expand({"robots": {"count": 3}, "motion": {"kind": "goal", "goal": [20.0, 0.0]},
    ...               "plan": "auto"})
    >>> out["motion"]["kind"], out["motion"]["path"][0]["kind"], out["plan"]
    ('path', 'waypoints', [])
    >>> out["integration"]["duration"]
    55.0
    """
    out, _ = _expand(data)
    return out


def _expand(data: dict[str, Any]) -> tuple[dict[str, Any], PlanReport]:
    from formationlab.world import compile_world

    data = dict(data)
    motion = dict(data.get("motion") or {})
    record = motion.get("autoplan")
    if motion.get("kind") == "path" and isinstance(record, dict) and "request" in record:
        # a planned scenario whose inputs changed: plan again from what was asked
        request = record["request"]
        if request.get("goal") is not None:
            motion = {**motion, "kind": "goal", "goal": request["goal"], "path": []}
        if request.get("options") is not None:
            data["plan"] = {"auto": request["options"]}
        if request.get("duration") is None and isinstance(data.get("integration"), dict):
            data["integration"] = {k: v for k, v in data["integration"].items() if k != "duration"}
    raw_plan = data.get("plan", [])
    auto = not isinstance(raw_plan, list)
    opts = _options(raw_plan) if auto else AutoOptions()
    goal_kind = motion.get("kind") == "goal"
    if not goal_kind and motion.get("kind") != "path":
        raise ConfigError(
            "motion.kind", motion.get("kind", "static"), "goal (or path) for plan: auto"
        )
    if goal_kind and motion.get("goal") is None:
        raise ConfigError("motion.goal", None, "the goal [x, y] of motion kind goal")
    sc, _ = _base({**data, "motion": motion})
    team = _team(sc)
    cands = _candidates(team, opts)
    world = sc.world
    geometry = compile_world(world)
    mo = sc.motion
    if goal_kind:
        goal = tuple(float(v) for v in motion["goal"])
        mo = mo.model_copy(update={"goal": goal})
        sc = sc.model_copy(update={"motion": mo})
    job = _Job(data, motion, raw_plan, auto, goal_kind, opts, sc, mo, team, cands, world, geometry)
    first: ConfigError | None = None
    for tune in _ATTEMPTS if goal_kind and auto else _ATTEMPTS[:1]:
        # with lanes where the route splits round an obstacle; if that plan does not hold,
        # the same attempt without splitting
        for split in (True, False) if opts.split and goal_kind else (False,):
            try:
                return _attempt(job, [], tune, split)
            except _Retry as exc:
                first = first or exc.error
                if not exc.lanes:
                    break
            except ConfigError as exc:  # no route with this attempt's allowances
                if exc.field.endswith(".width") and "one robot" in exc.expected:
                    raise  # a door too narrow for one robot: no attempt helps
                first = first or exc
                break
    raise first if first is not None else ConfigError("plan", "auto", "a plan (no plan)")


@dataclass
class _Job:
    """What every planning attempt of one scenario shares."""

    data: dict[str, Any]
    motion: dict[str, Any]
    raw_plan: Any
    auto: bool
    goal_kind: bool
    opts: AutoOptions
    sc: Any
    mo: Any
    team: _Team
    cands: list[_Candidate]
    world: Any
    geometry: Any


class _Retry(Exception):
    def __init__(self, error: ConfigError, lanes: bool):
        self.error = error
        self.lanes = lanes  # whether the plan that failed split into lanes


def _attempt(job: _Job, decisions: list, tune: tuple[float, float], split: bool):
    lanes: list[str] = []
    if job.goal_kind:
        points, crossed, lanes = _route(
            job.sc, job.team, job.cands, job.opts, decisions, tune, split
        )
        if not points:
            raise ConfigError("motion.goal", list(job.mo.goal), "a goal away from the start")
        corner = _corner_length(np.array(job.mo.start[:2]), points, tune[1])
        path = [
            {
                "kind": "waypoints",
                "points": [[float(x), float(y)] for x, y in points],
                "corner_length": round(corner, 6),
            }
        ]
    else:
        path = job.motion.get("path", [])
        crossed = [f.name for f in job.geometry.doors()]
        corner = float("nan")
    try:
        return _finish(job, decisions, path, corner, crossed, lanes, tune[0])
    except ConfigError as exc:  # the plan does not hold on the reference: the next attempt
        raise _Retry(exc, bool(lanes)) from None


def _finish(
    job: _Job,
    decisions: list,
    path: list[dict[str, Any]],
    corner: float,
    crossed: list[str],
    lanes: list[str],
    slack: float,
):
    from formationlab.planning import travel_direction
    from formationlab.reference import PathMotion

    sc, mo, team, opts, geometry = job.sc, job.mo, job.team, job.opts, job.geometry
    reference = PathMotion(
        path,
        start=mo.start,
        cruise_speed=mo.cruise_speed,
        max_accel=mo.max_accel,
        field="motion.path",
    )
    t = np.arange(0.0, reference.duration + _SETTLE_S, _SAMPLE_S)
    frame = reference.sample(t)
    direction = travel_direction(
        frame[0, :2], reference.sample(np.array([reference.duration]))[0, :2], mo.start[2]
    )
    # the candidates in order of deformation, the original first (a stable sort)
    cands = sorted(
        job.cands
        + [
            c
            for name in lanes
            if (c := _lane_candidate(team, opts, geometry.features[name], frame, t, slack))
            is not None
        ],
        key=lambda c: c.deformation,
    )
    if job.auto:
        switches, shapes, zones = _schedule(
            frame,
            t,
            team,
            cands,
            opts,
            geometry,
            _door_index(job.world),
            direction,
            mo.cruise_speed,
            crossed,
            decisions,
        )
    else:
        switches = [
            sw.model_dump(mode="json") if hasattr(sw, "model_dump") else sw for sw in job.raw_plan
        ]
        shapes = _shapes_of(sc, switches)
        zones = []
    if lanes and not any(cands[z["cand"]].split for z in zones):
        # the route was laid for lanes that no zone takes: plan it again without splitting
        raise ConfigError("plan", "auto", "a route that splits where it was laid to split")
    replay = _replay(frame, t, team, shapes, switches, geometry, direction)
    labels = [label for z in zones for label in (cands[z["cand"]].label, cands[0].label)]
    report = _report(
        sc,
        path,
        corner,
        switches,
        decisions,
        replay,
        frame,
        t,
        team,
        geometry,
        reference,
        opts,
        job.data.get("world") or {},
    )
    if labels:
        report.expected["shapes"] = labels
    if job.auto:
        _check(report, opts, switches)
    integration = dict(job.data.get("integration") or {})
    given = integration.get("duration")
    integration.setdefault("duration", float(5 * math.ceil((reference.duration + _SETTLE_S) / 5)))
    new_motion = {k: v for k, v in job.motion.items() if k not in ("goal", "path", "autoplan")}
    options = opts.model_dump(mode="json") if job.auto else None
    record = {
        **report.to_dict(),
        "request": {
            "goal": job.motion.get("goal") if job.goal_kind else None,
            "options": options,
            "duration": given,
        },
        "inputs": _fingerprint(sc, options),
    }
    new_motion.update(kind="path", path=path, autoplan=record)
    if job.goal_kind:
        new_motion["goal"] = [float(v) for v in job.motion["goal"]]
    out = {**job.data, "motion": new_motion, "plan": switches, "integration": integration}
    return out, report


def _shapes_of(sc: Any, switches: list[dict]) -> list[np.ndarray]:
    from formationlab.formations import shape_offsets

    base = sc.formation.model_dump()
    out = []
    for keys in [{}] + [sw.get("formation", {}) for sw in switches]:
        f = {**base, **keys}
        out.append(
            shape_offsets(
                f["shape"],
                sc.n_robots,
                f["spacing"],
                half_angle_deg=f["half_angle_deg"],
                offsets=f["offsets"],
                centre=f["centre"],
            )
        )
    return out


def _report(
    sc,
    path,
    corner,
    switches,
    decisions,
    replay,
    frame,
    t,
    team,
    geometry,
    reference,
    opts,
    world_data,
) -> PlanReport:
    fired = replay["fired"]
    deformed = 0.0
    for k in range(0, len(switches) - 1, 2):
        if fired[k] is not None:
            end = (
                fired[k + 1] + switches[k + 1]["transition"] if fired[k + 1] is not None else t[-1]
            )
            deformed += float(end - fired[k])
    gap = replay["world_gap"]
    fired_xy = []
    for at in fired:
        if at is None:
            fired_xy.append(None)
        else:
            i = int(np.searchsorted(t, at))
            fired_xy.append([round(float(frame[i, 0]), 3), round(float(frame[i, 1]), 3)])
    expected = {
        "min_clearance_m": round(float(gap.min()), 4) if gap is not None else None,
        "min_separation_m": round(float(replay["pair_gap"].min()), 4),
        "per_feature_m": _per_feature(geometry, replay["bodies"], team.radius)
        if not geometry.empty
        else {},
        "fired_at_s": [None if a is None else round(a, 3) for a in fired],
        "fired_xy": fired_xy,
        "deformed_s": round(deformed, 3),
        "path_length_m": round(float(reference.length), 3),
        "path_duration_s": round(float(reference.duration), 3),
    }
    route = [
        tuple(map(float, p))
        for p in (path[0]["points"] if path and path[0].get("kind") == "waypoints" else [])
    ]
    return PlanReport(
        route=route,
        corner_length=corner,
        switches=switches,
        decisions=decisions,
        expected=expected,
        margin=opts.margin,
        start=tuple(sc.motion.start),
        world=world_data,
    )


def _check(report: PlanReport, opts: AutoOptions, switches: list[dict]) -> None:
    exp = report.expected
    missing = [k + 1 for k, a in enumerate(exp["fired_at_s"]) if a is None]
    if missing:
        raise ConfigError(
            "plan",
            "auto",
            "a plan whose switches all fire on the reference",
            f"switch {missing[0]} of {len(switches)} never fires (no plan)",
        )
    if exp["min_clearance_m"] is not None and exp["min_clearance_m"] < opts.margin - 1e-3:
        worst = min(exp["per_feature_m"], key=exp["per_feature_m"].get)
        raise ConfigError(
            "plan",
            "auto",
            f"a plan keeping the {opts.margin:g} m margin",
            f"no plan found: the reference comes within {exp['min_clearance_m']:.3g} m of "
            f"{worst!r}",
        )
    if exp["min_separation_m"] < opts.margin:
        raise ConfigError(
            "plan",
            "auto",
            "a plan whose morphs keep the robots apart",
            f"no plan found: two robots' discs come within {exp['min_separation_m']:.3g} m",
        )


# --------------------------------------------------------------------------------------------
# random worlds
# --------------------------------------------------------------------------------------------


def random_world(seed: int, law: str = "coupled") -> dict[str, Any]:
    """A seeded random corridor: 1–4 walls across it, one door each, 0–3 polygon obstacles.

    The corridor runs along +x between side walls at y = ±8 m. Walls cross it every 40 m
    (± 3 m, the first at 35 m, the goal 35 m after the last), each with one door 1.2–4 m wide at
    a random offset (at least 1.5 m from the side walls); obstacles are random convex polygons
    (0.8–2 m from centre to vertex) at least 16 m from every wall, 10 m from the start and the
    goal, and 1 m from each other. The team: five robots in
    the paper's 2 m, 45° wedge about its centroid (as in the paper's obstacle avoidance: a long
    shape then turns about its middle), ``plan: auto``, the paper's initial perturbation.

    Examples
    --------
    >>> a, b = random_world(7), random_world(7)
    >>> a == b, a["motion"]["kind"], a["plan"]
    (True, 'goal', 'auto')
    >>> 1 <= len(a["world"]["walls"]) - 2 <= 4
    True
    """
    rng = np.random.default_rng([seed, 0x5EED])
    half = 8.0
    n_walls = int(rng.integers(1, 5))
    xs = [35.0 + 40.0 * k + float(rng.uniform(-3.0, 3.0)) for k in range(n_walls)]
    end = xs[-1] + 35.0
    walls: list[dict[str, Any]] = [
        {"name": "side_right", "start": [-10.0, -half], "end": [end + 10.0, -half]},
        {"name": "side_left", "start": [-10.0, half], "end": [end + 10.0, half]},
    ]
    for k, x in enumerate(xs):
        width = round(float(rng.uniform(1.2, 4.0)), 3)
        lo, hi = width / 2 + 1.5, 2 * half - width / 2 - 1.5
        walls.append(
            {
                "name": f"wall{k + 1}",
                "start": [x, -half],
                "end": [x, half],
                "doors": [
                    {
                        "name": f"door{k + 1}",
                        "at": round(float(rng.uniform(lo, hi)), 3),
                        "width": width,
                    }
                ],
            }
        )
    obstacles: list[dict[str, Any]] = []
    placed: list[tuple[float, float, float]] = []
    for o in range(int(rng.integers(0, 4))):
        for _ in range(50):
            size = float(rng.uniform(0.8, 2.0))
            cx = float(rng.uniform(10.0, end - 10.0))
            cy = float(rng.uniform(-half + 2.0, half - 2.0))
            if min(abs(cx - x) for x in xs) < 16.0 + size:
                continue
            if any(math.hypot(cx - px, cy - py) < size + ps + 1.0 for px, py, ps in placed):
                continue
            k = int(rng.integers(3, 8))
            angles = np.sort(rng.uniform(0.0, 2 * np.pi, k))
            if np.diff(np.concatenate([angles, [angles[0] + 2 * np.pi]])).max() > np.pi * 0.9:
                continue
            radii = size * rng.uniform(0.7, 1.0, k)
            poly = [
                [round(cx + r * math.cos(a), 3), round(cy + r * math.sin(a), 3)]
                for r, a in zip(radii, angles, strict=True)
            ]
            import shapely

            if not shapely.Polygon(poly).is_valid:
                continue
            obstacles.append({"name": f"obstacle{o + 1}", "polygon": poly})
            placed.append((cx, cy, size))
            break
    return {
        "name": f"random-world-{seed}",
        "description": f"random corridor {seed}: {n_walls} walls, {len(obstacles)} obstacles",
        "robots": {"count": 5, "m": 10.0, "J": 1.0, "L": 0.5, "radius": 0.3},
        "law": {"name": law},
        "formation": {
            "shape": "wedge",
            "spacing": 2.0,
            "half_angle_deg": 45.0,
            "centre": "centroid",
        },
        "motion": {
            "kind": "goal",
            "start": [0.0, 0.0, 0.0],
            "goal": [round(end, 3), 0.0],
            "cruise_speed": 0.5,
            "max_accel": 0.25,
        },
        "initial": {"position_noise": 0.2, "heading_noise": 0.1},
        "world": {"walls": walls, "obstacles": obstacles},
        "plan": "auto",
        "seed": int(seed),
    }


# --------------------------------------------------------------------------------------------
# measures of a run (what docs/planning.md compares)
# --------------------------------------------------------------------------------------------


def arrival_time(result: Any, tolerance: float = 0.1) -> float | None:
    """First time after which every robot's hand point stays within ``tolerance`` of where
    its slot ends (the goal reached and held), or None if it never does.

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate("door-crossing")
    >>> round(arrival_time(res), 2)
    82.09
    """
    from formationlab.layout import LOG_COLUMNS

    log = result.log
    hx, hy = LOG_COLUMNS.index("hx"), LOG_COLUMNS.index("hy")
    end = np.stack(
        [log[-1, :, LOG_COLUMNS.index("hx_d")], log[-1, :, LOG_COLUMNS.index("hy_d")]], -1
    )
    gap = np.hypot(log[:, :, hx] - end[:, 0], log[:, :, hy] - end[:, 1]).max(axis=1)
    far = np.flatnonzero(gap > tolerance)
    if not len(far):
        return float(result.t[0])
    if far[-1] == len(gap) - 1:
        return None
    return float(result.t[far[-1] + 1])


def deformed_time(result: Any) -> float:
    """Seconds the team spends away from its own formation: from each switch that leaves it
    to the end of the switch's morph that brings it back (the plan's odd switches restore).

    Examples
    --------
    >>> import formationlab as fl
    >>> round(deformed_time(fl.simulate("door-crossing")), 2)  # 30.88 s → 62.61 s + 8 s
    39.73
    """
    scenario = getattr(result, "scenario", None)
    if not isinstance(scenario, dict):  # a raw TeamRun: its compiled scenario
        scenario = result.team.scenario.resolved()
    plan = scenario["plan"]
    times = list(result.switch_times)
    base = scenario["formation"]
    total, left = 0.0, None
    for k, sw in enumerate(plan):
        at = times[k] if k < len(times) else None
        if at is None:
            break
        target = {**base, **sw["formation"]}
        same = all(
            target.get(key) == base.get(key)
            for key in ("shape", "spacing", "half_angle_deg", "offsets")
        )
        if not same and left is None:
            left = at
        elif same and left is not None:
            total += at + sw["transition"] - left
            left = None
    if left is not None:
        total += float(result.t[-1]) - left
    return float(total)
