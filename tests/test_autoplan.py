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
