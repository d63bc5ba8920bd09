"""Robot failures and joins: detection by silence, gossip, healed topology, re-forming."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formationlab as fl
from formationlab.engine import run_engine
from formationlab.errors import ConfigError
from formationlab.failures import failure_report, view_neighbours
from formationlab.metrics import formation_error
from formationlab.simulation import engine_inputs, prepare

PERIOD = 0.01
TIMEOUT_TICKS = 50  # recovery.timeout 0.5 s at a 10 ms control period
#: what the issue asks and docs/failures.md states: re-formed within this long after a failure
REFORM_WITHIN_S = 9.0
#: when robots behind the stopped one must first drive round it (a column, the door's wedge)
PASS_REFORM_WITHIN_S = 13.0


def _scenario(name: str = "wedge-forward", events=(), law: str | None = None, **sections):
    data = fl.get_scenario(name).resolved()
    data["law"].pop("P", None)
    if law is not None:
        data["law"] = {"name": law}
    data["events"] = list(events)
    data.update(sections)
    return fl.parse_scenario(data)


def _check_recovered(res, band: float = 0.05, within: float = REFORM_WITHIN_S) -> list[dict]:
    m = res.metrics()
    assert not res.diverged
    assert m["team"]["collisions"] == 0 and m["team"]["min_separation_m"] > 0.0
    assert m["team"]["final_error_m"] < band
    for row in m["failures"]:
        assert row["time_to_reform_s"] is not None and row["time_to_reform_s"] <= within
        assert row["min_separation_m"] > 0.0
    return m["failures"]


# --------------------------------------------------------------------------- the protocol


def test_the_neighbours_of_a_failed_robot_declare_it_after_the_timeout_and_the_rest_hear():
    sc = _scenario(events=[{"at": 20.0, "robot": 1, "fails": "stop"}])
    plan = sc.compile().failures
    fail = 2000
    # robots 2 and 5 are robot 1's ring neighbours: last heard at tick 1999, silent for 50
    assert plan.declared[1, 0] == plan.declared[4, 0] == fail - 1 + TIMEOUT_TICKS
    # robots 3 and 4 have no link to robot 1: they never declare it, they are told
    assert plan.declared[2, 0] == plan.declared[3, 0] == -1
    learned = plan.learned(0)
    assert learned[1] == learned[4] == fail - 1 + TIMEOUT_TICKS
    assert learned[2] == learned[3] == fail + TIMEOUT_TICKS  # one hop, one tick later
    assert learned[0] is None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_robot_without_a_link_to_the_failed_one_learns_only_through_its_neighbours(seed):
    """With loss and latency: robot i learns no earlier than one tick after some neighbour of
    its (in the view it held) knew, and only the failed robot's neighbours ever declare it."""
    sc = _scenario(events=[{"at": 20.0, "robot": 3, "fails": "stop"}], seed=seed,
                   comms={"loss": 0.4, "latency_neighbour": 0.03})  # fmt: skip
    plan = sc.compile().failures
    learned = plan.learned(2)
    ring = {0: (4, 1), 1: (0, 2), 3: (2, 4), 4: (3, 0)}  # 0-based ring neighbours
    for i, (a, b) in ring.items():
        assert learned[i] is not None
        if i in (1, 3):  # robot 3's neighbours: they may declare it themselves
            continue
        assert plan.declared[i, 2] == -1
        told = [learned[j] for j in (a, b) if learned[j] is not None]
        latency_ticks = 3
        assert learned[i] >= min(told) + 1 + latency_ticks
    # no false alarm about anyone else in this run
    others = np.delete(plan.declared, 2, axis=1)
    assert (others == -1).all()


def test_the_ring_closes_over_the_gap():
    members = np.array([True, True, False, True, True])
    out = np.empty(5, dtype=np.int64)
    none = np.zeros(6, dtype=np.int64)
    lists = [sorted(out[: view_neighbours(0, i, members, none, none, out)])
             for i in range(5) if members[i]]  # fmt: skip
    assert lists == [[1, 4], [0, 3], [1, 4], [0, 3]]
    chain = [sorted(out[: view_neighbours(1, i, members, none, none, out)])
             for i in range(5) if members[i]]  # fmt: skip
    assert chain == [[1], [0, 3], [1, 4], [3]]
    plan = _scenario(events=[{"at": 5.0, "robot": 3, "fails": "stop"}]).compile().failures
    healed = plan.view_ptr[1], plan.view_idx[1]
    neighbours_of_2 = healed[1][healed[0][1] : healed[0][2]].tolist()
    assert sorted(neighbours_of_2) == [0, 3]


def test_the_new_slots_move_the_team_least():
    sc = _scenario(events=[{"at": 5.0, "robot": 2, "fails": "stop"}])
    c = sc.compile()
    plan = c.failures
    old = c.shapes[0]
    ids = [0, 2, 3, 4]
    new = plan.shapes[1 * plan.shapes.shape[0] // 2][ids]  # view 1, stage 0
    chosen = ((old[ids] - new) ** 2).sum()
    shape = fl.formations.shape_offsets("wedge", 4, 2.0, half_angle_deg=45.0)
    best = min(
        ((old[ids] - (shape[list(p)] - shape.mean(0) + old[ids].mean(0))) ** 2).sum()
        for p in itertools.permutations(range(4))
    )
    assert chosen == pytest.approx(best, abs=1e-12)


# --------------------------------------------------------------------------- the engine


@pytest.mark.parametrize(
    "topology", ["ring", "chain", "complete", [[3, 2], [1], [5, 1], [3], [4, 1]]]
)
def test_a_run_where_nobody_fails_in_time_equals_the_plain_run_bit_for_bit(topology):
    """With noise, 30 % loss and latency: every topology edge keeps its loss draws."""
    noisy = {"noise": {"position": 0.01}, "comms": {"loss": 0.3, "latency_neighbour": 0.02},
             "topology": topology}  # fmt: skip
    plain = fl.simulate(_scenario(**noisy))
    late = fl.simulate(_scenario(events=[{"at": 999.0, "robot": 2, "fails": "stop"}], **noisy))
    assert np.array_equal(plain.log, late.log)


def test_until_the_failure_the_run_is_the_plain_run():
    plain = fl.simulate(_scenario(comms={"loss": 0.2}))
    failed = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 4, "fails": "stop"}],
                                   comms={"loss": 0.2}))  # fmt: skip
    assert np.array_equal(plain.log[:2000], failed.log[:2000])
    assert not np.array_equal(plain.log[2001:2100], failed.log[2001:2100])


def test_a_stopped_robot_stays_put_a_vanished_one_leaves_and_a_joiner_is_absent_before():
    stop = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 2, "fails": "stop"}]))
    after = stop.log[2000:, 1]
    assert np.ptp(after[:, 0]) == 0.0 and np.ptp(after[:, 1]) == 0.0  # x, y fixed
    assert (after[:, 3] == 0).all() and np.isnan(after[:, 13]).all()  # v = 0, no slot
    gone = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 2, "fails": "vanish"}]))
    body_hand_slot = [0, 1, 2, 3, 4, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18]
    assert np.isnan(gone.log[2000:, 1, body_hand_slot]).all()
    assert (gone.log[2000:, 1, 5:9] == 0).all()  # no input: out of the formation, not diverged
    assert np.isfinite(gone.log[:2000, 1]).all()
    robots = fl.get_scenario("wedge-forward").resolved()["robots"]
    join = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 6, "joins": [8.0, -4.0]}],
                                 robots=[*robots, robots[-1]]))  # fmt: skip
    assert np.isnan(join.log[:2000, 5, body_hand_slot]).all()
    assert join.log[2000, 5, :2].tolist() == [8.0, -4.0]


def test_a_run_with_failures_in_chunks_equals_the_run_at_once():
    sc = _scenario(events=[{"at": 3.0, "robot": 2, "fails": "stop"}], comms={"loss": 0.2},
                   integration={"duration": 10.0})  # fmt: skip
    inp = engine_inputs([prepare(sc)])
    whole = run_engine(inp)
    first = run_engine(inp, ticks=317)
    rest = run_engine(inp, carry=first.carry)
    assert np.array_equal(np.concatenate([first.log, rest.log], axis=1), whole.log, equal_nan=True)


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    events = [{"at": 10.0, "robot": 3, "fails": "stop"}]
    a = fl.simulate(_scenario(events=events, comms={"loss": 0.3}, seed=4))
    b = fl.simulate(_scenario(events=events, comms={"loss": 0.3}, seed=4))
    c = fl.simulate(_scenario(events=events, comms={"loss": 0.3}, seed=5))
    assert np.array_equal(a.log, b.log, equal_nan=True)
    assert not np.array_equal(a.log, c.log, equal_nan=True)


def test_the_formation_error_leaves_out_robots_without_a_slot():
    res = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 2, "fails": "stop"}]))
    e = formation_error(res.log)
    assert np.isfinite(e).all()
    h, hd = res.log[2500, :, 9:11], res.log[2500, :, 13:15]
    working = [0, 2, 3, 4]
    assert e[2500] == pytest.approx(np.sqrt(np.mean(np.sum((h - hd)[working] ** 2, axis=1))))
    assert res.metrics()["team"]["final_error_m"] == pytest.approx(e[-1], rel=1e-12)


# --------------------------------------------------------------------------- recovering


@pytest.mark.parametrize("law", ["coupled", "passivity", "saturated"])
@pytest.mark.parametrize("robot", [1, 2, 3, 4, 5])
def test_a_wedge_closes_ranks_after_any_robot_fails(law, robot):
    res = fl.simulate(_scenario(events=[{"at": 20.0, "robot": robot, "fails": "stop"}], law=law))
    (row,) = _check_recovered(res)
    assert row["detection_time_s"] == pytest.approx(TIMEOUT_TICKS * PERIOD - PERIOD)
    assert row["known_by_all_s"] <= 20.0 + TIMEOUT_TICKS * PERIOD + 2 * PERIOD


def test_two_failures_in_a_row_and_a_column_that_must_pass_its_stopped_robot():
    res = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 2, "fails": "stop"},
                                        {"at": 30.0, "robot": 4, "fails": "stop"}]))  # fmt: skip
    rows = _check_recovered(res)
    assert [r["robot"] for r in rows] == [2, 4]
    # in a column the robots behind the stopped one drive round it
    column = fl.simulate(_scenario("column-forward",
                                   events=[{"at": 20.0, "robot": 3, "fails": "stop"}]))  # fmt: skip
    (row,) = _check_recovered(column, within=PASS_REFORM_WITHIN_S)
    assert row["extra_path_m"] > 0.0


@pytest.mark.parametrize("robot, how", [(2, "stop"), (1, "vanish"), (1, "stop")])
def test_a_failure_during_the_door_morph_still_crosses_the_door(robot, how):
    res = fl.simulate(_scenario("door-crossing",
                                events=[{"at": 31.0, "robot": robot, "fails": how}]))  # fmt: skip
    first = res.switch_times[0]
    assert first < 31.0 < first + 8.0  # the failure falls inside the first morph
    assert res.switch_times[1] is not None  # the rest of the plan still fires
    _check_recovered(res, within=PASS_REFORM_WITHIN_S)
    assert res.metrics()["team"]["world_collisions"] == 0


def test_a_robot_joins_and_takes_a_slot():
    robots = fl.get_scenario("wedge-forward").resolved()["robots"]
    res = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 6, "joins": [8.0, -4.0]}],
                                robots=[*robots, robots[-1]]))  # fmt: skip
    (row,) = _check_recovered(res)
    assert row["kind"] == "joins"
    plan = fl.parse_scenario(res.scenario).compile().failures
    assert sorted(plan.members(int(plan.view_id[0, -1]))) == [1, 2, 3, 4, 5, 6]
    assert np.isfinite(res.log[-1, 5, 13])  # it has a slot


def test_failure_report_counts_extra_path_against_a_run_without_the_failure():
    res = fl.simulate(_scenario(events=[{"at": 20.0, "robot": 2, "fails": "stop"}]))
    plain = fl.simulate(_scenario(events=[{"at": 999.0, "robot": 2, "fails": "stop"}]))
    (row,) = failure_report(res, reference=plain)
    steps = np.hypot(np.diff(res.log[:, :, 0], axis=0), np.diff(res.log[:, :, 1], axis=0))
    ref = np.hypot(np.diff(plain.log[:, :, 0], axis=0), np.diff(plain.log[:, :, 1], axis=0))
    working = [0, 2, 3, 4]
    assert row["extra_path_m"] == pytest.approx(
        float(steps[:, working].sum() - ref[:, working].sum())
    )
    assert res.metrics()["failures"][0]["extra_path_m"] == pytest.approx(row["extra_path_m"])


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "events, field",
    [
        ([{"at": 1.0, "robot": 9, "fails": "stop"}], "events[1].robot"),
        ([{"at": 1.0, "robot": 2, "fails": "stop"}, {"at": 2.0, "robot": 2, "fails": "stop"}],
         "events[2].robot"),
        ([{"at": 1.0, "robot": 2, "fails": "explode"}], "events[1].fails"),
        ([{"at": 1.0, "robot": 2, "fails": "stop", "set": {"law.kg": 2.0}}], "events[1]"),
        ([{"at": 1.0, "fails": "stop"}], "events[1]"),
        ([{"at": 1.0, "robot": 2, "fails": "stop"}, {"at": 2.0, "set": {"comms.loss": 0.1}}],
         "events[2].set"),
    ],
)  # fmt: skip
def test_bad_failure_events_name_the_field(events, field):
    with pytest.raises(ConfigError) as info:
        _scenario(events=events)
    assert field in str(info.value)


def test_the_cli_refuses_a_bad_failure_in_one_line_and_writes_nothing(tmp_path):
    data = fl.get_scenario("wedge-forward").resolved()
    data["events"] = [{"at": 1.0, "robot": 7, "fails": "stop"}]
    path = tmp_path / "bad.yaml"
    path.write_text(json.dumps(data))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "formationlab", "run", str(path), "--out",
                           str(out)], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2
    lines = [x for x in proc.stderr.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and "events[1].robot" in lines[0] and "7" in lines[0]
    assert not out.exists()


# --------------------------------------------------------------------------- the live session


def test_a_robot_knocked_out_in_a_session_reruns_bit_for_bit_from_the_saved_scenario(tmp_path):
    from formationlab.session import Session

    s = Session(_scenario(comms={"loss": 0.1}))
    s.advance(400)
    s.set("law.kf", 0.8)
    s.advance(600)
    before = s.logged().log.copy()
    change = s.fail(2)
    assert change.at == pytest.approx(10.0) and s.tick == 1000
    assert np.array_equal(s.logged().log, before)  # what ran is what it was
    s.advance(1500)
    with pytest.raises(ConfigError, match="events"):
        s.fail(2)  # a robot fails once
    s.advance(5000)
    assert s.finished
    data = s.scenario_data()
    assert [("fails" in e, e["at"]) for e in data["events"]] == [(False, 4.0), (True, 10.0)]
    rerun = fl.simulate(fl.parse_scenario(data))
    assert np.array_equal(rerun.log, s.logged().log, equal_nan=True)
    (row,) = s.result().metrics()["failures"]
    assert row["robot"] == 2 and row["time_to_reform_s"] <= REFORM_WITHIN_S
    s.reset()  # back to the scenario as loaded: the failure was a change, it goes too
    assert s.tick == 0 and s.scenario_data()["events"] == []


def test_too_few_robots_left_for_the_shape_keep_their_slots():
    sc = fl.parse_scenario({"robots": {"count": 2}, "integration": {"duration": 12.0},
                            "motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]},
                            "events": [{"at": 2.0, "robot": 2, "fails": "stop"}]})  # fmt: skip
    c = sc.compile()
    plan = c.failures
    assert np.array_equal(plan.shapes[1, 0], c.shapes[0][0])  # robot 1's slot as it was
    res = fl.simulate(sc)
    (row,) = _check_recovered(res)
    assert row["time_to_reform_s"] <= REFORM_WITHIN_S


# --------------------------------------------------------------------------- protocol properties


def _first_out(ticks, robots, masks, n, f):
    """First tick each robot's view left robot f out (None: never)."""
    out = [None] * n
    for k, i, m in zip(ticks.tolist(), robots.tolist(), masks.tolist(), strict=True):
        if k and out[i] is None and not (m >> f) & 1:
            out[i] = k
    return out


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(3, 12),
    kind=st.sampled_from([0, 1, 2]),
    data=st.data(),
    loss=st.sampled_from([0.0, 0.2, 0.5]),
    lat_ticks=st.integers(0, 3),
    timeout=st.integers(30, 40),  # 0.5 ** 30: no false alarm to spoil the last tick
    seed=st.integers(0, 2**32 - 1),
)
def test_the_protocol_news_travels_only_from_a_detecting_neighbour(
    n, kind, data, loss, lat_ticks, timeout, seed
):
    """Whatever fails when: only robots that failed are ever declared without loss, a robot
    that did not declare a failure itself learns it strictly after someone did (by at least
    one hop and the latency), and at the end every working robot's view is the working team."""
    from formationlab.failures import NEVER, membership

    failing = data.draw(st.sets(st.integers(0, n - 1), min_size=1, max_size=n - 2))
    fail_tick = {f: data.draw(st.integers(10, 200)) for f in failing}
    p = 10
    roster = np.zeros((n, 3), dtype=np.int64)
    roster[:, 1] = NEVER
    for f, k in fail_tick.items():
        roster[f, 1] = k * p
    ring = fl.comms.build_topology(["ring", "chain", "complete"][kind], n)
    ptr = np.arange(n + 1, dtype=np.int64) * (n - 1)
    idx = np.array([j for i in range(n) for j in range(n) if j != i], dtype=np.int64)
    ticks, robots, masks, declared = membership(
        kind, ring.ptr, ring.idx, roster, np.zeros(n, np.int64), ptr, idx,
        np.arange(len(idx), dtype=np.int64), 900, p, lat_ticks * p, loss, np.uint64(seed),
        timeout,
    )  # fmt: skip
    working = [i for i in range(n) if i not in failing]
    if loss == 0.0:
        assert all(declared[i, j] < 0 for i in range(n) for j in working)
    for f in failing:
        first = [int(x) for x in declared[:, f] if x >= 0]
        assert first, f"nobody noticed robot {f + 1}"
        learned = _first_out(ticks, robots, masks, n, f)
        for i in working:
            assert learned[i] is not None
            if declared[i, f] < 0:
                assert learned[i] >= min(first) + 1 + lat_ticks
    final = dict(zip(robots.tolist(), masks.tolist(), strict=True))  # each robot's last view
    truth = sum(1 << i for i in working)
    assert all(final[i] == truth for i in working)
