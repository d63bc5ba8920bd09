"""The world: walls with door gaps, polygon obstacles, and clearance queries.

Geometry is reduced to two arrays: wall/obstacle-edge segments ``(G, 4)`` (x0, y0, x1, y1)
and obstacle polygons (for inside tests). :func:`clearance` gives the signed distance from
robot discs to the world — negative when a disc overlaps a wall or an obstacle — vectorised over
any number of points. shapely is used for validation-time geometry (overlaps at the start) and
as the reference the tests compare against.

Examples
--------
>>> w = World.model_validate({"obstacles": [{"name": "box", "center": [0, 0], "size": [2, 2]}]})
>>> geo = compile_world(w)
>>> clearance(geo, np.array([[3.0, 0.0], [0.0, 0.0]]), 0.5).round(6).tolist()
[1.5, -1.5]
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np
from pydantic import Field, model_validator

from formationlab._schema import Finite, Point, PosFloat, Strict
from formationlab.errors import ConfigError

__all__ = [
    "Door",
    "Obstacle",
    "Wall",
    "World",
    "WorldGeometry",
    "clearance",
    "compile_world",
    "geometry_arrays",
    "point_distance",
    "point_segment_distance",
]


class Door(Strict):
    """A gap in a wall: its centre at ``at`` metres from the wall's start, ``width`` wide.

    Examples
    --------
    >>> door = Door(name="door", at=5.0, width=2.0)
    >>> Wall(start=(5.0, -5.0), end=(5.0, 5.0), doors=[door]).doors[0].width
    2.0
    """

    name: str | None = Field(None, description="feature name for triggers")
    at: Finite = Field(description="distance of the door centre from the wall's start [m]")
    width: PosFloat = Field(description="clear width of the gap [m]")


class Wall(Strict):
    """A straight wall from ``start`` to ``end``, with door gaps.

    Examples
    --------
    >>> wall = Wall.model_validate({"start": [0.0, 0.0], "end": [10.0, 0.0],
    ...                             "doors": [{"at": 5.0, "width": 2.0}]})
    >>> compile_world(World(walls=[wall])).segments.tolist()  # the solid pieces beside the gap
    [[0.0, 0.0, 4.0, 0.0], [6.0, 0.0, 10.0, 0.0]]
    """

    name: str | None = Field(None, description="feature name for triggers")
    start: Point = Field(description="first end point [m]")
    end: Point = Field(description="second end point [m]")
    doors: list[Door] = Field(default_factory=list, description="gaps in the wall")

    @model_validator(mode="after")
    def _doors_fit(self) -> Wall:
        length = float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))
        if length <= 0:
            raise ValueError(f"end: got {list(self.end)}, expected a point ≠ start")
        spans = sorted((d.at - d.width / 2, d.at + d.width / 2) for d in self.doors)
        for k, (lo, hi) in enumerate(spans):
            if lo < 0 or hi > length:
                raise ValueError(
                    f"doors: got a door spanning {lo:g}…{hi:g} m, expected it within the "
                    f"wall's 0…{length:g} m"
                )
            if k and lo < spans[k - 1][1]:
                raise ValueError("doors: got overlapping doors, expected separate gaps")
        return self


class Obstacle(Strict):
    """A polygon obstacle: ``polygon`` vertices, or an axis-aligned ``center`` + ``size``.

    Examples
    --------
    >>> Obstacle(center=(1.0, 2.0), size=(2.0, 1.0)).vertices().tolist()
    [[0.0, 1.5], [2.0, 1.5], [2.0, 2.5], [0.0, 2.5]]
    """

    name: str | None = Field(None, description="feature name for triggers")
    polygon: list[Point] | None = Field(None, description="vertices [m]")
    center: Point | None = Field(None, description="centre of a rectangle [m]")
    size: tuple[PosFloat, PosFloat] | None = Field(None, description="width, height [m]")

    @model_validator(mode="after")
    def _one_form(self) -> Obstacle:
        if (self.polygon is None) == (self.center is None or self.size is None):
            raise ValueError(
                "obstacle: got an incomplete shape, expected either polygon or center and size"
            )
        if self.polygon is not None:
            import shapely  # lazy: shapely adds to every start-up otherwise

            poly = shapely.Polygon(self.polygon)
            if len(self.polygon) < 3 or not poly.is_valid or poly.area <= 0:
                raise ValueError(
                    "polygon: got an invalid polygon, expected ≥ 3 vertices, not self-crossing"
                )
        return self

    def vertices(self) -> np.ndarray:
        if self.polygon is not None:
            return np.asarray(self.polygon, dtype=float)
        cx, cy = self.center
        hx, hy = self.size[0] / 2, self.size[1] / 2
        return np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy],
                         [cx - hx, cy + hy]])  # fmt: skip


class World(Strict):
    """Walls and obstacles. Feature names must be unique (triggers refer to them).

    Examples
    --------
    A wall across x = 5 m with a 2 m door at its middle, and a 2 m box at (10, 0):

    >>> world = World.model_validate({
    ...     "walls": [{"name": "wall", "start": [5.0, -5.0], "end": [5.0, 5.0],
    ...                "doors": [{"name": "door", "at": 5.0, "width": 2.0}]}],
    ...     "obstacles": [{"name": "box", "center": [10.0, 0.0], "size": [2.0, 2.0]}]})
    >>> world.feature_names()
    ['wall', 'door', 'box']
    """

    walls: list[Wall] = Field(default_factory=list, description="straight walls with doors")
    obstacles: list[Obstacle] = Field(default_factory=list, description="polygon obstacles")

    @model_validator(mode="after")
    def _unique_names(self) -> World:
        names = [n for n in self.feature_names() if n is not None]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"world: got duplicate feature names {dupes}, expected unique names")
        return self

    def feature_names(self) -> list[str | None]:
        out: list[str | None] = []
        for wall in self.walls:
            out.append(wall.name)
            out.extend(d.name for d in wall.doors)
        out.extend(o.name for o in self.obstacles)
        return out

    @property
    def empty(self) -> bool:
        return not self.walls and not self.obstacles


@dataclass(frozen=True)
class Feature:
    """A named world feature: its outline segments and vertices (for triggers)."""

    name: str
    kind: str  # "wall", "door" or "obstacle"
    segments: np.ndarray
    vertices: np.ndarray
    width: float | None = None


@dataclass(frozen=True)
class WorldGeometry:
    """The world reduced to arrays for fast queries.

    Examples
    --------
    A wall across x = 5 m with a 2 m door at its middle, and a 2 m box at (10, 0):

    >>> world = World.model_validate({
    ...     "walls": [{"name": "wall", "start": [5.0, -5.0], "end": [5.0, 5.0],
    ...                "doors": [{"name": "door", "at": 5.0, "width": 2.0}]}],
    ...     "obstacles": [{"name": "box", "center": [10.0, 0.0], "size": [2.0, 2.0]}]})
    >>> geometry = compile_world(world)
    >>> geometry.segments.shape, len(geometry.polygons), sorted(geometry.features)
    ((6, 4), 1, ['box', 'door', 'wall'])
    >>> geometry.feature("door", "plan[1].trigger.feature").segments.tolist()  # the gap
    [[5.0, -1.0, 5.0, 1.0]]
    """

    segments: np.ndarray  # (G, 4) solid wall pieces and obstacle edges
    polygons: tuple[np.ndarray, ...]  # rings of the union of the obstacles (holes included)
    features: dict[str, Feature] = field(default_factory=dict)

    @property
    def empty(self) -> bool:
        return len(self.segments) == 0

    @functools.cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`geometry_arrays`, made once (a sweep checks every seed's start against
        the world). Not to be written to: every query of this geometry reads them."""
        rings = self.polygons
        ring_ptr = np.cumsum([0, *(len(r) for r in rings)]).astype(np.int64)
        ring_xy = np.ascontiguousarray(np.concatenate([*rings, np.empty((0, 2))]), dtype=float)
        segments = np.ascontiguousarray(self.segments, dtype=float).reshape(-1, 4)
        return segments, ring_xy, ring_ptr

    def feature(self, name: str, field_name: str) -> Feature:
        if name not in self.features:
            from formationlab.errors import UnknownNameError

            raise UnknownNameError(field_name, name, self.features)
        return self.features[name]

    def doors(self) -> list[Feature]:
        return [f for f in self.features.values() if f.kind == "door"]


def _wall_pieces(wall: Wall) -> tuple[list[np.ndarray], list[tuple[Door, np.ndarray]]]:
    start = np.asarray(wall.start, dtype=float)
    end = np.asarray(wall.end, dtype=float)
    length = float(np.linalg.norm(end - start))
    unit = (end - start) / length
    pieces, gaps = [], []
    cursor = 0.0
    for door in sorted(wall.doors, key=lambda d: d.at):
        lo, hi = door.at - door.width / 2, door.at + door.width / 2
        if lo > cursor:
            pieces.append(np.concatenate([start + cursor * unit, start + lo * unit]))
        gaps.append((door, np.concatenate([start + lo * unit, start + hi * unit])))
        cursor = hi
    if cursor < length:
        pieces.append(np.concatenate([start + cursor * unit, end]))
    return pieces, gaps


def compile_world(world: World) -> WorldGeometry:
    """Reduce a :class:`World` to segment and polygon arrays, and index its named features.

    Examples
    --------
    A wall across x = 5 m with a 2 m door at its middle, and a 2 m box at (10, 0):

    >>> world = World.model_validate({
    ...     "walls": [{"name": "wall", "start": [5.0, -5.0], "end": [5.0, 5.0],
    ...                "doors": [{"name": "door", "at": 5.0, "width": 2.0}]}],
    ...     "obstacles": [{"name": "box", "center": [10.0, 0.0], "size": [2.0, 2.0]}]})
    >>> geometry = compile_world(world)
    >>> geometry.empty, [d.name for d in geometry.doors()]
    (False, ['door'])
    """
    segments: list[np.ndarray] = []
    features: dict[str, Feature] = {}
    for w, wall in enumerate(world.walls):
        pieces, gaps = _wall_pieces(wall)
        segments.extend(pieces)
        name = wall.name or f"wall{w + 1}"
        seg = np.array(pieces).reshape(-1, 4)
        features[name] = Feature(name, "wall", seg, seg.reshape(-1, 2))
        for d, (door, gap) in enumerate(gaps):
            dname = door.name or f"{name}.door{d + 1}"
            features[dname] = Feature(dname, "door", gap[None], gap.reshape(2, 2), door.width)
    rings = []
    for o, obstacle in enumerate(world.obstacles):
        ring = obstacle.vertices()
        rings.append(ring)
        edges = np.concatenate([ring, np.roll(ring, -1, axis=0)], axis=1)
        name = obstacle.name or f"obstacle{o + 1}"
        features[name] = Feature(name, "obstacle", edges, ring)
    # Overlapping obstacles act as one solid: measure against the boundary of their union, and
    # keep its rings (holes included) for the even-odd inside test.
    polygons = _union_rings(rings)
    for ring in polygons:
        segments.extend(np.concatenate([ring, np.roll(ring, -1, axis=0)], axis=1))
    seg = np.array(segments, dtype=float).reshape(-1, 4)
    return WorldGeometry(seg, tuple(polygons), features)


def _union_rings(rings: list[np.ndarray]) -> list[np.ndarray]:
    """Exterior and interior rings (open, (k, 2)) of the union of the obstacle polygons."""
    if not rings:
        return []
    import shapely

    union = shapely.union_all([shapely.Polygon(r) for r in rings])
    parts = getattr(union, "geoms", [union])
    out = []
    for poly in parts:
        for ring in [poly.exterior, *poly.interiors]:
            out.append(np.asarray(ring.coords, dtype=float)[:-1])
    return out


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance from each point ``(P, 2)`` to the nearest segment ``(G, 4)`` → ``(P,)``.

    Examples
    --------
    >>> segments = np.array([[0.0, 0.0, 4.0, 0.0], [6.0, 0.0, 10.0, 0.0]])  # x0 y0 x1 y1
    >>> point_segment_distance(np.array([[5.0, 0.0], [2.0, 3.0]]), segments).tolist()
    [1.0, 3.0]
    """
    points = np.asarray(points, dtype=float)
    if len(segments) == 0:
        return np.full(len(points), np.inf)
    a = segments[None, :, :2]
    e = segments[None, :, 2:] - segments[None, :, :2]
    rel = points[:, None, :] - a
    length2 = np.sum(e * e, axis=-1)
    u = np.clip(np.sum(rel * e, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    gap = rel - u[..., None] * e
    return np.sqrt(np.min(np.sum(gap * gap, axis=-1), axis=1))


def _inside(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Even-odd rule: is each point inside the polygon ``ring``?"""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = ring[:, 0], ring[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


def clearance(geometry: WorldGeometry, points: np.ndarray, radius: Any) -> np.ndarray:
    """Signed clearance of robot discs to the world (distance minus radius), ``points.shape[:-1]``.

    Negative inside an obstacle or where a disc overlaps a wall. ``inf`` in an empty world.
    NaN positions give NaN. The same arithmetic as :func:`point_segment_distance` and the
    even-odd rule, compiled: one pass over the points without temporaries (a sweep computes it
    for every logged row of every run).

    Examples
    --------
    A wall across x = 5 m with a 2 m door at its middle, and a 2 m box at (10, 0):

    >>> world = World.model_validate({
    ...     "walls": [{"name": "wall", "start": [5.0, -5.0], "end": [5.0, 5.0],
    ...                "doors": [{"name": "door", "at": 5.0, "width": 2.0}]}],
    ...     "obstacles": [{"name": "box", "center": [10.0, 0.0], "size": [2.0, 2.0]}]})
    >>> geometry = compile_world(world)
    >>> points = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 0.0]])  # far, inside the box, in the door
    >>> clearance(geometry, points, 0.3).round(4).tolist()
    [4.799, -1.3, 0.7]
    """
    points = np.asarray(points, dtype=float)
    shape = points.shape[:-1]
    flat = points.reshape(-1, 2)  # a strided view of a log's columns stays a view: no copy
    out = np.empty(len(flat))
    _signed_distance(flat, *geometry_arrays(geometry), out)
    return out.reshape(shape) - np.broadcast_to(np.asarray(radius, dtype=float), shape)


def geometry_arrays(geometry: WorldGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The world as the arrays :func:`point_distance` reads: ``segments`` ``(G, 4)``, the
    rings' vertices ``ring_xy`` ``(V, 2)`` one after the other, and ``ring_ptr`` ``(R + 1,)``
    where each ring starts in them (all contiguous).

    Examples
    --------
    >>> box = World.model_validate({"obstacles": [{"name": "b", "center": [0, 0], "size": [2, 2]}]})
    >>> segments, ring_xy, ring_ptr = geometry_arrays(compile_world(box))
    >>> segments.shape, ring_xy.shape, ring_ptr.tolist()
    ((4, 4), (4, 2), [0, 4])
    """
    return geometry.arrays


@nb.njit(cache=True, error_model="numpy")
def _signed_distance(points, segments, ring_xy, ring_ptr, out):
    for p in range(points.shape[0]):
        out[p] = point_distance(points[p, 0], points[p, 1], segments, ring_xy, ring_ptr)


@nb.njit(cache=True, inline="always", error_model="numpy")
def point_distance(x, y, segments, ring_xy, ring_ptr):
    """Signed distance of the point (x, y) to the world of :func:`geometry_arrays` (negative
    inside an obstacle; NaN for a non-finite point): what :func:`clearance` computes for each
    point, for compiled callers (formationlab.summaries).

    Examples
    --------
    >>> box = World.model_validate({"obstacles": [{"name": "b", "center": [0, 0], "size": [2, 2]}]})
    >>> arrays = geometry_arrays(compile_world(box))
    >>> point_distance(3.0, 0.0, *arrays), point_distance(0.5, 0.0, *arrays)  # outside, inside
    (2.0, -0.5)
    """
    if not (np.isfinite(x) and np.isfinite(y)):
        return np.nan
    best = np.inf
    for g in range(segments.shape[0]):
        ax = segments[g, 0]
        ay = segments[g, 1]
        ex = segments[g, 2] - ax
        ey = segments[g, 3] - ay
        rx = x - ax
        ry = y - ay
        length2 = ex * ex + ey * ey
        u = (rx * ex + ry * ey) / (length2 if length2 > 0 else 1.0)
        u = min(max(u, 0.0), 1.0)
        gx = rx - u * ex
        gy = ry - u * ey
        best = min(best, gx * gx + gy * gy)
    inside = False
    for r in range(ring_ptr.shape[0] - 1):
        first = ring_ptr[r]
        last = ring_ptr[r + 1]
        crossings = 0
        for v in range(first, last):
            w = v + 1 if v + 1 < last else first
            x0 = ring_xy[v, 0]
            y0 = ring_xy[v, 1]
            x1 = ring_xy[w, 0]
            y1 = ring_xy[w, 1]
            if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
                crossings += 1
        if crossings % 2 == 1:
            inside = not inside  # even-odd over the union's rings: holes are outside
    d = np.sqrt(best)
    return -d if inside else d


def to_geojson(world: World, geometry: WorldGeometry, radius: np.ndarray) -> dict[str, Any]:
    """The world as a GeoJSON FeatureCollection plus the robot radii."""
    feats = []
    for w, wall in enumerate(world.walls):
        name = wall.name or f"wall{w + 1}"
        f = geometry.features[name]
        feats.append({
            "type": "Feature",
            "properties": {"kind": "wall", "name": name},
            "geometry": {"type": "MultiLineString",
                         "coordinates": [[s[:2].tolist(), s[2:].tolist()] for s in f.segments]},
        })  # fmt: skip
    for f in geometry.doors():
        feats.append({
            "type": "Feature",
            "properties": {"kind": "door", "name": f.name, "width_m": f.width},
            "geometry": {"type": "LineString", "coordinates": f.vertices.tolist()},
        })  # fmt: skip
    for f in (f for f in geometry.features.values() if f.kind == "obstacle"):
        closed = np.vstack([f.vertices, f.vertices[:1]]).tolist()
        feats.append({
            "type": "Feature",
            "properties": {"kind": "obstacle", "name": f.name},
            "geometry": {"type": "Polygon", "coordinates": [closed]},
        })  # fmt: skip
    return {
        "type": "FeatureCollection",
        "features": feats,
        "robot_radius_m": [float(r) for r in radius],
    }


def check_start_clear(geometry: WorldGeometry, starts: np.ndarray, radius: np.ndarray) -> None:
    """Reject a world whose walls or obstacles overlap a robot's starting disc."""
    if geometry.empty:
        return
    gap = clearance(geometry, starts, radius)
    bad = np.flatnonzero(gap <= 0)
    if len(bad):
        i = int(bad[0])
        raise ConfigError(
            "world",
            f"robot {i + 1} starting at ({starts[i, 0]:.3g}, {starts[i, 1]:.3g})",
            "walls and obstacles clear of every robot's starting disc",
            f"clearance {gap[i]:.3g} m",
        )
