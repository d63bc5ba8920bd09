"""Tests of formationlab.reference: frame motion, speed profiles, the frame table, and the
registry and schema of path primitives."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from scipy.integrate import quad
from scipy.optimize import brentq

from formationlab.errors import ConfigError, DuplicateNameError, UnknownNameError
from formationlab.reference import (
    FRAME_COLUMNS,
    PRIMITIVES,
    Backward,
    ConstantVelocity,
    Forward,
    Limits,
    Motion,
    PathMotion,
    Phase,
    Piece,
    Pose,
    Primitive,
    SpeedProfile,
    Stationary,
    TurnLeft,
    TurnRight,
    Wait,
    Waypoints,
    clothoid_corner,
    frame_table,
    make_primitive,
    parameter,
    primitive_kinds,
    primitive_model,
    primitive_parameters,
    register_primitive,
    smooth_corner,
    smoothstep5,
    travel,
)

PX, PY, VX, VY, AX, AY, PSI, PSI_DOT, PSI_DDOT = range(9)
# (integrated column, derivative column)
DERIVATIVE_PAIRS = [(PX, VX), (PY, VY), (VX, AX), (VY, AY), (PSI, PSI_DOT), (PSI_DOT, PSI_DDOT)]
# Sixth-order central difference of the first derivative.
FD6 = np.array([-1 / 60, 3 / 20, -3 / 4, 0.0, 3 / 4, -3 / 20, 1 / 60])

CORNERS = [(8.0, 0.0), (8.0, 6.0), (14.0, 6.0), (14.0, 0.0)]  # three corners, start (0, 0, 0)


def mixed_chain() -> tuple[PathMotion, int]:
    """Forward, TurnRight, Backward, Waypoints with 3 corners, Wait; and the Waypoints index."""
    motion = PathMotion(
        [
            Forward(3.0),
            TurnRight(2.0, 60.0),
            Backward(2.0),
            Waypoints([(8.0, -6.0), (12.0, -2.0), (16.0, -6.0), (20.0, -2.0)], corner_length=1.0),
            Wait(2.0),
        ]
    )
    return motion, 3


def fd_residual(motion: Motion, t: np.ndarray, h: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each derivative pair: (interior times, |finite difference − analytic derivative|)."""
    rows = motion.sample(t)
    out = []
    for col, dcol in DERIVATIVE_PAIRS:
        numeric = np.correlate(rows[:, col], FD6, mode="valid") / h
        out.append((t[3:-3], np.abs(numeric - rows[3:-3, dcol])))
    return out


def time_at(motion: PathMotion, s: float, begin: float, end: float) -> float:
    """The time at which ``motion`` has travelled ``s``, between ``begin`` and ``end``."""
    return brentq(lambda t: motion.travelled(np.array([t]))[0] - s, begin, end, xtol=1e-13)


def corners_of(motion: PathMotion, index: int) -> list[dict]:
    """The corners of Waypoints primitive ``index``: vertex, unit segments, turn and knots.

    ``knots`` are the times at which the corner starts, reaches its apex and ends.
    """
    primitive = motion.primitives[index]
    ell = primitive.corner_length
    begin, end = motion.spans[index]
    start = tuple(motion.sample(np.array([begin]))[0, :2])
    vertices = np.array([start, *primitive.points])
    seg = np.diff(vertices, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    units = seg / lengths[:, None]
    s0 = float(motion.travelled(np.array([begin]))[0])
    corners, polyline, saved = [], 0.0, 0.0
    for k in range(1, len(vertices) - 1):
        polyline += lengths[k - 1]
        a, b = units[k - 1], units[k]
        turn = math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b))
        tangent, deviation = smooth_corner(turn, ell)
        s_in = s0 + polyline - tangent - saved
        knots = [time_at(motion, s_in + j * ell, begin, end) for j in range(3)]
        corners.append(
            {
                "vertex": vertices[k],
                "unit_in": a,
                "unit_out": b,
                "turn": turn,
                "ell": ell,
                "tangent": tangent,
                "deviation": deviation,
                "s_in": s_in,
                "knots": knots,
            }
        )
        saved += 2 * tangent - 2 * ell
    return corners


def path_curvature(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Speed, curvature ``κ = ψ̇/ṡ`` and ``dκ/ds = (ψ̈ − κ s̈)/ṡ²`` from frame rows."""
    speed = np.hypot(rows[:, VX], rows[:, VY])
    s_ddot = (rows[:, VX] * rows[:, AX] + rows[:, VY] * rows[:, AY]) / speed
    kappa = rows[:, PSI_DOT] / speed
    return speed, kappa, (rows[:, PSI_DDOT] - kappa * s_ddot) / speed**2


# --------------------------------------------------------------------------------------------
# Derivatives and continuity

SINGLE_PRIMITIVES = {
    "forward": PathMotion([Forward(5.0)]),
    "short_forward": PathMotion([Forward(0.3)]),
    "backward": PathMotion([Backward(3.0)], start=(1.0, 2.0, 0.7)),
    "turn_left": PathMotion([TurnLeft(2.0, 120.0)]),
    "turn_right": PathMotion([TurnRight(1.5, 300.0)], start=(0.0, 0.0, -2.0)),
    "waypoints": PathMotion([Waypoints(CORNERS, corner_length=1.5)]),
    "waypoints_pivot": PathMotion([Waypoints([(0.0, 4.0), (5.0, 9.0)], corner_length=1.0)]),
    "wait": PathMotion([Wait(3.0)], start=(1.0, -1.0, 0.3)),
}


@pytest.mark.parametrize("name", [*SINGLE_PRIMITIVES, "mixed"])
def test_analytic_derivatives_match_finite_differences(name):
    motion = mixed_chain()[0] if name == "mixed" else SINGLE_PRIMITIVES[name]
    # The speed ramps are C² in ṡ (and the corners C² in κ), so a sixth-order stencil is only
    # O(h²) across ramp ends: a small step keeps that far below the tolerance while rounding
    # stays ~1e-11. No sample is excluded, corners included.
    h = 2.5e-4
    t = np.arange(-0.05, motion.duration + 0.05, h)
    for (_, dcol), (_, residual) in zip(DERIVATIVE_PAIRS, fd_residual(motion, t, h), strict=True):
        assert residual.max() < 1e-7, (name, FRAME_COLUMNS[dcol], residual.max())


def test_finite_differences_through_the_corner_knots():
    """Centred on every corner start, apex and end, the stencil agrees with ψ̇, ψ̈, v, a."""
    motion, index = mixed_chain()
    h = 1e-4
    offsets = np.arange(-3, 4) * h
    for corner in corners_of(motion, index):
        for knot in corner["knots"]:
            for shift in (-1.5 * h, 0.0, 0.5 * h):
                rows = motion.sample(knot + shift + offsets)
                for col, dcol in DERIVATIVE_PAIRS:
                    numeric = float(FD6 @ rows[:, col]) / h
                    assert numeric == pytest.approx(rows[3, dcol], abs=1e-7), FRAME_COLUMNS[dcol]


@pytest.mark.parametrize("name", [*SINGLE_PRIMITIVES, "mixed"])
def test_every_column_is_continuous(name):
    motion = mixed_chain()[0] if name == "mixed" else SINGLE_PRIMITIVES[name]
    dt = 1e-4
    t = np.arange(-0.01, motion.duration + 0.01, dt)
    jumps = np.abs(np.diff(motion.sample(t), axis=0))
    for col in range(9):
        # Every rate in these motions is below 2 (m/s, m/s², rad/s, ..., rad/s³ for ψ̈): a
        # step, e.g. of ψ̈ at a corner's ends or apex, is a bug. No sample is excluded.
        assert jumps[:, col].max() < 2.0 * dt, (name, FRAME_COLUMNS[col])


def test_psi_ddot_is_continuous_at_the_corner_knots():
    motion, index = mixed_chain()
    eps = 1e-7
    for corner in corners_of(motion, index):
        for knot in corner["knots"]:
            rows = motion.sample(np.array([knot - eps, knot, knot + eps]))
            # The old Euler spirals stepped ψ̈ by |Δ| ṡ²/ℓ² ≈ 0.4 rad/s² here (0.8 at the apex).
            assert np.abs(np.diff(rows, axis=0)).max() < 10 * eps
    assert motion.heading_accel_jump_bound == 0.0


def test_obstacle_route_psi_ddot_jump_shrinks_with_dt():
    from formationlab import paper

    route = Waypoints(paper.obstacle_route(), corner_length=paper.CORNER_LENGTH_M)
    motion = PathMotion([route], cruise_speed=paper.CRUISE_SPEED, max_accel=paper.MAX_ACCEL)
    jumps = []
    for dt in (1e-3, 1e-4):
        rows = motion.sample(np.arange(0.0, motion.duration, dt))
        jumps.append(np.abs(np.diff(rows[:, PSI_DDOT])).max())
    # O(dt): a tenth of the step gives a tenth of the jump (a step would not shrink at all).
    assert jumps[1] == pytest.approx(jumps[0] / 10, rel=0.05)
    assert jumps[1] < 1e-5


def test_no_heading_accel_step_without_waypoints():
    motion = PathMotion([Forward(2.0), TurnLeft(1.0), Backward(1.0)])
    assert motion.heading_accel_jump_bound == 0.0


# --------------------------------------------------------------------------------------------
# End poses


def test_forward_ends_at_distance_at_rest():
    motion = PathMotion([Forward(24.0)])
    assert motion.final_pose() == (24.0, 0.0, 0.0)
    end = motion.sample(np.array([motion.duration, motion.duration + 100.0]))
    assert end[:, :2].tolist() == [[24.0, 0.0], [24.0, 0.0]]
    assert np.all(end[:, [VX, VY, AX, AY, PSI_DOT, PSI_DDOT]] == 0.0)
    assert motion.length == 24.0


def test_backward_moves_back_without_turning():
    motion = PathMotion([Backward(5.0)])
    x, y, psi = motion.final_pose()
    assert (x, y, psi) == pytest.approx((-5.0, 0.0, 0.0), abs=1e-12)
    rows = motion.sample(np.linspace(0.0, motion.duration, 2001))
    assert np.all(rows[:, PSI] == 0.0)
    assert np.all(rows[:, PSI_DOT] == 0.0)
    assert np.all(rows[:, PSI_DDOT] == 0.0)
    assert np.all(rows[:, VX] <= 0.0)
    assert np.abs(rows[:, VY]).max() < 1e-15


@pytest.mark.parametrize("radius", [0.5, 3.0, 10.0])
def test_turns_end_on_the_quarter_circle(radius):
    left = PathMotion([TurnLeft(radius, 90.0)]).final_pose()
    right = PathMotion([TurnRight(radius, 90.0)]).final_pose()
    assert left == pytest.approx((radius, radius, math.pi / 2), abs=1e-12)
    assert right == pytest.approx((radius, -radius, -math.pi / 2), abs=1e-12)


def test_full_circle_returns_to_start_with_heading_wound_up():
    assert PathMotion([TurnLeft(2.0, 360.0)]).final_pose() == pytest.approx(
        (0.0, 0.0, 2 * math.pi), abs=1e-12
    )


def test_chained_final_pose():
    motion = PathMotion([Forward(2.0), TurnLeft(1.0), Forward(3.0), TurnRight(2.0), Backward(1.0)])
    # (2, 0) → arc to (3, 1) facing +y → (3, 4) → arc to (5, 6) facing +x → back to (4, 6).
    assert motion.final_pose() == pytest.approx((4.0, 6.0, 0.0), abs=1e-12)


primitive_strategy = st.one_of(
    st.builds(Forward, st.floats(0.1, 20.0)),
    st.builds(Backward, st.floats(0.1, 20.0)),
    st.builds(TurnLeft, st.floats(0.2, 10.0), st.floats(1.0, 360.0)),
    st.builds(TurnRight, st.floats(0.2, 10.0), st.floats(1.0, 360.0)),
    st.builds(Wait, st.floats(0.1, 5.0)),
)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(primitive_strategy, min_size=1, max_size=4),
    st.lists(primitive_strategy, min_size=1, max_size=4),
)
def test_final_poses_compose(first, second):
    whole = PathMotion(first + second)
    half = PathMotion(first)
    rest = PathMotion(second, start=half.final_pose())
    assert whole.final_pose() == pytest.approx(rest.final_pose(), abs=1e-9)
    assert whole.duration == pytest.approx(half.duration + rest.duration)
    assert whole.length == pytest.approx(half.length + rest.length)


# --------------------------------------------------------------------------------------------
# Speed profile


@settings(max_examples=60, deadline=None)
@given(
    length=st.floats(1e-3, 100.0),
    speed=st.floats(0.05, 3.0),
    accel=st.floats(0.05, 3.0),
)
def test_speed_and_acceleration_limits(length, speed, accel):
    motion = PathMotion([Forward(length)], cruise_speed=speed, max_accel=accel)
    profile = SpeedProfile.fit(length, speed, accel)
    t = np.concatenate(
        (np.linspace(0.0, motion.duration, 4001), [profile.ramp_time / 2, motion.duration])
    )
    rows = motion.sample(t)
    assert rows[:, VX].max() <= speed + 1e-12
    assert rows[:, VX].min() >= 0.0
    assert np.abs(rows[:, AX]).max() <= accel + 1e-12
    # The limit is reached exactly, mid-ramp: the profile is the fastest one allowed.
    assert np.abs(rows[:, AX]).max() == pytest.approx(accel, rel=1e-9)
    assert rows[-1, PX] == length
    assert np.all(np.diff(rows[np.argsort(t), PX]) >= 0.0)


def test_short_primitive_has_no_cruise_and_respects_max_accel():
    profile = SpeedProfile.fit(1.0, cruise_speed=0.5, max_accel=0.25)
    assert not profile.cruises
    assert profile.peak_speed == pytest.approx(math.sqrt(8 * 0.25 * 1.0 / 15))
    assert profile.peak_speed < 0.5
    tau = np.linspace(0.0, profile.duration, 10001)
    s, s_dot, s_ddot = profile(tau)
    assert np.abs(s_ddot).max() == pytest.approx(0.25, rel=1e-6)
    assert np.abs(s_ddot).max() <= 0.25 + 1e-12
    assert s[-1] == 1.0
    assert s_dot[-1] == 0.0
    assert s_dot.max() == pytest.approx(profile.peak_speed, rel=1e-6)


def test_long_primitive_cruises_at_cruise_speed():
    profile = SpeedProfile.fit(24.0, cruise_speed=0.5, max_accel=0.25)
    assert profile.cruises
    assert profile.ramp_time == pytest.approx(15 * 0.5 / (8 * 0.25))
    assert profile.duration == pytest.approx(24.0 / 0.5 + profile.ramp_time)
    _, s_dot, s_ddot = profile(np.array([10.0, 20.0]))
    assert s_dot.tolist() == [0.5, 0.5]
    assert s_ddot.tolist() == [0.0, 0.0]


def test_smoothstep5():
    u = np.linspace(-0.5, 1.5, 2001)
    sigma, dsigma, ddsigma = smoothstep5(u)
    inside = (u >= 0) & (u <= 1)
    x = u[inside]
    assert sigma[inside] == pytest.approx(10 * x**3 - 15 * x**4 + 6 * x**5, abs=1e-14)
    assert np.all(sigma[u < 0] == 0.0) and np.all(sigma[u > 1] == 1.0)
    assert np.all(dsigma[~inside] == 0.0) and np.all(ddsigma[~inside] == 0.0)
    assert dsigma.max() == pytest.approx(15 / 8)
    assert np.all((sigma >= 0.0) & (sigma <= 1.0))


# --------------------------------------------------------------------------------------------
# Waypoints


def test_waypoints_pass_by_each_corner_and_end_on_the_last_point():
    ell = 1.5
    motion = PathMotion([Waypoints(CORNERS, corner_length=ell)])
    rows = motion.sample(np.arange(0.0, motion.duration + 1e-3, 1e-3))
    corners = corners_of(motion, 0)
    assert len(corners) == 3
    for corner in corners:
        closest = np.hypot(*(rows[:, :2] - corner["vertex"]).T).min()
        # Samples are 0.5 mm apart along the path: the closest one is within 1e-6 m of the apex.
        assert closest <= corner["deviation"] + 1e-6
        assert closest >= corner["deviation"] - 1e-12
        apex = motion.sample(np.array([corner["knots"][1]]))[0, :2]
        assert math.dist(apex, corner["vertex"]) == pytest.approx(corner["deviation"], abs=1e-11)
    assert motion.final_pose()[:2] == pytest.approx(CORNERS[-1], abs=1e-12)
    assert motion.final_pose()[2] == pytest.approx(-math.pi / 2, abs=1e-12)
    assert rows[-1, :2] == pytest.approx(CORNERS[-1], abs=1e-12)


def test_corner_heading_turns_by_exactly_the_corner_angle():
    motion, index = mixed_chain()
    for corner in corners_of(motion, index):
        t_in, t_apex, t_out = corner["knots"]
        psi_in, psi_apex, psi_out = motion.sample(np.array([t_in, t_apex, t_out]))[:, PSI]
        assert psi_out - psi_in == pytest.approx(corner["turn"], abs=1e-9)
        assert psi_apex - psi_in == pytest.approx(corner["turn"] / 2, abs=1e-9)
    # The whole primitive: pivot onto the first segment, then the corners' turns, never
    # re-wrapped.
    begin, end = motion.spans[index]
    psi_begin, psi_end = motion.sample(np.array([begin, end]))[:, PSI]
    start = motion.sample(np.array([begin]))[0, :2]
    first = motion.primitives[index].points[0]
    heading_in = math.atan2(first[1] - start[1], first[0] - start[0])
    pivot = math.atan2(math.sin(heading_in - psi_begin), math.cos(heading_in - psi_begin))
    total = sum(c["turn"] for c in corners_of(motion, index))
    assert psi_end == pytest.approx(psi_begin + pivot + total, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    turn=st.floats(-3.1, 3.1).filter(lambda d: abs(d) > 1e-3),
    ell=st.floats(0.2, 5.0),
)
def test_corner_joins_both_segments_tangentially(turn, ell):
    """The corner leaves the first segment and joins the second at the tangent length."""
    tangent, _ = smooth_corner(turn, ell)
    leg = tangent + 1.0
    vertex = np.array([leg, 0.0])
    unit_out = np.array([math.cos(turn), math.sin(turn)])
    motion = PathMotion([Waypoints([tuple(vertex), tuple(vertex + leg * unit_out)], ell)])
    begin, end = motion.spans[-1]
    s_in = leg - tangent
    # Just before the corner's end the path already lies on the second segment's line: the
    # curvature and its first two derivatives vanish there (offset ~ (δ/ℓ)⁶ ℓ, < 1e-15 m).
    t = np.linspace(time_at(motion, s_in + 2 * ell - 1e-3 * ell, begin, end), end, 201)
    rows = motion.sample(t)
    rel = rows[:, :2] - vertex
    off_line = rel[:, 0] * unit_out[1] - rel[:, 1] * unit_out[0]
    assert np.abs(off_line).max() < 1e-12 * max(1.0, ell)
    assert np.abs(rows[:, PSI] - rows[-1, PSI]).max() < 1e-9
    assert rows[-1, PSI] == pytest.approx(turn, abs=1e-12)
    assert rows[-1, :2] == pytest.approx(vertex + leg * unit_out, abs=1e-12)


def test_smooth_corner_matches_adaptive_quadrature():
    """The 16-point Gauss–Legendre apex against scipy's adaptive quadrature (~1e-15)."""

    def heading(u, turn):
        return turn * u**4 * (2.5 - 3.0 * u + u * u)

    worst = 0.0
    for turn in (1e-3, 0.3, 1.0, math.pi / 2, 2.5, 3.1):
        for ell in (0.1, 1.0, 3.0, 10.0):
            x = ell * quad(lambda u, d=turn: math.cos(heading(u, d)), 0, 1, epsabs=1e-15)[0]
            y = ell * quad(lambda u, d=turn: math.sin(heading(u, d)), 0, 1, epsabs=1e-15)[0]
            half = turn / 2
            tangent, deviation = smooth_corner(turn, ell)
            worst = max(
                worst,
                abs(tangent - (x + y * math.tan(half))) / ell,
                abs(deviation - y / math.cos(half)) / ell,
            )
            assert smooth_corner(-turn, ell) == (tangent, deviation)
    assert worst < 1e-13
    assert clothoid_corner is smooth_corner  # the former name still works


def test_waypoints_curvature_and_its_derivative_are_continuous():
    ell = 1.5
    motion = PathMotion([Waypoints(CORNERS, corner_length=ell)])
    dt = 1e-4
    rows = motion.sample(np.arange(0.0, motion.duration, dt))
    speed = np.hypot(rows[:, VX], rows[:, VY])
    moving = speed > 0.05
    rows = rows[moving]
    speed, kappa, dkappa = path_curvature(rows)
    geometric = (rows[:, VX] * rows[:, AY] - rows[:, VY] * rows[:, AX]) / speed**3
    assert kappa == pytest.approx(geometric, abs=1e-9)
    tangent = np.arctan2(rows[:, VY], rows[:, VX])
    assert np.abs(np.angle(np.exp(1j * (tangent - rows[:, PSI])))).max() < 1e-9
    # Curvature rises to Δ/ℓ and κ' to (15/8) Δ/ℓ², both continuous (steps ~ ds = 5e-5 m).
    assert abs(kappa).max() == pytest.approx(math.pi / 2 / ell, rel=1e-6)
    assert abs(dkappa).max() == pytest.approx(15 / 8 * (math.pi / 2) / ell**2, rel=1e-6)
    assert np.abs(np.diff(kappa)).max() < 1e-4
    assert np.abs(np.diff(dkappa)).max() < 1e-3
    # At the corners' ends and apex κ' is 0 (and κ is 0 at the ends, Δ/ℓ at the apex).
    for corner in corners_of(motion, 0):
        knots = motion.sample(np.array(corner["knots"]))
        _, k, dk = path_curvature(knots)
        assert k == pytest.approx([0.0, corner["turn"] / ell, 0.0], abs=1e-9)
        assert dk == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_corners_keep_speed_and_report_lateral_acceleration():
    motion = PathMotion([Waypoints(CORNERS, corner_length=1.5)])
    rows = motion.sample(np.arange(0.0, motion.duration, 1e-3))
    speed = np.hypot(rows[:, VX], rows[:, VY])
    lateral = np.abs(rows[:, VX] * rows[:, AY] - rows[:, VY] * rows[:, AX]) / np.maximum(
        speed, 1e-9
    )
    assert speed[(speed > 0)].size and speed[len(speed) // 2] == pytest.approx(0.5)
    assert lateral.max() <= motion.lateral_accel_bound + 1e-12
    # Corners are passed at cruise speed: the bound V² κ_max is attained (and exceeds max_accel).
    assert lateral.max() == pytest.approx(0.5**2 * (math.pi / 2) / 1.5, rel=1e-3)
    assert motion.lateral_accel_bound > motion.max_accel


def test_misaligned_waypoints_pivot_in_place_first():
    motion = PathMotion([Waypoints([(0.0, 4.0)])])
    begin, end = motion.spans[0]
    t = np.linspace(begin, end, 20001)
    rows = motion.sample(t)
    pivoting = rows[:, PSI] < math.pi / 2 - 1e-12
    assert pivoting.any() and not pivoting.all()
    assert np.all(rows[pivoting, :2] == 0.0)
    assert np.all(rows[pivoting, VX : AY + 1] == 0.0)
    assert rows[pivoting, PSI_DOT].max() <= motion.pivot_rate + 1e-12
    assert np.abs(rows[pivoting, PSI_DDOT]).max() <= motion.pivot_accel + 1e-12
    assert motion.final_pose() == pytest.approx((0.0, 4.0, math.pi / 2), abs=1e-12)
    assert motion.length == pytest.approx(4.0)


def test_collinear_waypoints_need_no_corner():
    motion = PathMotion([Waypoints([(2.0, 0.0), (5.0, 0.0)], corner_length=10.0)])
    assert motion.final_pose() == (5.0, 0.0, 0.0)
    assert motion.lateral_accel_bound == 0.0


# --------------------------------------------------------------------------------------------
# Other motions, sampling, table


def test_stationary():
    motion = Stationary(1.0, -2.0, 0.4)
    rows = motion.sample(np.array([-5.0, 0.0, 3.0, np.inf]))
    assert rows.shape == (4, 9)
    assert np.all(rows == [1.0, -2.0, 0, 0, 0, 0, 0.4, 0, 0])
    assert motion.duration == 0.0 and motion.length == 0.0
    assert motion.final_pose() == (1.0, -2.0, 0.4)
    assert isinstance(motion, Motion)


def test_constant_velocity():
    motion = ConstantVelocity(1.0, 2.0, 0.3, velocity=(0.5, -0.25))
    t = np.array([-1.0, 0.0, 2.0, 10.0])
    rows = motion.sample(t)
    assert rows[1:, PX].tolist() == [1.0, 2.0, 6.0]
    assert rows[1:, PY].tolist() == [2.0, 1.5, -0.5]
    assert np.all(rows[2:, VX] == 0.5) and np.all(rows[2:, VY] == -0.25)
    assert np.all(rows[:, [AX, AY, PSI_DOT, PSI_DDOT]] == 0.0)
    assert np.all(rows[:, PSI] == 0.3)
    assert rows[0].tolist() == [1.0, 2.0, 0, 0, 0, 0, 0.3, 0, 0]  # before t = 0: at rest
    assert motion.duration == math.inf and motion.length == math.inf
    assert motion.final_pose() == (math.inf, -math.inf, 0.3)
    assert ConstantVelocity(0.0, 0.0, 0.0, (0.0, 0.0)).length == 0.0
    assert isinstance(motion, Motion)


def test_sample_before_start_and_after_end():
    motion = PathMotion([Forward(2.0), TurnLeft(1.0)], start=(1.0, 1.0, 0.5))
    rows = motion.sample(np.array([-10.0, -np.inf, motion.duration + 1.0, np.inf]))
    assert rows[0].tolist() == [1.0, 1.0, 0, 0, 0, 0, 0.5, 0, 0]
    assert rows[1].tolist() == rows[0].tolist()
    x, y, psi = motion.final_pose()
    assert rows[2].tolist() == [x, y, 0, 0, 0, 0, psi, 0, 0]
    assert rows[3].tolist() == rows[2].tolist()


def test_sample_order_does_not_matter():
    motion = mixed_chain()[0]
    t = np.random.default_rng(0).uniform(-1.0, motion.duration + 1.0, 500)
    order = np.argsort(t)
    assert np.array_equal(motion.sample(t)[order], motion.sample(t[order]))


def test_travelled_is_monotone_and_ends_at_length():
    motion = mixed_chain()[0]
    t = np.linspace(-1.0, motion.duration + 1.0, 5001)
    covered = motion.travelled(t)
    assert covered[0] == 0.0 and covered[-1] == pytest.approx(motion.length)
    assert np.all(np.diff(covered) >= -1e-12)


def test_frame_table():
    motion = mixed_chain()[0]
    table = frame_table(motion, dt=0.01, n_steps=500)
    assert table.shape == (501, 9) and table.dtype == np.float64
    assert table.flags.c_contiguous
    assert np.array_equal(table, motion.sample(np.arange(501) * 0.01))
    assert len(FRAME_COLUMNS) == 9 and FRAME_COLUMNS[6] == "psi"


def _every_motion():
    from formationlab.catalogue import get_scenario, scenario_names
    from formationlab.compiled import motion_of

    for name in scenario_names():
        sc = get_scenario(name)
        yield name, motion_of(sc), sc.compile().timing


@pytest.mark.parametrize("stretch", [1, 7])
def test_frame_table_past_the_motion_repeats_its_sampled_rest(stretch):
    # frame_table samples a motion up to two steps past its duration and repeats that row;
    # every step sampled instead must give the same bits (a run of any length, from every
    # motion of the catalogue: paths, waits, constant velocities, rest)
    mixed = mixed_chain()[0]
    cases = [*_every_motion(), ("mixed", mixed, None), ("rest", Stationary(1.0, 2.0, 0.3), None)]
    assert any(math.isfinite(m.duration) and m.duration > 0 for _, m, _ in cases)
    for name, motion, timing in cases:
        dt = 0.01 if timing is None else timing.dt
        n = stretch * (round(motion.duration / dt) + 40 if timing is None else timing.n_steps)
        table = frame_table(motion, dt, n)
        sampled = motion.sample(np.arange(n + 1, dtype=np.float64) * dt)
        assert table.tobytes() == sampled.tobytes(), name


def test_frame_table_of_a_long_run_costs_its_motion_not_its_length():
    # a 50-s path in a 2 000-s run: of 2·10⁶ steps, the 5·10⁴ that move are sampled (a
    # 20 000-s run took 12 s to sample every step)
    motion = PathMotion([Forward(24.0)], cruise_speed=0.5, max_accel=0.25)
    calls = []

    class Counted:
        duration = motion.duration

        def sample(self, t):
            calls.append(len(t))
            return motion.sample(t)

    table = frame_table(Counted(), 0.001, 2_000_000)
    assert table.shape == (2_000_001, 9)
    assert calls == [math.ceil(motion.duration / 0.001) + 3]
    assert np.array_equal(table[-1], motion.sample(np.array([2_000.0]))[0])


def test_mappings_build_primitives():
    motion = PathMotion(
        [
            {"kind": "forward", "distance": 2},
            {"kind": "turn_left", "radius": 1, "angle_deg": 90},
            {"kind": "waypoints", "points": [[1, 6]], "corner_length": 0.5},
        ]
    )
    assert motion.primitives[:2] == (Forward(2.0), TurnLeft(1.0))
    assert motion.final_pose() == pytest.approx((1.0, 6.0, math.atan2(5.0, -2.0)), abs=1e-12)
    assert set(primitive_kinds()) == {
        "forward",
        "backward",
        "turn_left",
        "turn_right",
        "waypoints",
        "wait",
    }
    assert make_primitive(Wait(1.0)) == Wait(1.0)


# --------------------------------------------------------------------------------------------
# Equivariance

LOCAL_WAYPOINTS = [(6.0, 2.0), (10.0, 8.0), (16.0, 6.0)]


@settings(max_examples=40, deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
    tail=st.lists(primitive_strategy, min_size=0, max_size=3),
)
def test_rigid_motion_of_start_moves_the_whole_path(angle, shift, tail):
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved_points = [tuple(rot @ p + shift) for p in LOCAL_WAYPOINTS]
    base = PathMotion([Waypoints(LOCAL_WAYPOINTS, corner_length=0.5), *tail])
    moved = PathMotion([Waypoints(moved_points, corner_length=0.5), *tail], start=(*shift, angle))
    assert moved.duration == pytest.approx(base.duration, rel=1e-12)
    t = np.linspace(-1.0, base.duration + 1.0, 1001)
    a, b = base.sample(t), moved.sample(t)
    for cols in ((PX, PY), (VX, VY), (AX, AY)):
        expected = a[:, cols] @ rot.T + (shift if cols == (PX, PY) else 0.0)
        assert b[:, cols] == pytest.approx(expected, abs=1e-9)
    assert b[:, PSI] == pytest.approx(a[:, PSI] + angle, abs=1e-9)
    assert b[:, PSI_DOT:] == pytest.approx(a[:, PSI_DOT:], abs=1e-9)


# --------------------------------------------------------------------------------------------
# Errors

ERROR_CASES = [
    (lambda: Forward(0.0), "Forward.distance: got 0.0", "zero-length"),
    (lambda: Forward(-1.0), "Forward.distance: got -1.0", "> 0 m"),
    (lambda: Forward(math.inf), "Forward.distance: got inf", "finite"),
    (lambda: Forward(math.nan), "Forward.distance: got nan", "finite"),
    (lambda: Forward("3"), "Forward.distance: got '3'", "distance"),
    (lambda: Backward(0.0), "Backward.distance: got 0.0", "zero-length"),
    (lambda: TurnLeft(0.0), "TurnLeft.radius: got 0.0", "radius > 0 m"),
    (lambda: TurnRight(-2.0), "TurnRight.radius: got -2.0", "radius > 0 m"),
    (lambda: TurnLeft(1.0, 0.0), "TurnLeft.angle_deg: got 0.0", "(0, 360]"),
    (lambda: TurnLeft(1.0, -30.0), "TurnLeft.angle_deg: got -30.0", "(0, 360]"),
    (lambda: TurnRight(1.0, 361.0), "TurnRight.angle_deg: got 361.0", "(0, 360]"),
    (lambda: Wait(0.0), "Wait.duration: got 0.0", "> 0 s"),
    (lambda: Waypoints([]), "Waypoints.points: got []", "at least one"),
    (
        lambda: Waypoints([(1.0, 2.0), (1.0, 2.0)]),
        "Waypoints.points[1]: got (1.0, 2.0)",
        "points[0]",
    ),
    (lambda: Waypoints([(1.0, math.nan)]), "Waypoints.points[0]", "finite"),
    (lambda: Waypoints([(1.0, 1.0)], corner_length=0.0), "Waypoints.corner_length: got 0.0", "> 0"),
    (lambda: PathMotion([]), "motion: got []", "at least one motion primitive"),
    (lambda: PathMotion([Forward(1.0)], cruise_speed=0.0), "cruise_speed: got 0.0", "> 0 m/s"),
    (lambda: PathMotion([Forward(1.0)], max_accel=-1.0), "max_accel: got -1.0", "> 0 m/s²"),
    (lambda: PathMotion([Forward(1.0)], start=(0.0, 0.0)), "start: got (0.0, 0.0)", "pose"),
    (
        lambda: PathMotion([Forward(1.0), Waypoints([(1.0, 0.0)])]),
        "motion[2].points[0]: got (1.0, 0.0)",
        "current position",
    ),
    (
        lambda: PathMotion([Waypoints([(2.0, 0.0), (2.0, 1.0)], corner_length=2.0)]),
        "motion[1].corner_length: got 2.0",
        "fit on the segment",
    ),
    (
        lambda: PathMotion([Wait(1.0), Waypoints([(5.0, 0.0), (1.0, 0.0)])]),
        "motion[2].points[1]: got (1.0, 0.0)",
        "180°",
    ),
    (
        lambda: PathMotion(
            [{"kind": "forward", "distance": 1}, {"kind": "forward", "distance": 0}]
        ),
        "motion[2].distance: got 0",
        "zero-length",
    ),
    (lambda: PathMotion([{"kind": "fowrard", "distance": 1}]), "motion[1].kind", "'forward'"),
    (lambda: PathMotion([{"kind": "forward", "distnce": 1}]), "motion[1].distnce", "distance"),
    (lambda: PathMotion([{"kind": "forward"}]), "motion[1].distance", "required"),
    (lambda: PathMotion([3.0]), "motion[1]: got 3.0", "motion primitive"),
    (
        lambda: PathMotion([{"kind": "turn_left", "radius": -1}], field="reference.motion"),
        "reference.motion[1].radius: got -1",
        "radius",
    ),
    (
        lambda: PathMotion([Forward(1.0)], cruise_speed=-1, field="reference.motion"),
        "reference.cruise_speed: got -1",
        "speed",
    ),
    (lambda: ConstantVelocity(0, 0, 0, (1.0, math.nan)), "motion.velocity", "velocity"),
    (lambda: Stationary(math.inf), "motion.x: got inf", "finite"),
    (lambda: frame_table(Stationary(), dt=0.0, n_steps=3), "dt: got 0.0", "> 0 s"),
    (lambda: frame_table(Stationary(), dt=0.1, n_steps=-1), "n_steps: got -1", "≥ 0"),
    (lambda: Stationary().sample(np.array([0.0, math.nan])), "t:", "NaN"),
]


@pytest.mark.parametrize(("build", "starts", "mentions"), ERROR_CASES)
def test_errors_name_the_field_and_value(build, starts, mentions):
    with pytest.raises(ConfigError) as info:
        build()
    message = str(info.value)
    assert message.startswith(starts), message
    assert mentions in message, message
    assert "\n" not in message


# --------------------------------------------------------------------------------------------
# Registry of path primitives and the typed schema of motion.path


@dataclass(frozen=True)
class Sidestep(Primitive):
    """Straight sideways, the heading kept (positive offsets to the left)."""

    kind: ClassVar[str] = "sidestep"
    offset: float = parameter("m", "distance to the left (negative: to the right)")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.offset) and self.offset != 0.0):
            raise ConfigError("Sidestep.offset", self.offset, "a finite offset ≠ 0 m")

    def phases(self, pose: Pose, limits: Limits, field: str) -> list[Phase]:
        x, y, psi = pose
        side = psi + math.copysign(math.pi / 2, self.offset)
        return [travel([Piece(abs(self.offset), x, y, side)], limits, heading=psi)]


@pytest.fixture
def sidestep(monkeypatch: pytest.MonkeyPatch) -> type[Sidestep]:
    """Sidestep registered for one test; the registry is put back afterwards."""
    monkeypatch.setattr(PRIMITIVES, "_items", dict(PRIMITIVES.items()))
    return register_primitive(Sidestep)


def test_registered_primitive_runs_through_frame_table(sidestep):
    path = [{"kind": "forward", "distance": 2.0}, {"kind": "sidestep", "offset": -1.5}]
    motion = PathMotion(path, start=(1.0, 1.0, math.pi / 2))
    assert motion.primitives[1] == Sidestep(-1.5)
    assert motion.final_pose() == pytest.approx((2.5, 3.0, math.pi / 2), abs=1e-12)
    table = frame_table(motion, dt=0.01, n_steps=round(motion.duration / 0.01) + 10)
    begin = motion.spans[1][0]
    side = table[np.arange(len(table)) * 0.01 > begin]
    assert np.all(side[:, 6] == math.pi / 2) and np.all(side[:, 7:] == 0.0)  # heading kept
    assert np.all(side[:, 2] >= 0.0) and np.abs(side[:, 3]).max() < 1e-15  # moving along +x
    assert side[:, 2].max() > 0.3
    assert table[-1, :2] == pytest.approx([2.5, 3.0], abs=1e-12)
    # the same as the instance, built without the registry
    direct = PathMotion([Forward(2.0), Sidestep(-1.5)], start=(1.0, 1.0, math.pi / 2))
    assert np.array_equal(table, frame_table(direct, 0.01, len(table) - 1))


def test_registered_primitive_in_a_scenario_its_schema_and_docs(sidestep):
    from formationlab.scenario import Scenario, ScenarioError, parse_scenario
    from formationlab.schema_docs import primitive_reference

    data = {"motion": {"kind": "path", "path": [{"kind": "sidestep", "offset": 3}]}}
    assert parse_scenario(data).motion.path == [{"kind": "sidestep", "offset": 3}]
    data["motion"]["path"][0]["offset"] = 0
    with pytest.raises(ScenarioError, match=r"^motion\.path\[1\]\.offset: got 0, expected a fin"):
        parse_scenario(data)
    schema = Scenario.model_json_schema()
    refs = [v["$ref"] for v in schema["$defs"]["Motion"]["properties"]["path"]["items"]["oneOf"]]
    assert "#/$defs/Sidestep" in refs and len(refs) == len(PRIMITIVES)
    offset = schema["$defs"]["Sidestep"]["properties"]["offset"]
    assert offset["description"] == "distance to the left (negative: to the right) [m]"
    heading = "### `sidestep` — Straight sideways, the heading kept (positive offsets to the left)."
    assert heading in primitive_reference()


def test_registering_a_taken_kind_fails(sidestep):
    with pytest.raises(DuplicateNameError, match="path primitive 'sidestep' is already"):
        register_primitive(Sidestep)

    @dataclass(frozen=True)
    class OtherForward(Forward):
        pass

    with pytest.raises(DuplicateNameError, match="'forward'"):
        register_primitive(OtherForward)
    assert PRIMITIVES.get("forward") is Forward


def test_only_complete_declared_primitives_register(monkeypatch):
    monkeypatch.setattr(PRIMITIVES, "_items", dict(PRIMITIVES.items()))

    @dataclass(frozen=True)
    class Undeclared(Primitive):
        kind: ClassVar[str] = "undeclared"
        distance: float = 1.0

        def phases(self, pose, limits, field):
            return Forward(self.distance).phases(pose, limits, field)

    @dataclass(frozen=True)
    class Abstract(Primitive):
        kind: ClassVar[str] = "abstract"

    @dataclass(frozen=True)
    class Nameless(Sidestep):
        kind: ClassVar[str] = "no name"

    for cls, message in [
        (Undeclared, "Undeclared.distance: declare every field"),
        (Abstract, "implement phases"),
        (Nameless, "an identifier"),
        (dict, "subclassing Primitive"),
    ]:
        with pytest.raises(TypeError, match=message):
            register_primitive(cls)
    assert "undeclared" not in PRIMITIVES and "abstract" not in PRIMITIVES


def test_unknown_kind_is_an_unknown_name_with_did_you_mean():
    with pytest.raises(UnknownNameError) as info:
        make_primitive({"kind": "trun_left", "radius": 1}, "motion.path[3]")
    assert str(info.value).startswith("motion.path[3].kind: got 'trun_left', expected one of")
    assert "did you mean 'turn_left'" in str(info.value)
    assert info.value.choices == sorted(PRIMITIVES)


RADIUS = ("radius", "m", None, {"gt": 0})
ANGLE = ("angle_deg", "°", 90.0, {"gt": 0, "le": 360})
# kind: [(name, unit, default or None if required, bounds)], in registration order
DECLARED = {
    "forward": [("distance", "m", None, {"gt": 0})],
    "backward": [("distance", "m", None, {"gt": 0})],
    "turn_left": [RADIUS, ANGLE],
    "turn_right": [RADIUS, ANGLE],
    "waypoints": [("points", "m", None, {"min_length": 1}), ("corner_length", "m", 1.0, {"gt": 0})],
    "wait": [("duration", "s", None, {"gt": 0})],
}


def test_builtin_primitives_declare_their_parameters():
    assert list(PRIMITIVES) == list(DECLARED)
    for kind, expected in DECLARED.items():
        params = primitive_parameters(kind)
        names = [f.name for f in dataclasses.fields(PRIMITIVES.get(kind))]
        assert [p.name for p in params] == names
        got = [(p.name, p.unit, None if p.required else p.default, dict(p.bounds)) for p in params]
        assert got == expected
        assert all(p.meaning for p in params)


# A valid value of every required parameter, and the values around each declared bound.
VALID = {"distance": 2.0, "radius": 1.0, "duration": 1.0, "points": [(3.0, 1.0)]}
AROUND = {"gt": lambda b: [(b, False), (b + 1e-9, True), (b - 1.0, False)],
          "le": lambda b: [(b, True), (b + 1e-9, False)],
          "min_length": lambda b: [([], False), ([(3.0, 1.0)], True)]}  # fmt: skip


@pytest.mark.parametrize("kind", list(DECLARED))
def test_declared_bounds_are_what_the_primitive_accepts(kind):
    model = primitive_model(kind)
    required = {p.name: VALID[p.name] for p in primitive_parameters(kind) if p.required}
    base = {"kind": kind, **required}
    for p in primitive_parameters(kind):
        for bound, value in p.bounds.items():
            for trial, ok in AROUND[bound](value):
                spec = {**base, p.name: trial}
                try:
                    make_primitive(spec)
                    built = True
                except ConfigError:
                    built = False
                try:
                    model.model_validate(spec)
                    validated = True
                except ValidationError:
                    validated = False
                assert built == validated == ok, (spec, built, validated)


def test_path_schema_documents_every_primitive_with_units():
    from formationlab.scenario import Scenario

    schema = Scenario.model_json_schema()
    path = schema["$defs"]["Motion"]["properties"]["path"]
    assert path["type"] == "array" and path["items"]["discriminator"]["propertyName"] == "kind"
    assert set(path["items"]["discriminator"]["mapping"]) == set(PRIMITIVES)
    for kind, cls in PRIMITIVES.items():
        entry = schema["$defs"][cls.__name__]
        assert entry["properties"]["kind"]["const"] == kind
        assert entry["additionalProperties"] is False
        for p in primitive_parameters(kind):
            assert entry["properties"][p.name]["description"].endswith(f"[{p.unit}]")
            assert (p.name in entry.get("required", [])) == p.required
    turn = schema["$defs"]["TurnLeft"]["properties"]["angle_deg"]
    assert (turn["exclusiveMinimum"], turn["maximum"], turn["default"]) == (0, 360, 90.0)


def test_every_bad_path_item_is_reported_with_the_other_errors():
    from formationlab.scenario import ScenarioError, parse_scenario

    path = [{"kind": "forward", "distance": 0}, {"kind": "wait", "duration": 1}, {"kind": "wat"}]
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"robots": [{"m": -1.0}, {}], "motion": {"kind": "path", "path": path}})
    fields = [e.field for e in info.value.errors]
    assert fields == ["robots[1].m", "motion.path[1].distance", "motion.path[3].kind"]
    assert "(a zero-length path cannot be traversed; use Wait to stay in place)" in str(info.value)
    assert "did you mean 'wait'" in str(info.value)


def test_the_documented_path_example_is_a_valid_path():
    from formationlab.schema_docs import PATH_EXAMPLE

    motion = yaml.safe_load(PATH_EXAMPLE)["motion"]
    path = PathMotion(motion["path"], cruise_speed=motion["cruise_speed"])
    assert [type(p) for p in path.primitives] == [Forward, TurnLeft, Wait, Waypoints]
