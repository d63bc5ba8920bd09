"""formationlab.world against shapely and brute force: clearance, segment distances, features."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.errors import ConfigError, UnknownNameError
from formationlab.world import (
    World,
    check_start_clear,
    clearance,
    compile_world,
    point_segment_distance,
    to_geojson,
)

# shapely warns on degenerate geometry of the reference computations; ours must stay silent
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning:shapely")

coord = st.floats(-30.0, 30.0, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def convex_polygons(draw):
    """A random convex polygon: the hull of 3–9 random points in a random box ≤ 14 m."""
    x0, y0 = draw(st.floats(-25.0, 15.0)), draw(st.floats(-25.0, 15.0))
    size = draw(st.floats(1.0, 14.0))
    # on a 1 nm grid: no edge off horizontal by 1e-307 (see the overflow regression test below)
    side = st.floats(0.0, size).map(lambda v: round(v, 9))
    pts = draw(st.lists(st.tuples(side, side), min_size=3, max_size=9))
    hull = shapely.MultiPoint([(x0 + x, y0 + y) for x, y in pts]).convex_hull
    assume(isinstance(hull, shapely.Polygon) and hull.area > 0.5)
    ring = list(hull.exterior.coords)[:-1]
    if draw(st.booleans()):
        ring = ring[::-1]  # either orientation
    return [list(p) for p in ring]


@st.composite
def walls(draw):
    """A wall with 0–3 non-overlapping doors."""
    start = (draw(coord), draw(coord))
    angle = draw(st.floats(0.0, 2 * math.pi))
    length = draw(st.floats(1.0, 40.0))
    end = (start[0] + length * math.cos(angle), start[1] + length * math.sin(angle))
    n_doors = draw(st.integers(0, 3))
    cuts = sorted(draw(st.lists(st.floats(0.0, 0.999), min_size=2 * n_doors, max_size=2 * n_doors)))
    doors = []
    for k in range(n_doors):
        # a sliver of wall between doors: centre ± half width must not overlap by rounding
        lo, hi = (cuts[2 * k] + 1e-6) * length, (cuts[2 * k + 1] - 1e-6) * length
        if hi - lo > 1e-3:
            doors.append({"at": (lo + hi) / 2, "width": hi - lo})
    return {"start": list(start), "end": list(end), "doors": doors}


@st.composite
def worlds(draw):
    """0–3 walls with doors and 0–4 convex obstacles (which may overlap), at least one thing."""
    obstacles = [{"polygon": poly} for poly in draw(st.lists(convex_polygons(), max_size=4))]
    if draw(st.booleans()):
        obstacles.append(
            {
                "center": [draw(coord), draw(coord)],
                "size": [draw(st.floats(0.5, 5.0)), draw(st.floats(0.5, 5.0))],
            }
        )
    wall_list = draw(st.lists(walls(), max_size=3))
    assume(obstacles or wall_list)
    return {"walls": wall_list, "obstacles": obstacles}


def _shapely_segment(a, b) -> shapely.Geometry:
    # shapely mishandles near-degenerate line strings (wrong or infinite distances): they are
    # points anyway
    if math.dist(a, b) < 1e-9:
        return shapely.Point(a)
    return shapely.LineString([a, b])


def _wall_pieces(wall: dict) -> list[shapely.Geometry]:
    """The solid parts of a wall, computed here from its door spans (not by world.py)."""
    a, b = np.asarray(wall["start"], float), np.asarray(wall["end"], float)
    length = float(np.linalg.norm(b - a))
    unit = (b - a) / length
    pieces, cursor = [], 0.0
    for door in sorted(wall["doors"], key=lambda d: d["at"]):
        lo, hi = door["at"] - door["width"] / 2, door["at"] + door["width"] / 2
        if lo > cursor:
            pieces.append(_shapely_segment(a + cursor * unit, a + lo * unit))
        cursor = hi
    if cursor < length:
        pieces.append(_shapely_segment(a + cursor * unit, b))
    return pieces


def _reference(data: dict, points: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Signed clearance by shapely: outside, the distance to the union of walls and obstacles;
    inside the obstacles' union, minus the distance to its boundary or to a wall piece; minus
    the radius."""
    world = World.model_validate(data)
    pieces = [piece for wall in data["walls"] for piece in _wall_pieces(wall)]
    solid = shapely.union_all([shapely.Polygon(o.vertices()) for o in world.obstacles])
    edges = shapely.union_all([*pieces, solid.boundary])
    everything = shapely.union_all([*pieces, solid])
    if everything.is_empty:  # every wall is one big door
        return np.full(len(points), np.inf)
    pts = shapely.points(points)
    inside = shapely.contains(solid, pts) if not solid.is_empty else np.zeros(len(pts), bool)
    out = np.where(inside, -shapely.distance(pts, edges), shapely.distance(pts, everything))
    return out - radius


@settings(max_examples=150, deadline=None)
@given(
    data=worlds(),
    points=st.lists(st.tuples(coord, coord), min_size=1, max_size=25),
    radius=st.floats(0.0, 2.0),
)
def test_clearance_agrees_with_shapely(data, points, radius):
    world = World.model_validate(data)
    pts = np.array(points, dtype=float)
    # also points exactly on vertices and inside obstacles
    for ob in world.obstacles:
        ring = ob.vertices()
        pts = np.vstack([pts, ring[:1], ring.mean(axis=0, keepdims=True)])
    got = clearance(compile_world(world), pts, radius)
    want = _reference(data, pts, np.full(len(pts), radius))
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(data=worlds(), n=st.integers(1, 6), rows=st.integers(1, 4))
def test_clearance_keeps_the_leading_shape_and_per_robot_radii(data, n, rows):
    world = World.model_validate(data)
    rng = np.random.default_rng(n * 31 + rows)
    pts = rng.uniform(-30.0, 30.0, size=(rows, n, 2))
    radius = rng.uniform(0.1, 1.0, size=(rows, n))
    got = clearance(compile_world(world), pts, radius)
    assert got.shape == (rows, n)
    want = _reference(data, pts.reshape(-1, 2), radius.ravel()).reshape(rows, n)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


def test_clearance_of_an_empty_world_is_infinite_and_nan_stays_nan():
    geo = compile_world(World())
    assert np.all(np.isinf(clearance(geo, np.zeros((3, 2)), 0.3)))
    geo = compile_world(World.model_validate({"obstacles": [{"center": [0, 0], "size": [1, 1]}]}))
    out = clearance(geo, np.array([[np.nan, 0.0], [2.0, 0.0]]), 0.5)
    assert math.isnan(out[0]) and out[1] == pytest.approx(1.0)


def test_a_point_inside_two_overlapping_obstacles_has_a_negative_clearance():
    world = World.model_validate(
        {
            "obstacles": [
                {"center": [0.0, 0.0], "size": [4.0, 4.0]},
                {"center": [1.0, 0.0], "size": [4.0, 4.0]},
            ]
        }
    )
    got = clearance(compile_world(world), np.array([[0.5, 0.0], [-1.5, 0.0], [5.0, 0.0]]), 0.3)
    # inside both: 2 m from the union's boundary (x = −2 or y = ±2), not 1.5 m from an inner edge
    np.testing.assert_allclose(got, [-2.3, -0.8, 1.7], atol=1e-12)


def test_a_nearly_horizontal_obstacle_edge_does_not_warn():
    world = World.model_validate({"obstacles": [{"polygon": [[0, 0], [0, 10], [10, 1e-307]]}]})
    got = clearance(compile_world(world), np.array([[1.0, 5.0], [20.0, 5.0]]), 0.0)
    assert got[0] < 0.0 < got[1]


# ------------------------------------------------------------------------------- segments


def _brute_distance(p, segments) -> float:
    best = math.inf
    for x0, y0, x1, y1 in segments:
        ex, ey = x1 - x0, y1 - y0
        length2 = ex * ex + ey * ey
        u = 0.0 if length2 == 0 else ((p[0] - x0) * ex + (p[1] - y0) * ey) / length2
        u = min(1.0, max(0.0, u))
        best = min(best, math.hypot(p[0] - x0 - u * ex, p[1] - y0 - u * ey))
    return best


@settings(max_examples=200, deadline=None)
@given(
    points=st.lists(st.tuples(coord, coord), min_size=1, max_size=12),
    segments=st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=12),
    degenerate=st.booleans(),
)
def test_point_segment_distance_matches_brute_force(points, segments, degenerate):
    segs = np.array(segments, dtype=float)
    if degenerate:  # a zero-length segment is a point
        segs[0, 2:] = segs[0, :2]
    pts = np.array(points, dtype=float)
    got = point_segment_distance(pts, segs)
    want = np.array([_brute_distance(p, segs) for p in pts])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    lines = shapely.union_all([_shapely_segment(s[:2], s[2:]) for s in segs])
    by_shapely = shapely.distance(shapely.points(pts), lines)
    np.testing.assert_allclose(got, by_shapely, rtol=0.0, atol=1e-9)


def test_point_segment_distance_without_segments_is_infinite():
    assert np.all(np.isinf(point_segment_distance(np.zeros((2, 2)), np.zeros((0, 4)))))


# ------------------------------------------------------------------------------- features


def test_walls_are_split_at_their_doors_and_features_are_named():
    world = World.model_validate(
        {
            "walls": [
                {
                    "start": [0, 0],
                    "end": [10, 0],
                    "doors": [{"at": 2, "width": 1}, {"name": "main", "at": 7, "width": 2}],
                }
            ],
            "obstacles": [{"polygon": [[0, 5], [2, 5], [1, 7]]}],
        }
    )
    geo = compile_world(world)
    assert set(geo.features) == {"wall1", "wall1.door1", "main", "obstacle1"}
    np.testing.assert_allclose(
        geo.features["wall1"].segments, [[0, 0, 1.5, 0], [2.5, 0, 6, 0], [8, 0, 10, 0]]
    )
    np.testing.assert_allclose(geo.features["main"].segments, [[6, 0, 8, 0]])
    assert geo.features["main"].width == 2.0
    assert len(geo.segments) == 3 + 3  # wall pieces + triangle edges
    with pytest.raises(UnknownNameError, match="did you mean 'main'"):
        geo.feature("mian", "plan[1].trigger.feature")
    gj = to_geojson(world, geo, np.full(3, 0.25))
    kinds = [(f["properties"]["kind"], f["geometry"]["type"]) for f in gj["features"]]
    assert kinds == [
        ("wall", "MultiLineString"),
        ("door", "LineString"),
        ("door", "LineString"),
        ("obstacle", "Polygon"),
    ]
    assert gj["robot_radius_m"] == [0.25] * 3


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"walls": [{"start": [0, 0], "end": [0, 0]}]}, "expected a point ≠ start"),
        (
            {"walls": [{"start": [0, 0], "end": [4, 0], "doors": [{"at": 3.8, "width": 1}]}]},
            "within the wall's 0…4 m",
        ),
        (
            {
                "walls": [
                    {
                        "start": [0, 0],
                        "end": [9, 0],
                        "doors": [{"at": 3, "width": 2}, {"at": 4, "width": 2}],
                    }
                ]
            },
            "overlapping",
        ),
        ({"obstacles": [{"polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}, "self-crossing"),
        ({"obstacles": [{"center": [0, 0]}]}, "either polygon or center and size"),
        (
            {
                "obstacles": [
                    {"name": "a", "center": [0, 0], "size": [1, 1]},
                    {"name": "a", "center": [5, 0], "size": [1, 1]},
                ]
            },
            "duplicate",
        ),
    ],
)
def test_bad_worlds_are_clear_errors(data, needle):
    with pytest.raises(fl.ScenarioError, match=needle):
        fl.parse_scenario({"world": data})


def test_check_start_clear_names_the_robot_and_the_clearance():
    geo = compile_world(World.model_validate({"obstacles": [{"center": [3, 0], "size": [2, 2]}]}))
    check_start_clear(geo, np.array([[0.0, 0.0], [0.0, 5.0]]), np.full(2, 0.3))
    with pytest.raises(ConfigError) as info:
        check_start_clear(geo, np.array([[0.0, 0.0], [2.2, 0.5]]), np.full(2, 0.3))
    assert str(info.value).startswith("world: got 'robot 2 starting at (2.2, 0.5)'")
    assert "clearance -0.5 m" in str(info.value)
