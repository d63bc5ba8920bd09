"""The paper's scenarios (formationlab.paper): door crossing, obstacle avoidance, behaviours.

Measured, not assumed: every property is checked on simulated runs of all three laws at
their default gains. Also the bad-input contract of scenarios (clear errors naming the field
and the value), using the paper's scenarios as the base.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import shapely

import formationlab as fl
from formationlab import paper
from formationlab.catalogue import scenario_data
from formationlab.errors import ConfigError, UnknownNameError
from formationlab.scenario import ScenarioError

LAWS = paper.LAWS
DOOR_GAP = shapely.LineString(
    [(paper.DOOR_X_M, -paper.DOOR_WIDTH_M / 2), (paper.DOOR_X_M, paper.DOOR_WIDTH_M / 2)]
)
HALF = paper.OBSTACLE_SIZE_M / 2
OX, OY = paper.OBSTACLE_CENTRE
OBSTACLE = shapely.box(OX - HALF, OY - HALF, OX + HALF, OY + HALF)
RADIUS = paper.ROBOT["radius"]


@pytest.fixture(scope="module")
def planned():
    """The door crossing and the obstacle avoidance with each law (one batch, 6 teams)."""
    scenarios = [paper.door_crossing(law) for law in LAWS]
    scenarios += [paper.obstacle_avoidance(law) for law in LAWS]
    results = fl.simulate_batch(scenarios)
    return {sc["name"]: (sc, res) for sc, res in zip(scenarios, results, strict=True)}


def _cases():
    for kind in ("door-crossing", "obstacle-avoidance"):
        for law in LAWS:
            yield kind if law == "coupled" else f"{kind}-{law}"


@pytest.mark.parametrize("name", list(_cases()))
def test_planned_behaviour_is_safe_and_restores_the_formation(planned, name):
    _, res = planned[name]
    team = res.metrics()["team"]
    assert not team["diverged"]
    assert team["min_clearance_m"] > 0.1  # a real clearance to the door posts / obstacle
    assert team["min_separation_m"] > 0.1
    assert team["collisions"] == 0
    assert team["world_collisions"] == 0
    assert all(t is not None for t in res.switch_times), res.switch_times
    # every robot ends past the feature along the travel (+x), disc included
    far_x = paper.DOOR_X_M if name.startswith("door") else OX + HALF
    assert np.all(res.column("x")[-1] > far_x + RADIUS)
    # the original formation restored
    assert team["final_error_m"] < 0.1
    final_offsets = res.log[-1, :, 13:15] - res.log[-1, 0, 13:15]
    start_offsets = res.log[0, :, 13:15] - res.log[0, 0, 13:15]
    np.testing.assert_allclose(final_offsets, start_offsets, atol=1e-9)


def _distance_to(feature: shapely.Geometry, xy: np.ndarray) -> float:
    return float(shapely.distance(feature.boundary if feature.area else feature, shapely.Point(xy)))


@pytest.mark.parametrize("name", list(_cases()))
def test_switches_fire_at_the_paper_distances(planned, name):
    sc, res = planned[name]
    dt_c = sc.get("integration", {}).get("control_period", 0.01)
    door = name.startswith("door")
    feature = DOOR_GAP if door else OBSTACLE
    far_x = paper.DOOR_X_M if door else OX + HALF
    distances = (
        (paper.DOOR_APPROACH_M, paper.DOOR_DEPART_M)
        if door
        else (paper.OBSTACLE_APPROACH_M, paper.OBSTACLE_DEPART_M)
    )
    for switch, fired, distance in zip(sc["plan"], res.switch_times, distances, strict=True):
        trig = switch["trigger"]
        row = int(np.flatnonzero(np.isclose(res.t, fired, atol=1e-9))[0])
        robots = [r - 1 for r in trig["robots"]]
        xy, before = res.log[row, robots, :2], res.log[row - 1, robots, :2]
        travel = float(np.max(np.hypot(*(xy - before).T)))
        assert 0 < travel < 2 * paper.CRUISE_SPEED * dt_c  # one tick's travel, moving
        if trig["kind"] == "near":
            now = [_distance_to(feature, p) for p in xy]
            then = [_distance_to(feature, p) for p in before]
            assert max(now) <= distance < max(then)
            assert distance - max(now) <= travel
        else:
            now, then = xy[:, 0] - far_x, before[:, 0] - far_x
            assert min(now) >= distance > min(then)
            assert min(now) - distance <= travel


def test_door_design_keeps_discs_off_the_posts_and_apart():
    d, alpha = paper.SPACING_M, math.radians(paper.NARROW_HALF_ANGLE_DEG)
    half_extent = 2 * d * math.sin(alpha)  # robots 4, 5: rank 2 on each arm
    assert paper.DOOR_WIDTH_M / 2 - half_extent - RADIUS >= 0.1
    assert 2 * d * math.sin(alpha) - 2 * RADIUS >= 0.1  # robots 2 and 3
    # the full wedge would not fit
    assert 2 * 2 * d * math.sin(math.radians(45.0)) + 2 * RADIUS > paper.DOOR_WIDTH_M


def test_without_the_plan_the_team_hits_the_world():
    scenarios = []
    for sc in (paper.door_crossing(duration=60.0), paper.obstacle_avoidance(duration=90.0)):
        sc.pop("plan")
        scenarios.append(sc)
    for res in fl.simulate_batch(scenarios):
        assert res.metrics()["team"]["world_collisions"] > 0


@pytest.mark.parametrize("law", LAWS)
def test_every_behaviour_of_every_formation_converges(law):
    scenarios = [paper.behaviour(s, b, law) for s in paper.FORMATIONS for b in paper.BEHAVIOURS]
    batch = fl.simulate_batch(scenarios)
    assert not batch.any_diverged
    for sc, row in zip(scenarios, batch.metrics_table(), strict=True):
        assert not row["diverged"], sc["name"]
        assert row["final_error_m"] < 0.01, sc["name"]
        assert row["collisions"] == 0, sc["name"]


# ------------------------------------------------------------------------------- builders


def test_builders_put_gains_and_law_into_the_law_section():
    assert paper.door_crossing("saturated", k=2.0, kf=0.2)["law"] == {
        "name": "saturated",
        "k": 2.0,
        "kf": 0.2,
    }
    assert paper.obstacle_avoidance("passivity")["name"] == "obstacle-avoidance-passivity"
    assert paper.behaviour("wedge", "turn_left", "saturated")["name"] == "wedge-turn-left-saturated"
    sc = fl.parse_scenario(paper.obstacle_avoidance("coupled", kg=2.0, dg=3.0))
    assert sc.law.gains()["kg"] == 2.0 and sc.law.gains()["dg"] == 3.0
    with pytest.raises(UnknownNameError, match="did you mean 'coupled'"):
        paper.door_crossing("couple")
    with pytest.raises(UnknownNameError, match="did you mean 'turn_left'"):
        paper.behaviour("line", "turn-left")


def test_builders_are_plain_data_and_deterministic():
    a, b = paper.catalogue_entries(), paper.catalogue_entries()
    assert a == b
    assert a["door-crossing"] is not b["door-crossing"]
    for sc in a.values():
        assert sc["description"] and "\n" not in sc["description"]


def test_behaviour_line_forward_is_the_shipped_line_forward():
    built = fl.parse_scenario(paper.behaviour("line", "forward")).resolved()
    shipped = fl.get_scenario("line-forward").resolved()
    for key in ("name", "description"):
        built.pop(key), shipped.pop(key)
    assert built == shipped


@pytest.mark.parametrize("name", list(_cases()))
def test_runs_start_from_the_paper_spacing(planned, name):
    _, res = planned[name]
    slots = res.log[0, :, 13:15]  # the desired hand points at t = 0
    gaps = np.hypot(*(slots[1:3] - slots[0]).T)  # robots 2 and 3 flank the leader
    np.testing.assert_allclose(gaps, paper.SPACING_M, rtol=1e-9)


def test_ring_delay_bound_puts_a_mode_on_the_imaginary_axis():
    tau, omega, k = paper.ring_delay_bound(5)
    assert k == 2 and tau == pytest.approx(0.35665, abs=1e-5)
    lam = 2 - 2 * math.cos(2 * math.pi * k / 5)
    root = paper.delayed_mode_root(1 + 0.5 * lam, 2 + 0.5 * lam, tau)
    assert abs(root.real) < 1e-9 and root.imag == pytest.approx(omega, rel=1e-9)


# ------------------------------------------------------------------------------- bad input


def _door(**changes):
    sc = paper.door_crossing(duration=5.0)
    for path, value in changes.items():
        node = sc
        keys = path.split(".")
        for key in keys[:-1]:
            node = node[int(key)] if isinstance(node, list) else node[key]
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return sc


def _error_of(data, *, simulate=False) -> str:
    with pytest.raises(ConfigError) as info:
        if simulate:
            fl.simulate(data)
        else:
            fl.parse_scenario(data)
    return str(info.value)


@pytest.mark.parametrize(
    ("changes", "needles"),
    [
        ({"formation.shape": "wegde"}, ["formation.shape", "'wegde'", "did you mean 'wedge'"]),
        (
            {"plan.0.formation": {"shape": "colum"}},
            ["plan[1].formation.shape", "'colum'", "did you mean 'column'"],
        ),
        (
            {"formation.shape": "diamond", "robots.count": 3, "plan": []},
            ["robots", "got 3", "diamond"],
        ),
        ({"formation.spacing": 0.0}, ["formation.spacing", "got 0.0", "> 0"]),
        ({"formation.spacing": -2.0}, ["formation.spacing", "got -2.0"]),
        ({"plan.1.formation": {"spacing": 0.0}}, ["plan[2].formation.spacing", "got 0.0"]),
        ({"formation.half_angle_deg": 0.0}, ["formation.half_angle_deg", "got 0.0", "90"]),
        ({"formation.half_angle_deg": 90.0}, ["formation.half_angle_deg", "got 90.0"]),
        ({"formation.half_angle_deg": -10.0}, ["formation.half_angle_deg", "got -10.0"]),
        (
            {"plan.0.formation": {"half_angle_deg": 95.0}},
            ["plan[1].formation.half_angle_deg", "got 95.0", "between 0 and 90"],
        ),
        (
            {"plan.1.formation": {"half_angle_deg": 0.0}},
            ["plan[2].formation.half_angle_deg", "got 0.0"],
        ),
        (
            {"world.walls.0.doors.0.width": 2.5},
            ["world.walls[1].doors[1].width", "got 2.5", "narrowest planned formation"],
        ),
        (
            {"plan.1.trigger.robots": [4, 6]},
            ["plan[2].trigger.robots", "got 6", "from 1 to 5"],
        ),
        (
            {"plan.0.trigger.feature": "dor"},
            ["plan[1].trigger.feature", "'dor'", "did you mean 'door'"],
        ),
    ],
)
def test_bad_input_is_a_clear_scenario_error(changes, needles):
    data = _door(**changes)
    with pytest.raises(ScenarioError) as info:
        fl.parse_scenario(data)
    message = str(info.value)
    for needle in needles:
        assert needle in message, message


def test_a_door_just_wider_than_the_narrow_wedge_with_discs_is_accepted():
    narrowest = 4 * paper.SPACING_M * math.sin(math.radians(paper.NARROW_HALF_ANGLE_DEG))
    fl.parse_scenario(_door(**{"world.walls.0.doors.0.width": narrowest + 2 * RADIUS + 1e-6}))
    message = _error_of(_door(**{"world.walls.0.doors.0.width": narrowest + 2 * RADIUS}))
    assert "world.walls[1].doors[1].width" in message


def test_an_obstacle_on_the_start_positions_is_an_error_at_validation():
    data = _door()
    data["world"]["obstacles"] = [{"name": "crate", "center": [-2.0, 1.5], "size": [1.0, 1.0]}]
    # a scenario is valid when it compiles: the start positions are checked before any run
    for message in (_error_of(data), _error_of(data, simulate=True)):
        assert message.startswith("world: got 'robot 2 starting at")
        assert "clear of every robot's starting disc" in message


def test_a_zero_length_path_is_an_error_naming_the_primitive():
    data = _door(**{"motion.path": [{"kind": "forward", "distance": 0}]})
    message = _error_of(data, simulate=True)  # validation or, at the latest, simulate
    assert "motion.path[1].distance" in message and "got 0" in message
    assert "zero-length" in message


def test_bad_input_does_not_mutate_the_builders_output():
    sc = paper.door_crossing()
    before = copy.deepcopy(sc)
    fl.parse_scenario(sc)
    assert sc == before
    assert scenario_data("door-crossing") == paper.door_crossing()


def test_an_unknown_key_in_a_plan_formation_says_did_you_mean():
    message = _error_of(_door(**{"plan.0.formation": {"shap": "column"}}))
    assert "plan[1].formation.shap" in message
    assert "did you mean 'shape'" in message


def test_a_plan_formation_spacing_error_reads_like_the_top_level_one():
    top = _error_of(_door(**{"formation.spacing": 0.0}))
    planned = _error_of(_door(**{"plan.1.formation": {"spacing": 0.0}}))
    assert top.split("expected ", 1)[1] == planned.split("expected ", 1)[1]
