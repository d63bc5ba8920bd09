"""Behaviour of formationlab.metrics on hand-built logs."""

from __future__ import annotations

import itertools
import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.distance import pdist

from formationlab import metrics as M
from formationlab.errors import ConfigError, UnknownNameError

COL = {name: k for k, name in enumerate(M.LOG_COLUMNS)}
TEAM_KEYS = [
    "final_error_m", "max_error_m", "rms_error_m", "settling_time_s", "stable_distance_m",
    "path_length_m", "diverged", "diverged_at_s", "final_shape_error_m", "max_shape_error_m",
    "heading_swing_rad", "turn_accel_integral_rad_per_s", "control_effort", "peak_force_N",
    "peak_torque_Nm", "min_separation_m", "collisions", "min_clearance_m", "world_collisions",
    "n_robots", "duration_s",
]  # fmt: skip
ROBOT_KEYS = [
    "robot", "final_error_m", "max_error_m", "rms_error_m", "settling_time_s",
    "heading_swing_rad", "peak_force_N", "peak_torque_Nm", "control_effort",
]  # fmt: skip


def blank(rows: int, n: int, duration: float = 10.0):
    """Time, a zero log with robots 10 m apart on the x axis, and a still frame."""
    t = np.linspace(0.0, duration, rows)
    log = np.zeros((rows, n, len(M.LOG_COLUMNS)))
    log[:, :, COL["x"]] = 10.0 * np.arange(n)
    return t, log, np.zeros((rows, 9))


def set_error(log: np.ndarray, ex, ey=0.0) -> None:
    """Make h − h_d = (ex, ey) by moving the desired point (broadcast over rows, robots)."""
    log[:, :, COL["hx"]] = 1.0
    log[:, :, COL["hy"]] = -2.0
    log[:, :, COL["hx_d"]] = 1.0 - np.asarray(ex)
    log[:, :, COL["hy_d"]] = -2.0 - np.asarray(ey)


def place(positions: np.ndarray) -> np.ndarray:
    """A log whose robot centres are ``positions`` (rows, N, 2)."""
    log = np.zeros((*positions.shape[:2], len(M.LOG_COLUMNS)))
    log[:, :, COL["x"] : COL["y"] + 1] = positions
    return log


def brute_min_gap(p: np.ndarray, r: np.ndarray) -> float:
    return min(
        math.hypot(*(p[i] - p[j])) - r[i] - r[j]
        for i, j in itertools.combinations(range(len(r)), 2)
    )


def pdist_gaps(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(len(r), 1)
    return pdist(p) - (r[i] + r[j])


# --------------------------------------------------------------------------- errors


def test_formation_error_hand_computed():
    _, log, _ = blank(2, 2)
    log[:, 0, COL["hx"] : COL["hy"] + 1] = (1.0, 1.0)
    log[:, 0, COL["hx_d"] : COL["hy_d"] + 1] = (0.0, 1.0)  # error (1, 0)
    log[:, 1, COL["hx"] : COL["hy"] + 1] = (0.0, -2.0)  # error (0, -2)
    np.testing.assert_allclose(M.formation_error(log), [math.sqrt(2.5)] * 2)
    np.testing.assert_allclose(M.robot_errors(log), [[1.0, 2.0]] * 2)


def test_shape_error_hand_computed_and_translation_free():
    _, log, _ = blank(1, 3)
    set_error(log, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 2.0]]))
    edges = np.array([[0, 1], [1, 2], [2, 0]])
    # edge differences: (1,0), (0,-2), (-1,2) -> squared 1, 4, 5 -> mean 10/3
    np.testing.assert_allclose(M.shape_error(log, edges), [math.sqrt(10 / 3)])
    set_error(log, 3.0, -1.0)  # the whole team off by the same vector
    assert M.shape_error(log, edges)[0] == 0.0
    assert M.formation_error(log)[0] == pytest.approx(math.sqrt(10.0))


def test_shape_error_without_edges_is_undefined():
    t, log, frame = blank(3, 1)
    assert np.isnan(M.shape_error(log, np.zeros((0, 2), int))).all()
    m = M.team_metrics(t, log, frame, np.ones(1), np.zeros((0, 2), int))
    assert m["final_shape_error_m"] is None and m["max_shape_error_m"] is None
    assert m["min_separation_m"] is None and m["collisions"] == 0


# --------------------------------------------------------------------------- settling


def test_settling_time_of_an_exponential_within_one_sample():
    t = np.linspace(0.0, 10.0, 1001)
    dt = t[1] - t[0]
    ts = M.settling_time(t, 2.0 * np.exp(-t), band=0.05)
    assert 0.0 <= ts - math.log(2.0 / 0.05) <= dt


def test_settling_time_edge_cases():
    t = np.arange(6.0)
    assert M.settling_time(t, np.zeros(6)) == 0.0
    assert M.settling_time(t, np.array([0, 0, 0, 0, 0, 1.0])) is None
    assert M.settling_time(t, np.array([0, 0, 0, 0, 0, np.nan])) is None
    # leaves the band and comes back: the final run counts
    assert M.settling_time(t, np.array([1.0, 0, 0, 1.0, 0, 0])) == 4.0
    assert M.settling_time(t, np.array([1.0, 0, np.nan, 0, 0, 0])) == 3.0
    assert M.settling_time(t, np.full(6, 0.05), band=0.05) == 0.0  # the band is inclusive


def test_team_settling_uses_the_band():
    t, log, frame = blank(1001, 3)
    set_error(log, 2.0 * np.exp(-t)[:, None])
    m = M.team_metrics(t, log, frame, np.full(3, 0.2), [[0, 1]], band=0.5)
    assert 0.0 <= m["settling_time_s"] - math.log(4.0) <= t[1]
    assert (
        M.team_metrics(t, log, frame, np.full(3, 0.2), [[0, 1]], band=1e-9)["settling_time_s"]
        is None
    )


# --------------------------------------------------------------------------- stable distance


def moving_frame(t: np.ndarray, speed: float = 1.0) -> np.ndarray:
    frame = np.zeros((t.size, 9))
    frame[:, 0] = speed * t
    frame[:, 2] = speed
    return frame


def test_stable_distance_of_a_growing_error_at_one_metre_per_second():
    t = np.linspace(0.0, 20.0, 401)
    e = 0.01 * np.exp(0.5 * t)  # crosses 1 m at t = 2 ln(100)
    crossing = 2.0 * math.log(100.0)
    d = M.stable_distance(t, e, moving_frame(t), threshold=1.0)
    assert abs(d - crossing) <= t[1] - t[0]
    assert M.reference_distance(t, moving_frame(t))[-1] == pytest.approx(20.0)


def test_stable_distance_cases():
    t = np.linspace(0.0, 10.0, 11)
    frame = moving_frame(t, 2.0)
    assert M.stable_distance(t, np.zeros(11), frame) == pytest.approx(20.0)  # never: whole path
    assert M.stable_distance(t, np.full(11, 5.0), frame) == 0.0  # never below
    # starts above, drops below at t = 3, crosses again between t = 6 and 7 (at 6.5)
    e = np.array([5, 5, 5, 0, 0, 0, 0.5, 1.5, 0, 0, 0])
    assert M.stable_distance(t, e, frame) == pytest.approx(13.0)
    # a NaN (diverged) sample counts as above: the distance up to the last good sample
    e = np.array([0, 0, 0, 0.5, np.nan, np.nan, 0, 0, 0, 0, 0])
    assert M.stable_distance(t, e, frame) == pytest.approx(6.0)


def test_path_length_is_trapezoid_of_speed():
    t = np.linspace(0.0, 4.0, 5)
    frame = np.zeros((5, 9))
    frame[:, 2], frame[:, 3] = 3.0 * t, 4.0 * t  # speed 5 t -> length 2.5 t² = 40
    assert M.reference_distance(t, frame)[-1] == pytest.approx(40.0)


# --------------------------------------------------------------------------- heading, effort


def test_heading_swing_wraps_angles():
    t, log, frame = blank(3, 2)
    log[:, :, COL["theta"]] = math.pi - 0.01
    frame[:, 6] = -math.pi + 0.01
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]])
    assert m["heading_swing_rad"] == pytest.approx(0.02)
    for row in M.robot_metrics(t, log, frame):
        assert row["heading_swing_rad"] == pytest.approx(0.02)


def test_heading_swing_only_counts_after_settling():
    t, log, frame = blank(11, 2)
    e = np.where(t < 5.0, 1.0, 0.0)
    set_error(log, e[:, None])
    log[:, :, COL["theta"]] = np.where(t < 5.0, 3.0, 0.1)[:, None]
    log[-1, 1, COL["theta"]] = -0.3
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]])
    assert m["settling_time_s"] == 5.0
    assert m["heading_swing_rad"] == pytest.approx(0.3)
    set_error(log, 1.0)  # never settles: all rows
    assert M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]])[
        "heading_swing_rad"
    ] == pytest.approx(3.0)


def test_control_effort_of_constant_inputs_is_a_left_sum():
    rows, n, duration = 101, 4, 5.0
    t, log, frame = blank(rows, n, duration)
    log[:, :, COL["F"]] = 2.0
    log[:, :, COL["tau"]] = -3.0
    log[-1, :, COL["F"]] = 1e6  # held beyond the log: not counted
    m = M.team_metrics(t, log, frame, np.full(n, 0.1), [[0, 1]])
    assert m["control_effort"] == pytest.approx((4.0 + 9.0) * duration * n)
    assert m["peak_force_N"] == 1e6 and m["peak_torque_Nm"] == 3.0
    per_robot = [row["control_effort"] for row in M.robot_metrics(t, log, frame)]
    np.testing.assert_allclose(per_robot, (4.0 + 9.0) * duration)


def test_control_effort_uneven_steps():
    t = np.array([0.0, 1.0, 3.0])
    _, log, _ = blank(3, 1)
    log[:, 0, COL["F"]] = (1.0, 2.0, 100.0)
    assert M.control_effort(t, log).tolist() == [1.0 * 1.0 + 4.0 * 2.0]


def test_turn_accel_integral_is_total_variation_of_omega():
    t, log, frame = blank(5, 2)
    log[:, 0, COL["omega"]] = (0.0, 1.0, -1.0, -1.0, 0.0)  # 1 + 2 + 0 + 1 = 4
    log[:, 1, COL["omega"]] = 0.5
    np.testing.assert_allclose(M.turn_accel_integral(log), [4.0, 0.0])
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]])
    assert m["turn_accel_integral_rad_per_s"] == pytest.approx(2.0)


# --------------------------------------------------------------------------- contacts


def touching_history(rows_gaps: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Two robots of radius 0.5 at the given centre distances, one row per distance."""
    p = np.zeros((len(rows_gaps), 2, 2))
    p[:, 1, 0] = rows_gaps
    return place(p), np.full(2, 0.5)


@pytest.mark.parametrize("method", ["dense", "kdtree"])
def test_collisions_count_events(method):
    log, r = touching_history([2.0, 0.5, 0.9, 3.0, 0.2, 2.0])  # touch, touch, apart, touch
    assert M.collision_events(log, r, method) == 2
    log, r = touching_history([0.5, 2.0, 0.5])  # touching at row 0 counts
    assert M.collision_events(log, r, method) == 2
    log, r = touching_history([1.0, 1.0])  # exactly touching is not overlapping
    assert M.collision_events(log, r, method) == 0
    assert M.min_separation(log, r, method) == 0.0


def test_collision_events_over_consecutive_rows():
    log, r = touching_history([2.0, 0.5, 0.5, 3.0, 0.2, 0.2])
    assert M.collision_events(log, r, "dense") == 2
    np.testing.assert_allclose(M.separation(log, r, "dense"), [1.0, -0.5, -0.5, 2.0, -0.8, -0.8])


def test_contact_events():
    assert M.contact_events(np.zeros((0, 3), bool)) == 0
    history = np.array([[True, False], [True, True], [False, True], [True, False]])
    assert M.contact_events(history) == 3


def test_world_clearance_metrics():
    t, log, frame = blank(4, 2)
    clearance = np.array([[1.0, -0.1], [0.5, 0.2], [-0.2, -0.3], [-0.4, 0.1]])
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]], clearance=clearance)
    assert m["min_clearance_m"] == -0.4
    assert m["world_collisions"] == 3  # robot 2 at row 0 and row 2, robot 1 at row 2
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]])
    assert m["min_clearance_m"] is None and m["world_collisions"] == 0
    with pytest.raises(ConfigError):
        M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]], clearance=np.zeros((4, 3)))


small_configs = st.integers(2, 12).flatmap(
    lambda n: st.tuples(
        hnp.arrays(np.float64, (3, n, 2), elements=st.floats(-5.0, 5.0, width=64)),
        hnp.arrays(np.float64, (n,), elements=st.floats(0.0, 1.0, width=64)),
    )
)


@settings(max_examples=60, deadline=None)
@given(small_configs)
def test_dense_and_kdtree_separation_match_brute_force(config):
    p, r = config
    log = place(p)
    expected = [brute_min_gap(p[k], r) for k in range(p.shape[0])]
    dense = M.separation(log, r, "dense")
    kdtree = M.separation(log, r, "kdtree")
    np.testing.assert_allclose(dense, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(dense, kdtree)  # same formula: bit for bit
    assert M.collision_events(log, r, "dense") == M.collision_events(log, r, "kdtree")


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    spread=st.floats(1.0, 60.0),
    heterogeneous=st.booleans(),
)
def test_kdtree_path_for_200_robots_matches_brute_force(seed, spread, heterogeneous):
    rng = np.random.default_rng(seed)
    n, rows = 200, 3
    p = rng.uniform(-spread, spread, size=(rows, n, 2))
    p[1, 7] = p[1, 3]  # coincident centres
    r = rng.uniform(0.05, 2.5, n) if heterogeneous else np.full(n, 0.4)
    log = place(p)
    expected = np.array([pdist_gaps(p[k], r).min() for k in range(rows)])
    gaps = M.separation(log, r)  # auto: N > 64 takes the KD-tree path
    np.testing.assert_allclose(gaps, expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(gaps, M.separation(log, r, "dense"))
    assert M.collision_events(log, r) == M.collision_events(log, r, "dense")


def test_kdtree_collision_events_for_large_team():
    n = 100
    p = np.zeros((4, n, 2))
    p[:, :, 0] = 3.0 * np.arange(n)
    p[1, 51, 0] = p[1, 50, 0] + 0.5  # touches 50
    p[2, 51, 0] = p[2, 50, 0] + 0.5  # still touching: same event
    p[3, 99, 0] = p[3, 98, 0] + 0.1  # a new pair
    log, r = place(p), np.full(n, 0.5)
    assert M.collision_events(log, r) == 2
    assert M.min_separation(log, r) == pytest.approx(-0.9)


def test_separation_skips_non_finite_robots():
    p = np.array([[[0.0, 0.0], [np.nan, 0.0], [3.0, 0.0]], [[0.0, 0.0], [np.inf, 1.0], [2.0, 0.0]]])
    for method in ("dense", "kdtree"):
        np.testing.assert_allclose(M.separation(place(p), np.full(3, 0.5), method), [2.0, 1.0])


# --------------------------------------------------------------------------- summaries


def test_team_metrics_keys_and_simple_values():
    rows, n = 11, 3
    t, log, frame = blank(rows, n)
    frame[:] = moving_frame(t, 0.5)
    set_error(log, 0.01)
    m = M.team_metrics(t, log, frame, np.full(n, 0.5), [[0, 1], [1, 2], [2, 0]])
    assert list(m) == TEAM_KEYS
    assert m["final_error_m"] == pytest.approx(0.01)
    assert m["max_error_m"] == pytest.approx(0.01)
    assert m["rms_error_m"] == pytest.approx(0.01)
    assert m["settling_time_s"] == 0.0
    assert m["stable_distance_m"] == pytest.approx(5.0)
    assert m["path_length_m"] == pytest.approx(5.0)
    assert m["diverged"] is False and m["diverged_at_s"] is None
    assert m["final_shape_error_m"] == 0.0
    assert m["min_separation_m"] == pytest.approx(9.0)
    assert m["n_robots"] == 3 and m["duration_s"] == 10.0
    assert m["collisions"] == 0 and isinstance(m["collisions"], int)


def test_robot_metrics_keys_and_values():
    t, log, frame = blank(11, 2)
    set_error(log, np.stack([np.zeros(11), np.where(t < 3.0, 2.0, 0.0)], axis=1))
    log[:, 1, COL["tau"]] = -4.0
    rows = M.robot_metrics(t, log, frame, band=0.05)
    assert [list(row) for row in rows] == [ROBOT_KEYS, ROBOT_KEYS]
    assert [row["robot"] for row in rows] == [1, 2]
    assert rows[0]["settling_time_s"] == 0.0 and rows[1]["settling_time_s"] == 3.0
    assert rows[1]["max_error_m"] == 2.0 and rows[1]["final_error_m"] == 0.0
    assert rows[1]["rms_error_m"] == pytest.approx(math.sqrt(4.0 * 3 / 11))
    assert rows[1]["peak_torque_Nm"] == 4.0 and rows[0]["peak_torque_Nm"] == 0.0
    assert rows[1]["control_effort"] == pytest.approx(16.0 * 10.0)
    assert all(type(v) in (int, float) or v is None for row in rows for v in row.values())


def diverged_log():
    rows, n = 21, 3
    t, log, _ = blank(rows, n, 2.0)
    set_error(log, np.exp(t)[:, None])
    log[:, :, COL["F"]] = np.exp(5.0 * t)[:, None]
    log[15:, 1, :] = np.nan
    log[16:, 2, COL["F"]] = np.inf
    log[17:, 0, COL["x"]] = -np.inf
    log[18:, :, :] = np.nan
    return t, log, moving_frame(t)


def test_diverged_data_does_not_crash_and_is_reported():
    t, log, frame = diverged_log()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = M.team_metrics(t, log, frame, np.full(3, 0.2), [[0, 1], [1, 2], [2, 0]])
        rows = M.robot_metrics(t, log, frame)
    assert m["diverged"] is True
    assert m["diverged_at_s"] == pytest.approx(t[15])
    assert math.isnan(m["final_error_m"])
    assert m["max_error_m"] == pytest.approx(math.exp(t[14]))  # largest finite error
    assert math.isfinite(m["rms_error_m"])
    assert m["settling_time_s"] is None
    assert m["stable_distance_m"] == pytest.approx(
        0.0
    )  # e(0) = 1 m sits on the threshold, then rises
    assert m["peak_force_N"] == math.inf
    assert math.isfinite(m["min_separation_m"])
    assert rows[0]["settling_time_s"] is None
    json.dumps(m)  # plain Python values only (NaN aside)


def test_engine_flag_alone_marks_divergence():
    t, log, frame = blank(5, 2)
    m = M.team_metrics(t, log, frame, np.full(2, 0.1), [[0, 1]], diverged=True, diverged_at=0.5)
    assert m["diverged"] is True and m["diverged_at_s"] == 0.5


def test_stable_distance_of_a_diverging_team():
    t = np.linspace(0.0, 10.0, 101)
    _, log, _ = blank(101, 2)
    set_error(log, 0.05 * np.exp(0.5 * t)[:, None])  # e crosses 1 m at 2 ln 20
    log[80:, 0, :] = np.nan
    m = M.team_metrics(t, log, moving_frame(t), np.full(2, 0.1), [[0, 1]])
    assert abs(m["stable_distance_m"] - 2.0 * math.log(20.0)) <= 0.1


# --------------------------------------------------------------------------- bad arguments


def test_bad_arguments_raise_config_errors():
    t, log, frame = blank(3, 2)
    r = np.full(2, 0.1)
    with pytest.raises(ConfigError, match="log"):
        M.formation_error(np.zeros((3, 2, 5)))
    with pytest.raises(ConfigError, match="edges"):
        M.shape_error(log, [[0, 2]])
    with pytest.raises(ConfigError, match="edges"):
        M.shape_error(log, [[0.0, 1.0]])
    with pytest.raises(ConfigError, match="radius"):
        M.separation(log, np.full(3, 0.1))
    with pytest.raises(ConfigError, match="radius"):
        M.separation(log, np.array([0.1, -1.0]))
    with pytest.raises(UnknownNameError, match="did you mean 'dense'"):
        M.separation(log, r, "dens")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="frame"):
        M.team_metrics(t, log, np.zeros((2, 9)), r, [[0, 1]])
    with pytest.raises(ConfigError, match="band"):
        M.settling_time(t, np.zeros(3), band=-1.0)
    with pytest.raises(ConfigError, match="threshold"):
        M.stable_distance(t, np.zeros(3), frame, threshold=math.nan)
    with pytest.raises(ConfigError, match="e"):
        M.settling_time(t, np.zeros(4))


def test_wrap_angle_range():
    angles = np.linspace(-20.0, 20.0, 4001)
    wrapped = M.wrap_angle(angles)
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)


# --------------------------------------------------------------------------- compiled pass
#
# team_metrics reads the log in one compiled pass (metrics._team_kernel). The reference below is
# the numpy implementation it replaced, formula for formula.


def _ref_pair_gap(p, r, i, j):
    with np.errstate(invalid="ignore", over="ignore"):
        return np.hypot(p[..., i, 0] - p[..., j, 0], p[..., i, 1] - p[..., j, 1]) - (r[i] + r[j])


def _ref_scan_dense(p, radius):
    i, j = np.triu_indices(p.shape[1], 1)
    gap = _ref_pair_gap(p, radius, i, j)
    return np.fmin.reduce(gap, axis=1), M.contact_events(gap < 0.0)


def reference_team_metrics(t, log, frame, radius, edges, *, diverged=False, diverged_at=None,
                           clearance=None, band=0.05, threshold=1.0, method="auto"):  # fmt: skip
    """The numpy team_metrics that the compiled pass replaced."""
    fmax, fmin = np.fmax.reduce, np.fmin.reduce
    log, edges = np.asarray(log, dtype=np.float64), np.asarray(edges, dtype=np.int64)
    rows, n = log.shape[:2]
    c = COL
    with np.errstate(invalid="ignore", over="ignore"):
        err = log[:, :, c["hx"] : c["hy"] + 1] - log[:, :, c["hx_d"] : c["hy_d"] + 1]
        e = np.sqrt(np.mean(np.sum(err * err, axis=2), axis=1))
        if edges.size:
            diff = err[:, edges[:, 0]] - err[:, edges[:, 1]]
            shape = np.sqrt(np.mean(np.sum(diff * diff, axis=2), axis=1))
        angle = log[:, :, c["theta"]] - frame[:, 6, None]
        heading = np.abs(np.pi - np.mod(np.pi - angle, 2.0 * np.pi))
        turn = np.nansum(np.abs(np.diff(log[:, :, c["omega"]], axis=0)), axis=0)
        f, tau = log[:-1, :, c["F"]], log[:-1, :, c["tau"]]
        effort = np.nansum((f * f + tau * tau) * np.diff(t)[:, None], axis=0)
        rms = float(np.sqrt(np.nanmean(e * e))) if np.any(~np.isnan(e)) else math.nan
    settle = int(M._settle_index((e <= band)[:, None])[0])
    if n < 2:
        gaps, collisions = np.full(rows, np.nan), 0
    elif method == "kdtree" or (method == "auto" and n > M.DENSE_MAX_ROBOTS):
        gaps, collisions = M._scan_kdtree(log[:, :, 0:2], radius)
    else:
        gaps, collisions = _ref_scan_dense(log[:, :, 0:2], radius)
    bad = ~np.isfinite(log).all(axis=(1, 2))
    nonfinite = bool(bad.any()) or not np.all(np.isfinite(t))
    if diverged_at is None and bad.any():
        diverged_at = float(t[np.argmax(bad)])
    if clearance is None:
        min_clearance, world = None, 0
    else:
        low = float(fmin(np.asarray(clearance).reshape(-1)))
        min_clearance, world = (None if math.isnan(low) else low), M.contact_events(clearance < 0)
    none_nan = lambda v: None if math.isnan(v) else v  # noqa: E731
    return {
        "final_error_m": float(e[-1]),
        "max_error_m": float(fmax(e)),
        "rms_error_m": rms,
        "settling_time_s": None if settle < 0 else float(t[settle]),
        "stable_distance_m": M.stable_distance(t, e, frame, threshold),
        "path_length_m": float(M.reference_distance(t, frame)[-1]),
        "diverged": bool(diverged) or nonfinite,
        "diverged_at_s": None if diverged_at is None else float(diverged_at),
        "final_shape_error_m": none_nan(float(shape[-1])) if edges.size else None,
        "max_shape_error_m": none_nan(float(fmax(shape))) if edges.size else None,
        "heading_swing_rad": float(fmax(heading[max(settle, 0) :].reshape(-1))),
        "turn_accel_integral_rad_per_s": float(np.mean(turn)),
        "control_effort": float(np.sum(effort)),
        "peak_force_N": float(fmax(np.abs(log[:, :, c["F"]]).reshape(-1))),
        "peak_torque_Nm": float(fmax(np.abs(log[:, :, c["tau"]]).reshape(-1))),
        "min_separation_m": none_nan(float(fmin(gaps))),
        "collisions": int(collisions),
        "min_clearance_m": min_clearance,
        "world_collisions": int(world),
        "n_robots": n,
        "duration_s": float(t[-1] - t[0]),
    }


def assert_same_team_metrics(got: dict, want: dict) -> float:
    """Same keys, None-ness, ints and bools; floats within 1e-12 relative. Returns the worst."""
    assert list(got) == list(want) == TEAM_KEYS
    worst = 0.0
    for key, w in want.items():
        g = got[key]
        if w is None or isinstance(w, (bool, int)) or g is None:
            assert g == w and type(g) is type(w), (key, g, w)
        elif math.isnan(w) or math.isinf(w):
            assert g == w or (math.isnan(g) and math.isnan(w)), (key, g, w)
        elif g != w:
            rel = abs(g - w) / max(abs(g), abs(w))
            assert rel <= 1e-12, (key, g, w)
            worst = max(worst, rel)
    return worst


def team_args(r):
    own = r.thresholds
    kwargs = {
        "diverged": r.diverged,
        "diverged_at": r.diverged_at,
        "clearance": r.clearance,
        "band": own.settle_band,
        "threshold": own.stable_threshold,
    }
    return (r.t, r.log, r.frame, r.radius, r.edges), kwargs


@pytest.fixture(scope="module")
def catalogue_runs():
    from formationlab.catalogue import get_scenario, scenario_names
    from formationlab.simulation import simulate_batch

    names = list(scenario_names())
    short = {"integration": {"duration": 8.0}}
    runs = simulate_batch([get_scenario(name).with_overrides(short) for name in names])
    diverging = get_scenario("line-forward").with_overrides(
        {"integration": {"control_period": 0.8, "duration": 40.0}}
    )
    return dict(zip([*names, "diverging"], [*runs, *simulate_batch([diverging])], strict=True))


def test_compiled_team_metrics_equal_the_numpy_reference_on_the_catalogue(catalogue_runs):
    assert catalogue_runs["diverging"].diverged
    for name, r in catalogue_runs.items():
        args, kwargs = team_args(r)
        methods = (
            ["auto", "dense", "kdtree"] if name in ("large-team", "door-crossing") else ["auto"]
        )
        for method in methods:
            got = M.team_metrics(*args, **kwargs, method=method)
            assert_same_team_metrics(got, reference_team_metrics(*args, **kwargs, method=method))


def test_compiled_team_metrics_equal_the_reference_with_nan_inf_rows_and_contacts(
    catalogue_runs,
):
    r = catalogue_runs["door-crossing"]
    (t, log, frame, radius, edges), kwargs = team_args(r)
    rng = np.random.default_rng(7)
    log = log.copy()
    rows = log.shape[0]
    log[rows // 2 :, :, COL["x"] : COL["y"] + 1] *= 0.05  # crowd the team: contacts
    log[100] = np.nan  # a whole row
    log[200, 1, COL["hx"]] = np.nan  # one robot's hand point
    log[300, 2, COL["x"]] = np.inf  # a robot at infinity
    log[301, :, COL["x"]] = np.inf  # all of them: inf - inf
    log[400, 0, COL["theta"]] = -np.inf
    log[500, 3, COL["F"]] = np.nan
    log[501, 4, COL["tau"]] = -np.inf
    log[600, 0, COL["omega"]] = np.nan
    log[700:705, :, COL["hx_d"]] = np.inf
    pick = rng.integers(0, rows, 50)
    log[pick, rng.integers(0, log.shape[1], 50), rng.integers(0, log.shape[2], 50)] = np.nan
    clearance = None if r.clearance is None else r.clearance.copy()
    if clearance is not None:
        clearance[50:60, 0] = np.nan
        clearance[70:90, 1] = -0.01
    kwargs.update(clearance=clearance, diverged_at=None)
    for method in ("auto", "dense", "kdtree"):
        got = M.team_metrics(t, log, frame, radius, edges, **kwargs, method=method)
        want = reference_team_metrics(t, log, frame, radius, edges, **kwargs, method=method)
        assert_same_team_metrics(got, want)
        assert got["diverged"] and got["collisions"] > 0
    assert M.team_metrics(t[:1], log[:1], frame[:1], radius, edges)["collisions"] == 0


@settings(max_examples=80, deadline=None)
@given(
    st.integers(2, 12),
    st.integers(1, 30),
    st.sampled_from([0.0, 0.25, 0.5]),
    st.integers(0, 2**32 - 1),
)
def test_dense_scan_equals_the_numpy_pair_gaps(n, rows, spread, seed):
    # Points on a grid of pitch 1 with radii 0.5 touch exactly (gap 0, not a contact): the
    # screening of the compiled scan must fall back to hypot at the boundary.
    rng = np.random.default_rng(seed)
    p = rng.integers(0, 4, (rows, n, 2)).astype(float) + spread * rng.standard_normal((rows, n, 2))
    p[rng.random((rows, n)) < 0.05] = np.nan
    p[rng.random((rows, n, 2)) < 0.02] = np.inf
    p[rng.random((rows, n, 2)) < 0.02] = -np.inf
    radius = np.where(rng.random(n) < 0.5, 0.5, rng.uniform(0.0, 1.0, n))
    log = place(p)
    got_gap, got_events = M._scan_pairs(log, radius, "dense")
    want_gap, want_events = _ref_scan_dense(p, radius)
    np.testing.assert_array_equal(got_gap, want_gap)
    assert got_events == want_events


@pytest.mark.parametrize("rows", [1, 2, 7, 128, 129, 1000, 5003])
def test_the_compiled_series_reductions_are_the_numpy_formulas(rows):
    """TeamAccumulator.result reduces a run's per-row series in one compiled call: the same
    bits as the NumPy formulas of team_metrics, NaN and inf included (a diverged run), and
    over lengths that take NumPy's pairwise sum through its blocks and its recursion."""
    rng = np.random.default_rng(rows)
    e = np.abs(rng.normal(size=rows)) * rng.choice([0.01, 1.0, 30.0], size=rows)
    e[rng.random(rows) < 0.05] = np.nan
    if rows > 10:
        e[-3:] = 0.01  # settles in the band
        e[rows // 2] = np.inf
    shape, heading, gaps = (rng.normal(size=rows) for _ in range(3))
    shape[rng.random(rows) < 0.1] = np.nan
    path = np.cumsum(rng.random(rows))
    turn, effort = rng.random(5), rng.random(5)
    got = np.empty(11)
    M._series_summary(e, shape, heading, gaps, turn, effort, path, rows, 0.05, 1.0, got)
    with np.errstate(over="ignore", invalid="ignore"):
        rms = float(np.sqrt(M._nanmean(e * e)))
    settle = int(M._settle_index((e <= 0.05)[:, None])[0])
    want = [e[-1], M._nanmax(e), rms, settle, M._stable_distance(path, e, 1.0), shape[-1],
            M._nanmax(shape), M._nanmax(heading[max(settle, 0):]), M._nanmin(gaps),
            np.mean(turn), np.sum(effort)]  # fmt: skip
    assert np.array_equal(got, np.array(want, dtype=float), equal_nan=True)
