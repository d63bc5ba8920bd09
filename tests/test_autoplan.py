"""Automatic planning (formationlab.autoplan): routes and switches from a goal and the map.

- on the paper's door crossing and obstacle avoidance, given as goal + ``plan: auto``, the
  planned runs do no worse than the catalogue's hand-made plans for every law: clearance to the
  world, time in a deformed shape, time to reach the goal;
- on a fixed set of random worlds, every law reaches the goal with no contact with the world
  or between robots, or the planner says "no plan" before anything runs;
- a door too narrow for one robot plus the margins: ``run`` and ``plan`` exit 2 with one line
  naming the door and the widths, and write no output folder;
- the plan is part of the scenario: ``resolved()`` replays it, changing the world plans again,
  ``world.json`` carries the planner's report.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import formationlab as fl
from formationlab import paper
from formationlab.autoplan import (
    PlanReport,
    arrival_time,
    deformed_time,
    plan_scenario,
    random_world,
    review,
)
from formationlab.cli import app

LAWS = ("coupled", "passivity", "saturated")
#: The fixed set of random worlds the tests run (the study, scripts/planning_study.py, runs 1000).
WORLDS = tuple(range(10))


def as_goal(hand: dict, goal: list[float]) -> dict:
    """A catalogue scenario with its path and plan replaced by a goal and ``plan: auto``."""
    data = {k: v for k, v in hand.items() if k != "integration"}
    data["motion"] = {"kind": "goal", "start": [0.0, 0.0, 0.0], "goal": goal,
                      "cruise_speed": hand["motion"]["cruise_speed"],
                      "max_accel": hand["motion"]["max_accel"]}  # fmt: skip
    data["plan"] = "auto"
    data["name"] = hand["name"] + "-auto"
    return data


PAPER = {
    "door-crossing": (paper.door_crossing, [40.0, 0.0]),
    "obstacle-avoidance": (paper.obstacle_avoidance, [80.0, 0.0]),
}


@pytest.fixture(scope="module")
def planned_paper():
    """Each paper scenario planned once (the plan does not depend on the law)."""
    return {
        name: fl.parse_scenario(as_goal(build(), goal)) for name, (build, goal) in PAPER.items()
    }


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", sorted(PAPER))
def test_planner_does_no_worse_than_the_hand_made_plan(name, law, planned_paper):
    build, goal = PAPER[name]
    hand = fl.parse_scenario(build(law))
    auto = planned_paper[name].with_overrides({"law.name": law})
    assert auto.motion.kind == "path" and auto.motion.goal == tuple(goal)
    res_hand, res_auto = fl.simulate_batch([hand, auto])
    m_hand, m_auto = res_hand.metrics()["team"], res_auto.metrics()["team"]
    assert m_auto["collisions"] == 0 and m_auto["world_collisions"] == 0
    assert m_auto["min_clearance_m"] >= m_hand["min_clearance_m"]
    assert deformed_time(res_auto) <= deformed_time(res_hand)
    t_hand, t_auto = arrival_time(res_hand), arrival_time(res_auto)
    assert t_hand is not None and t_auto is not None
    assert t_auto <= t_hand
    np.testing.assert_allclose(res_auto.frame[-1, :2], goal, atol=1e-9)


def test_the_planner_explains_the_paper_scenarios(planned_paper):
    door = planned_paper["door-crossing"].motion.autoplan
    choice = [d for d in door["decisions"] if d["feature"] == "door" and "wedge" in d["decision"]]
    assert choice and "keeps the 0.3 m margin" in choice[0]["reason"]
    kinds = [sw["trigger"]["kind"] for sw in door["switches"]]
    assert kinds == ["near", "past"]
    assert door["expected"]["min_clearance_m"] >= 0.3
    obstacle = planned_paper["obstacle-avoidance"].motion.autoplan
    assert [d["decision"] for d in obstacle["decisions"]] == ["around as a team"]
    assert obstacle["switches"] == [] and obstacle["expected"]["deformed_s"] == 0.0


@pytest.fixture(scope="module")
def planned_worlds():
    """The fixed random worlds: a planned scenario, or the planner's ConfigError."""
    out = {}
    for seed in WORLDS:
        try:
            out[seed] = fl.parse_scenario(random_world(seed))
        except fl.ConfigError as exc:
            out[seed] = exc
    return out


@pytest.mark.parametrize("law", LAWS)
def test_random_worlds_reach_the_goal_without_contact_or_say_no_plan(law, planned_worlds):
    planned = {s: sc for s, sc in planned_worlds.items() if not isinstance(sc, Exception)}
    for seed, err in planned_worlds.items():
        if isinstance(err, Exception):  # an honest "no plan", before anything ran
            assert "no plan" in str(err), (seed, str(err))
    assert len(planned) >= 0.9 * len(WORLDS)
    scenarios = [sc.with_overrides({"law.name": law}) for sc in planned.values()]
    for seed, sc, res in zip(planned, scenarios, fl.simulate_batch(scenarios), strict=True):
        m = res.metrics()["team"]
        assert not m["diverged"], seed
        assert m["collisions"] == 0 and m["world_collisions"] == 0, seed
        assert m["min_clearance_m"] > 0.0, seed
        np.testing.assert_allclose(res.frame[-1, :2], sc.motion.goal, atol=1e-9)
        assert arrival_time(res) is not None, seed
        # the planner's own promise: the reference keeps the margin
        assert sc.motion.autoplan["expected"]["min_clearance_m"] >= 0.3 - 1e-3


def test_random_world_is_seeded_and_within_its_ranges():
    assert random_world(5) == random_world(5)
    assert random_world(5) != random_world(6)
    for seed in range(40):
        world = random_world(seed)["world"]
        across = [w for w in world["walls"] if w.get("doors")]
        assert 1 <= len(across) <= 4
        assert all(len(w["doors"]) == 1 and 1.2 <= w["doors"][0]["width"] <= 4.0 for w in across)
        assert 0 <= len(world["obstacles"]) <= 3
        fl.scenario.World.model_validate(world)  # a valid world


CORRIDOR = """\
name: narrow-door
robots: {count: 5}
formation: {shape: wedge, spacing: 2.0}
motion: {kind: goal, start: [0, 0, 0], goal: [40, 0]}
world:
  walls:
  - {name: side_right, start: [-10, -6], end: [50, -6]}
  - {name: side_left, start: [-10, 6], end: [50, 6]}
  - {name: back, start: [-10, -6], end: [-10, 6]}
  - {name: front, start: [50, -6], end: [50, 6]}
  - name: wall
    start: [20, -6]
    end: [20, 6]
    doors: [{name: slot, at: 6.0, width: WIDTH}]
plan: auto
"""


def test_a_door_too_narrow_for_one_robot_is_no_plan_naming_the_door():
    data = yaml.safe_load(CORRIDOR.replace("WIDTH", "1.1"))
    with pytest.raises(fl.ConfigError) as err:
        fl.parse_scenario(data)
    assert err.value.field == "world.walls[5].doors[1].width"
    assert err.value.value == 1.1
    text = str(err.value)
    assert "'slot'" in text and "1.2 m" in text and "no plan" in text and "\n" not in text


@pytest.mark.parametrize("command", ["run", "plan"])
def test_cli_exits_2_on_an_infeasible_door_with_one_line_and_no_output(command, tmp_path):
    path = tmp_path / "narrow.yaml"
    path.write_text(CORRIDOR.replace("WIDTH", "1.0"), encoding="utf-8")
    out = tmp_path / "out"
    args = [command, str(path)] + (["--out", str(out), "--no-plots"] if command == "run" else [])
    res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "world.walls[5].doors[1].width: got 1.0, expected a door at least 1.2 m" in lines[0]
    assert "door 'slot'" in lines[0] and "no plan" in lines[0]
    assert "Traceback" not in res.output
    assert not out.exists()


def test_cli_plan_prints_and_writes_json(tmp_path):
    path = tmp_path / "door.yaml"
    path.write_text(CORRIDOR.replace("WIDTH", "3.0"), encoding="utf-8")
    res = CliRunner().invoke(app, ["plan", str(path), "--json"], catch_exceptions=False)
    assert res.exit_code == 0
    report = json.loads(res.output)
    assert report["scenario"] == "narrow-door"
    assert [sw["trigger"]["feature"] for sw in report["switches"]] == ["slot", "slot"]
    assert report["expected"]["min_clearance_m"] >= 0.3
    png = tmp_path / "plan.png"
    res = CliRunner().invoke(app, ["plan", str(path), "--plot", str(png)], catch_exceptions=False)
    assert res.exit_code == 0 and "expected clearances" in res.output and png.stat().st_size > 0
    res = CliRunner().invoke(app, ["plan", "door-crossing"], catch_exceptions=False)
    assert res.exit_code == 0 and "hand-made plan" in res.output


def test_the_plan_is_replayable_and_replanned_when_the_world_changes():
    sc = fl.parse_scenario(yaml.safe_load(CORRIDOR.replace("WIDTH", "3.0")))
    resolved = sc.resolved()
    assert resolved["motion"]["kind"] == "path" and isinstance(resolved["plan"], list)
    again = fl.parse_scenario(resolved)
    assert again.resolved() == resolved  # concrete: the same plan, not planned again
    # a gain changes nothing the plan was made from
    assert sc.with_overrides({"law.kg": 2.0}).plan == sc.plan
    # a narrower door: planned again, narrower (or the same) formation, still the margin
    narrower = sc.with_overrides({"world.walls.5.doors.1.width": 2.0})
    assert narrower.motion.autoplan["inputs"] != sc.motion.autoplan["inputs"]
    assert narrower.motion.autoplan["expected"]["min_clearance_m"] >= 0.3
    with pytest.raises(fl.ConfigError, match="no plan"):
        sc.with_overrides({"world.walls.5.doors.1.width": 1.0})


def test_run_writes_the_report_into_world_json(tmp_path):
    sc = fl.parse_scenario(yaml.safe_load(CORRIDOR.replace("WIDTH", "3.0")))
    res = fl.simulate(sc)
    res.write_files(tmp_path)
    world = json.loads((tmp_path / "world.json").read_text(encoding="utf-8"))
    assert world["type"] == "FeatureCollection" and "plan" in world  # the keys tools read
    planned = world["autoplan"]["switches"]
    assert len(planned) == len(world["plan"]) == 2
    for made, ran in zip(planned, world["plan"], strict=True):
        assert ran["formation"] == made["formation"] and ran["transition"] == made["transition"]
        assert ran["trigger"]["feature"] == made["trigger"]["feature"] == "slot"
        assert ran["fired_at_s"] is not None
    assert {"route", "decisions", "expected"} <= set(world["autoplan"])


def test_options_are_validated_with_their_field_path():
    data = yaml.safe_load(CORRIDOR.replace("WIDTH", "3.0"))
    data["plan"] = {"auto": {"margin": -1.0}}
    with pytest.raises(fl.ConfigError) as err:
        fl.parse_scenario(data)
    assert err.value.field == "plan.auto.margin"
    data["plan"] = {"auto": {"shapes": ["wegde"]}}
    with pytest.raises(fl.ConfigError, match="did you mean 'wedge'"):
        fl.parse_scenario(data)
    data["plan"] = "auto"
    data["motion"] = {"kind": "goal"}
    with pytest.raises(fl.ConfigError, match=r"motion\.goal"):
        fl.parse_scenario(data)


def test_report_round_trip_and_plot():
    rep = plan_scenario(random_world(3))
    again = PlanReport.from_dict(rep.to_dict(), world=rep.world)
    assert again.route == rep.route and again.switches == rep.switches
    ax = again.plot()
    assert ax.get_title().startswith("auto plan")
    hand = review(fl.get_scenario("obstacle-avoidance"))
    assert hand.expected["fired_at_s"] == pytest.approx([37.62, 89.76], abs=0.1)


# --------------------------------------------------------------------------------------------
# two lanes round an obstacle
# --------------------------------------------------------------------------------------------


def pillar(centre: str, half_width: float = 5.0, **auto) -> dict:
    """The catalogue's pillar corridor with another centre rule, corridor width or options."""
    data = fl.catalogue.scenario_data("pillar-corridor")
    data["formation"] = {**data["formation"], "centre": centre}
    for wall in data["world"]["walls"]:
        for end in ("start", "end"):
            x, y = wall[end]
            wall[end] = [x, math.copysign(half_width, y)]
    if auto:
        data["plan"] = {"auto": auto}
    return data


def lanes_of(sc) -> tuple[np.ndarray, np.ndarray]:
    """The lane shape's slots and the pillar's lateral extent in the frame where the team
    passes it (the route is straight there)."""
    split = [sw for sw in sc.plan if sw.formation.get("shape") == "custom"]
    assert len(split) == 1
    slots = np.asarray(split[0].formation["offsets"])
    return slots, np.array([-0.75, 0.75])


@pytest.fixture(scope="module")
def split_runs():
    """The pillar corridor (centroid and leader rule) planned with and without lanes, run by
    every law."""
    plans = {
        (centre, split): fl.parse_scenario(pillar(centre, split=split))
        for centre in ("centroid", "leader")
        for split in (True, False)
    }
    keys = [(key, law) for key in plans for law in LAWS]
    batch = [plans[key].with_overrides({"law.name": law}) for key, law in keys]
    return plans, dict(zip(keys, fl.simulate_batch(batch), strict=True))


@pytest.mark.parametrize("centre", ["centroid", "leader"])
def test_the_team_splits_into_two_lanes_round_a_pillar_it_cannot_go_around(centre, split_runs):
    plans, runs = split_runs
    sc = plans[(centre, True)]
    decisions = [d["decision"] for d in sc.motion.autoplan["decisions"]]
    assert decisions == ["split lanes", "two lanes round 'pillar'"]
    assert (
        "no route is clear for the full formation" in sc.motion.autoplan["decisions"][0]["reason"]
    )
    slots, (low, high) = lanes_of(sc)
    y = slots[:, 1]
    # with the path's lateral place of the pillar: every robot outside it by radius + margin
    route = np.array([sc.motion.start[:2], *sc.motion.autoplan["route"]])
    offset = 0.0 if centre == "centroid" else float(np.interp(25.0, route[:, 0], route[:, 1]))
    side = y + offset
    reach = 0.3 + 0.3
    assert ((side >= high + reach - 1e-6) | (side <= low - reach + 1e-6)).all()
    assert (side > 0).any() and (side < 0).any()  # both lanes are used
    if centre == "leader":
        assert slots[0].tolist() == [0.0, 0.0]  # the reference point stays on the leader
    else:
        np.testing.assert_allclose(slots.mean(axis=0), 0.0, atol=1e-12)
    squeezed = plans[(centre, False)]
    assert "split lanes" not in [d["decision"] for d in squeezed.motion.autoplan["decisions"]]
    for law in LAWS:
        res, other = runs[((centre, True), law)], runs[((centre, False), law)]
        m = res.metrics()["team"]
        assert m["collisions"] == 0 and m["world_collisions"] == 0 and not m["diverged"]
        assert m["min_clearance_m"] > 0.3, law
        assert arrival_time(res) is not None and arrival_time(res) <= arrival_time(other) + 1.0
        # splitting deforms the team for a shorter time than squeezing into a column
        assert deformed_time(res) < 0.75 * deformed_time(other), law


def test_a_team_that_fits_goes_around_unless_told_detours_cost_more():
    wide = fl.parse_scenario(pillar("centroid", half_width=12.0))
    assert [d["decision"] for d in wide.motion.autoplan["decisions"]] == ["around as a team"]
    assert list(wide.plan) == []
    eager = fl.parse_scenario(pillar("centroid", half_width=12.0, detour=0.0))
    decisions = eager.motion.autoplan["decisions"]
    assert decisions[0]["decision"] == "split lanes"
    assert "longer" in decisions[0]["reason"]
    assert eager.motion.autoplan["expected"]["min_clearance_m"] >= 0.3
    never = fl.parse_scenario(pillar("centroid", split=False, detour=0.0))
    assert never.motion.autoplan["decisions"][0]["decision"] == "squeeze"
