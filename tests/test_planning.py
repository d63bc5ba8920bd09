"""Formation planning on simulated runs: morph continuity, trigger timing, arming, world.json."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import shape as geojson_shape

import formationlab as fl
from formationlab import paper
from formationlab.metrics import LOG_COLUMNS

COL = {name: k for k, name in enumerate(LOG_COLUMNS)}
VEL = [COL["hvx_d"], COL["hvy_d"]]
ACC = [COL["hax_d"], COL["hay_d"]]
POS = [COL["hx_d"], COL["hy_d"]]
SIGMA1_MAX = 15.0 / 8.0  # max σ' of the quintic smoothstep
SIGMA2_MAX = 10.0 / math.sqrt(3.0)  # max |σ''|


def _turning_plan() -> dict:
    """A wedge on a left arc, morphing to a column and back while the frame rotates."""
    return {
        "name": "turning-morph",
        "robots": {"count": 5},
        "formation": {"shape": "wedge", "spacing": 2.0},
        "motion": {
            "kind": "path",
            "path": [{"kind": "turn_left", "radius": 10.0, "angle_deg": 180.0}],
        },
        "plan": [
            {
                "trigger": {"kind": "time", "at": 8.0},
                "formation": {"shape": "column"},
                "transition": 6.0,
            },
            {
                "trigger": {"kind": "time", "at": 20.0},
                "formation": {"shape": "wedge"},
                "transition": 6.0,
            },
        ],
        "integration": {"duration": 40.0},
    }


@pytest.fixture(scope="module")
def runs():
    door = paper.door_crossing(duration=80.0)
    batch = fl.simulate_batch([door, _turning_plan()])
    return {"door": (door, batch[0]), "turn": (_turning_plan(), batch[1])}


def _same(geometry: dict, expected: shapely.Geometry) -> bool:
    """A GeoJSON geometry equals ``expected`` up to rounding (vertex order free)."""
    return geojson_shape(geometry).hausdorff_distance(expected) < 1e-9


def _row(res, t: float) -> int:
    return int(np.argmin(np.abs(res.t - t)))


def _steps(res, cols) -> np.ndarray:
    """|Δ| of a 2-vector log column pair between consecutive rows, (rows − 1, N)."""
    return np.linalg.norm(np.diff(res.log[:, :, cols], axis=0), axis=-1)


@pytest.mark.parametrize("case", ["door", "turn"])
@pytest.mark.parametrize("cols", [VEL, ACC], ids=["velocity", "acceleration"])
def test_desired_velocity_and_acceleration_do_not_jump_at_switches(runs, case, cols):
    sc, res = runs[case]
    steps = _steps(res, cols)
    tc = res.t[1] - res.t[0]
    assert all(t is not None for t in res.switch_times)
    for switch, fired in zip(sc["plan"], res.switch_times, strict=True):
        duration = switch["transition"]
        start, end = _row(res, fired), _row(res, fired + duration)
        middle = steps[_row(res, fired + 0.25 * duration) : _row(res, fired + 0.75 * duration)]
        typical = middle.max()
        assert typical > 0
        for edge in (start, end):  # the morph's start (the firing tick) and its end
            around = steps[edge - 5 : edge + 5]
            assert around.max() <= 3.0 * typical, (fired, edge, around.max(), typical)
        # A C⁰ (linear) blend would step the desired velocity by |Δd|/T at the firing tick:
        # far above what is allowed, so this check would catch it.
        delta = res.log[end][:, POS] - res.log[start][:, POS]
        if cols == VEL and case == "door":
            assert np.linalg.norm(delta, axis=1).max() / duration > 10 * 3.0 * typical
        assert np.all(np.isfinite(steps)) and steps.max() < 10 * tc


def test_morph_derivatives_are_bounded_by_the_quintic(runs):
    """On a straight at cruise speed ḣ^d − ṗ = ḋ and ḧ^d − p̈ = d̈, bounded by σ', σ''."""
    sc, res = runs["door"]
    for switch, fired in zip(sc["plan"], res.switch_times, strict=True):
        duration = switch["transition"]
        a, b = _row(res, fired), _row(res, fired + duration)
        frame = res.frame[a : b + 1]
        assert np.allclose(frame[:, 4:6], 0.0) and np.allclose(frame[:, 6:9], 0.0)  # cruising
        offset = res.log[a : b + 1, :, POS] - frame[:, None, 0:2]
        shift = np.linalg.norm(offset[-1] - offset[0], axis=-1)  # |Δd| per robot
        d_vel = np.linalg.norm(res.log[a : b + 1, :, VEL] - frame[:, None, 2:4], axis=-1)
        d_acc = np.linalg.norm(res.log[a : b + 1, :, ACC] - frame[:, None, 4:6], axis=-1)
        assert np.all(d_vel <= SIGMA1_MAX * shift / duration + 1e-9)
        assert np.all(d_acc <= SIGMA2_MAX * shift / duration**2 + 1e-9)
        # and the peaks are reached (the bound is tight: the morph is the quintic)
        assert d_vel.max() == pytest.approx(SIGMA1_MAX * shift.max() / duration, rel=1e-3)
        assert d_acc.max() == pytest.approx(SIGMA2_MAX * shift.max() / duration**2, rel=2e-2)


def _timed(times: list[float], transitions: list[float], control_period: float = 0.01) -> dict:
    shapes = ["column", "line", "wedge", "diamond"]
    return {
        "robots": {"count": 5},
        "formation": {"shape": "line"},
        "plan": [
            {
                "trigger": {"kind": "time", "at": at},
                "formation": {"shape": shapes[k % 4]},
                "transition": tr,
            }
            for k, (at, tr) in enumerate(zip(times, transitions, strict=True))
        ],
        "integration": {"duration": 12.0, "control_period": control_period},
    }


@pytest.mark.parametrize("control_period", [0.01, 0.05])
def test_a_time_trigger_fires_within_one_control_period_of_its_time(control_period):
    ats = [0.0, 0.004, 1.234, 2.0, 3.9999, 7.25]
    batch = fl.simulate_batch([_timed([at], [1.0], control_period) for at in ats])
    for at, res in zip(ats, batch, strict=True):
        (fired,) = res.switch_times
        assert 0.0 <= fired - at <= control_period + 1e-9, (at, fired)
        assert fired == pytest.approx(round(fired / control_period) * control_period, abs=1e-9)


def test_a_switch_is_armed_only_after_the_previous_morph_ended():
    """Switches 2 and 3 are due long before: each waits for the previous morph to end."""
    data = _timed([1.0, 0.5, 0.0], [5.0, 2.5, 1.0])
    data["world"] = {"obstacles": [{"name": "far", "center": [100.0, 0.0], "size": [1.0, 1.0]}]}
    data["plan"][2]["trigger"] = {"kind": "near", "feature": "far", "distance": 1e3}
    res = fl.simulate(data)
    first, second, third = res.switch_times
    assert first == pytest.approx(1.0, abs=1e-9)
    assert 0.0 <= second - (first + 5.0) < 0.01 + 1e-9
    assert 0.0 <= third - (second + 2.5) < 0.01 + 1e-9
    # when the second switch fires, the first morph has fully arrived at the column
    row = _row(res, second)
    hands = res.log[row][:, POS]
    offsets = hands - hands[0]
    column = np.column_stack([-2.0 * np.arange(5), np.zeros(5)])
    np.testing.assert_allclose(offsets, column, atol=1e-9)


def test_a_trigger_that_never_comes_true_never_fires_and_blocks_the_rest():
    data = _timed([1e6, 0.0], [1.0, 1.0])
    res = fl.simulate(data)
    assert res.switch_times == [None, None]


def test_world_json_holds_geojson_geometry_radius_and_fired_plan(runs, tmp_path):
    data = paper.door_crossing(duration=80.0)
    data["world"]["obstacles"] = [{"name": "crate", "center": [10.0, 8.0], "size": [2.0, 1.0]}]
    data["world"]["walls"].append({"start": [-5.0, 12.0], "end": [40.0, 12.0]})
    data["plan"].append({"trigger": {"kind": "time", "at": 1e6}, "transition": 1.0})
    res = fl.simulate(data)
    res.save(tmp_path / "run")
    world = json.loads((tmp_path / "run" / "world.json").read_text(encoding="utf-8"))

    assert world["type"] == "FeatureCollection"
    assert world["robot_radius_m"] == [paper.ROBOT["radius"]] * 5
    by_name = {f["properties"]["name"]: f for f in world["features"]}
    assert {f["type"] for f in world["features"]} == {"Feature"}
    assert set(by_name) == {"wall", "door", "wall2", "crate"}

    wall = by_name["wall"]
    assert wall["properties"]["kind"] == "wall"
    assert wall["geometry"]["type"] == "MultiLineString"
    half = paper.DOOR_WIDTH_M / 2
    x = paper.DOOR_X_M
    expected_wall = shapely.MultiLineString([[(x, -10.0), (x, -half)], [(x, half), (x, 10.0)]])
    assert _same(wall["geometry"], expected_wall)
    assert by_name["wall2"]["geometry"]["type"] == "MultiLineString"

    door = by_name["door"]
    assert door["properties"]["kind"] == "door"
    assert door["properties"]["width_m"] == paper.DOOR_WIDTH_M
    assert door["geometry"]["type"] == "LineString"
    assert _same(door["geometry"], shapely.LineString([(x, -half), (x, half)]))

    crate = by_name["crate"]
    assert crate["properties"]["kind"] == "obstacle"
    assert crate["geometry"]["type"] == "Polygon"
    ring = crate["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1]  # closed, as GeoJSON wants
    assert _same(crate["geometry"], shapely.box(9.0, 7.5, 11.0, 8.5))

    plan = world["plan"]
    assert [p["fired_at_s"] for p in plan] == res.switch_times
    assert res.switch_times[0] is not None and res.switch_times[1] is not None
    assert plan[2]["fired_at_s"] is None
    assert plan[0]["trigger"]["kind"] == "near" and plan[0]["trigger"]["feature"] == "door"
    assert plan[1]["trigger"]["robots"] == [4, 5]
    assert plan[0]["formation"] == {"half_angle_deg": paper.NARROW_HALF_ANGLE_DEG}
    assert plan[0]["transition"] == paper.DOOR_TRANSITION_S
