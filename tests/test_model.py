"""Behaviour of formationlab.models.unicycle: the unicycle (Eq. 1), the hand point and its
linearization (Eq. 2), and the compiled RK4 step the engine integrates with.

The checks are not circular: ``hand_velocity`` and ``hand_acceleration`` are first shown to be
the time derivatives of ``hand_point`` and ``hand_velocity`` along ``dynamics`` (finite
differences), and only then is ``ḧ = ν`` checked through ``hand_acceleration``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from formationlab.models import unicycle as model

EPS = np.finfo(float).eps


def random_params(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """Masses, inertias (log-uniform) and hand distances L with both signs, |L| ∈ [0.05, 2]."""
    m = 10.0 ** rng.uniform(-1.0, 2.0, n)
    J = 10.0 ** rng.uniform(-2.0, 1.0, n)
    L = rng.uniform(0.05, 2.0, n) * rng.choice([-1.0, 1.0], n)
    return m, J, L


def random_states(
    rng: np.random.Generator, n: int, pos: float = 100.0, v: float = 10.0, w: float = 10.0
) -> np.ndarray:
    s = np.empty((n, 5))
    s[:, 0:2] = rng.uniform(-pos, pos, (n, 2))
    s[:, 2] = rng.uniform(-50.0, 50.0, n)  # headings are never wrapped: test large ones
    s[:, 3] = rng.uniform(-v, v, n)
    s[:, 4] = rng.uniform(-w, w, n)
    return s


def five_point_derivative(g, eps: float) -> np.ndarray:
    """g'(0) ≈ [g(−2ε) − 8g(−ε) + 8g(ε) − g(2ε)] / 12ε, truncation error ε⁴|g⁽⁵⁾|/30."""
    return (g(-2 * eps) - 8 * g(-eps) + 8 * g(eps) - g(2 * eps)) / (12 * eps)


# --------------------------------------------------------------------------- hand point


def test_dynamics_is_equation_1():
    s = np.array([1.0, -2.0, 0.3, 0.7, -0.4])
    got = model.dynamics(s, 3.0, -0.5, 2.0, 0.25)
    want = [0.7 * np.cos(0.3), 0.7 * np.sin(0.3), -0.4, 1.5, -2.0]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_hand_velocity_is_time_derivative_of_hand_point():
    """ḣ = (∂h/∂s)·ṡ, checked by differentiating g(ε) = h(s + ε ṡ) at ε = 0.

    g is x + εẋ + L cos(θ + εω) (and the sine for y), so |g⁽⁵⁾| ≤ |L||ω|⁵ ≤ 2·5⁵ ≈ 6e3 for the
    ranges drawn: with ε = 1e-3 the five-point truncation error is ≤ 1e-12·6e3/30 = 2e-10 and
    the rounding error ≈ 1.5·ε_mach·|g|/ε ≈ 1.5·2.2e-16·15/1e-3 = 5e-12. The tolerance 1e-8
    leaves a margin of 50 over that bound while any wrong sign or missing term of ḣ (order 1)
    fails by eight orders of magnitude.
    """
    rng = np.random.default_rng(11)
    n = 5000
    s = random_states(rng, n, pos=10.0, v=5.0, w=5.0)
    m, J, L = random_params(rng, n)
    F, tau = rng.uniform(-20.0, 20.0, n), rng.uniform(-5.0, 5.0, n)
    sdot = model.dynamics(s, F, tau, m, J)
    Lc = L[:, None]
    fd = five_point_derivative(lambda e: model.hand_point(s + e * sdot, Lc[:, 0]), 1e-3)
    hv = model.hand_velocity(s, L)
    assert hv.shape == (n, 2)
    np.testing.assert_allclose(hv, fd, rtol=0, atol=1e-8)
    # the formula of the paper's Eq. 2 (docs/models.md), written out
    th, v, w = s[:, 2], s[:, 3], s[:, 4]
    want = np.stack([v * np.cos(th) - L * w * np.sin(th), v * np.sin(th) + L * w * np.cos(th)], -1)
    np.testing.assert_allclose(hv, want, rtol=0, atol=1e-12)


def test_hand_acceleration_is_time_derivative_of_hand_velocity():
    """ḧ = (∂ḣ/∂s)·ṡ with (F, τ) held, by the same five-point stencil on g(ε) = ḣ(s + ε ṡ).

    Along that line g = (v + εa) cos(θ + εω) − L(ω + εα) sin(θ + εω) (and similarly for y);
    by Leibniz |g⁽⁵⁾| ≤ ω⁴(|ω||v| + 5|a|) + |L|ω⁴(ω² + 5|α|) ≤ 81·24 + 2·81·24 ≈ 5.8e3 with
    |ω|, |v|, |a|, |α| ≤ 3 and |L| ≤ 2: truncation ≤ 2e-10 at ε = 1e-3, rounding ≈ 1e-12, so
    1e-8 again has a margin of 50.
    """
    rng = np.random.default_rng(12)
    n = 5000
    s = random_states(rng, n, pos=10.0, v=3.0, w=3.0)
    m, J, L = random_params(rng, n)
    F = m * rng.uniform(-3.0, 3.0, n)
    tau = J * rng.uniform(-3.0, 3.0, n)
    sdot = model.dynamics(s, F, tau, m, J)
    fd = five_point_derivative(lambda e: model.hand_velocity(s + e * sdot, L), 1e-3)
    ha = model.hand_acceleration(s, F, tau, m, J, L)
    np.testing.assert_allclose(ha, fd, rtol=0, atol=1e-8)


def test_linearizing_inputs_give_hand_acceleration_nu():
    """ḧ = ν to 1e-9·(|ν| + 1) on 20 000 random states, parameters (L of both signs) and ν."""
    rng = np.random.default_rng(13)
    n = 20_000
    s = random_states(rng, n)
    m, J, L = random_params(rng, n)
    nu = rng.uniform(-100.0, 100.0, (n, 2)) * 10.0 ** rng.uniform(-6.0, 0.0, (n, 1))
    F, tau = model.linearizing_inputs(s, nu, m, J, L)
    ha = model.hand_acceleration(s, F, tau, m, J, L)
    err = np.abs(ha - nu).max(axis=1)
    assert np.all(err <= 1e-9 * (np.abs(nu).max(axis=1) + 1.0))
    # and the inputs are the closed form of Eq. 2 (not just any solution)
    th, v, w = s[:, 2], s[:, 3], s[:, 4]
    c, sn = np.cos(th), np.sin(th)
    np.testing.assert_allclose(F, m * (nu[:, 0] * c + nu[:, 1] * sn + L * w**2), rtol=1e-12)
    np.testing.assert_allclose(tau, (J / L) * (-nu[:, 0] * sn + nu[:, 1] * c - v * w), rtol=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    state=st.tuples(
        st.floats(-1e3, 1e3),
        st.floats(-1e3, 1e3),
        st.floats(-1e3, 1e3),
        st.floats(-50.0, 50.0),
        st.floats(-50.0, 50.0),
    ),
    nu=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
    m=st.floats(1e-2, 1e3),
    J=st.floats(1e-3, 1e2),
    L=st.one_of(st.floats(1e-2, 10.0), st.floats(-10.0, -1e-2)),
)
def test_linearization_exact_hypothesis(state, nu, m, J, L):
    s = np.array(state)
    nu = np.array(nu)
    F, tau = model.linearizing_inputs(s, nu, m, J, L)
    ha = model.hand_acceleration(s, F, tau, m, J, L)
    # the only error is rounding in the cancellation of Lω² and vω (≤ 10·50² = 2.5e4)
    assert np.all(np.abs(ha - nu) <= 1e-9 * (np.abs(nu).max() + 1.0))
    # the compiled version the engine runs agrees
    u = np.zeros((1, 5))
    par = np.array([[m, J, L, np.inf, np.inf, m, J, L]])  # the inversion assumes the true m, J, L
    model.unicycle_actuate(par, s[None].copy(), nu[None].copy(), u, 0, 1)
    assert u[0, 0] == pytest.approx(float(F), rel=1e-13, abs=1e-9)
    assert u[0, 1] == pytest.approx(float(tau), rel=1e-13, abs=1e-9)
    assert u[0, 4] == 0.0  # no limit, nothing saturated


def test_robot_from_hand_inverts_hand_point():
    rng = np.random.default_rng(14)
    s = random_states(rng, 1000)
    _, _, L = random_params(rng, 1000)
    xy = model.robot_from_hand(model.hand_point(s, L), s[:, 2], L)
    np.testing.assert_allclose(xy, s[:, :2], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- RK4


def textbook_rk4(s: np.ndarray, F, tau, m, J, h) -> np.ndarray:
    """Generic classical RK4 of model.dynamics (vectorised over samples)."""
    k1 = model.dynamics(s, F, tau, m, J)
    k2 = model.dynamics(s + 0.5 * h[:, None] * k1, F, tau, m, J)
    k3 = model.dynamics(s + 0.5 * h[:, None] * k2, F, tau, m, J)
    k4 = model.dynamics(s + h[:, None] * k3, F, tau, m, J)
    return s + h[:, None] / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_rk4_step_is_textbook_rk4():
    """Both branches of the stage headings: |ω h/2| ≤ 0.05 (Taylor) and above (libm)."""
    rng = np.random.default_rng(15)
    n = 4000
    s = random_states(rng, n)
    h = rng.choice([1e-4, 1e-3, 1e-2, 0.1, 0.5], n)
    # half the samples at the edge of the Taylor branch, |ω h / 2| ∈ [0.03, 0.05]
    edge = rng.random(n) < 0.5
    s[edge, 4] = rng.uniform(0.06, 0.1, edge.sum()) / h[edge] * rng.choice([-1, 1], edge.sum())
    s[edge, 4] = np.clip(s[edge, 4], -1e3, 1e3)
    m, J, _ = random_params(rng, n)
    F = m * rng.uniform(-10.0, 10.0, n)
    tau = J * rng.uniform(-10.0, 10.0, n)
    want = textbook_rk4(s, F, tau, m, J, h)
    got = np.array(
        [
            model.rk4_step(*s[k], F[k] / m[k], tau[k] / J[k], h[k])
            for k in range(n)  # the compiled scalar kernel, one robot-step at a time
        ]
    )
    assert np.all(np.abs(got - want) <= 1e-13 * (1.0 + np.abs(want)))
    # every stage-heading path was exercised: the three shifts are hω/2, h w₂/2 and h w₂
    w2 = s[:, 4] + 0.5 * h * tau / J
    shifts = np.abs(np.stack([0.5 * h * s[:, 4], 0.5 * h * w2, h * w2]))
    small = shifts <= 0.05
    assert small.mean() > 0.2 and (~small).mean() > 0.2
    near_edge = (shifts > 0.04) & small
    assert near_edge.sum() > 200


def test_rk4_step_velocity_and_heading_exact_for_held_inputs():
    """v, ω are linear and θ quadratic in time under held (F, τ): RK4 is exact for them."""
    x, y, th, v, w = 1.0, 2.0, 0.5, 0.3, -0.7
    acc, alpha, h = 0.9, 1.7, 0.37
    _, _, th1, v1, w1 = model.rk4_step(x, y, th, v, w, acc, alpha, h)
    assert v1 == pytest.approx(v + acc * h, abs=1e-15)
    assert w1 == pytest.approx(w + alpha * h, abs=1e-15)
    assert th1 == pytest.approx(th + w * h + 0.5 * alpha * h * h, abs=1e-15)


def test_rk4_step_is_fourth_order():
    """Halving h divides the global error at T = 2 s by 2⁴ = 16 (reference: DOP853 at 1e-13)."""
    rng = np.random.default_rng(16)
    for _ in range(4):
        s0 = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-3, 3), *rng.uniform(-1, 1, 2)])
        acc, alpha = rng.uniform(-1.0, 1.0, 2)
        T = 2.0

        def rhs(t, s, acc=acc, alpha=alpha):
            return model.dynamics(s, acc, alpha, 1.0, 1.0)

        ref = solve_ivp(rhs, (0.0, T), s0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
        errors = []
        for steps in (10, 20, 40, 80):
            h = T / steps
            s = tuple(s0)
            for _ in range(steps):
                s = model.rk4_step(*s, acc, alpha, h)
            errors.append(np.abs(np.array(s) - ref).max())
        ratios = np.array(errors[:-1]) / np.array(errors[1:])
        assert np.all((ratios > 13.0) & (ratios < 19.0)), ratios
        assert errors[-1] > 1e-11  # still far above the reference's own error


# --- the exact held tick (DESIGN §8) ---------------------------------------------------------


def _unicycle_par(m, J, exact: bool) -> np.ndarray:
    par = np.zeros((len(m), 9))
    par[:, model.P_M] = m
    par[:, model.P_J] = J
    par[:, model.P_L] = 0.5
    par[:, model.P_EXACT] = 1.0 if exact else 0.0
    return par


def _advance(par, s, acc, alpha, dt, steps):
    """The model's compiled advance from copies of ``s`` → (final states, every step's)."""
    n = len(s)
    u = np.zeros((n, 5))
    u[:, 0] = acc * par[:, model.P_M]
    u[:, 1] = alpha * par[:, model.P_J]
    out = np.ascontiguousarray(s.copy())
    trace = np.zeros((n, steps, 5))
    model.unicycle_advance(par, out, u, dt, steps, 0, n, trace)
    return out, trace


@pytest.mark.parametrize("period", [0.01, 0.05, 0.2])
def test_exact_tick_equals_rk4_at_a_hundredth_of_dt(period):
    """Every physics step of a held tick (dt = period/10, so latencies at dt resolution read
    the same solution) against RK4 at dt/100: x, y within 1e-12 m and θ within 1e-12 rad,
    including fast turns that cut the tick into several quadrature pieces. (v and ω are the
    closed form; the reference's thousand additions round them by ~1e-12 themselves.)"""
    rng = np.random.default_rng(21)
    n = 300
    s = random_states(rng, n)
    s[:, :2] = rng.uniform(-1.0, 1.0, (n, 2))  # positions O(1): the rounding of x is 1e-16
    s[: n // 3, 4] = rng.uniform(-30.0, 30.0, n // 3)  # turns of up to 6 rad per tick
    m, J, _ = random_params(rng, n)
    acc = rng.uniform(-5.0, 5.0, n)
    alpha = rng.uniform(-40.0, 40.0, n)
    dt, steps = period / 10, 10
    final, trace = _advance(_unicycle_par(m, J, True), s, acc, alpha, dt, steps)
    _, fine_trace = _advance(_unicycle_par(m, J, False), s, acc, alpha, dt / 100, 100 * steps)
    np.testing.assert_array_equal(final, trace[:, -1])
    worst = np.abs(trace - fine_trace[:, 99::100])[..., :3].max()
    assert worst < 1e-12, worst


def test_exact_tick_without_trace_is_the_same_solution():
    """One step of the whole tick (no latency: the engine keeps no trace) and ten traced steps
    give the same state to rounding; v, ω, θ are the closed form."""
    rng = np.random.default_rng(22)
    n = 200
    s = random_states(rng, n)
    m, J, _ = random_params(rng, n)
    acc = rng.uniform(-5.0, 5.0, n)
    alpha = rng.uniform(-40.0, 40.0, n)
    par = _unicycle_par(m, J, True)
    u = np.zeros((n, 5))
    u[:, 0], u[:, 1] = acc * m, alpha * J
    whole = np.ascontiguousarray(s.copy())
    model.unicycle_advance(par, whole, u, 0.001, 10, 0, n, np.zeros((n, 0, 5)))
    traced, _ = _advance(par, s, acc, alpha, 0.001, 10)
    assert np.abs(whole - traced).max() < 1e-12
    h = 0.01
    np.testing.assert_allclose(whole[:, 3], s[:, 3] + acc * h, rtol=0, atol=1e-14)
    np.testing.assert_allclose(whole[:, 4], s[:, 4] + alpha * h, rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        whole[:, 2], s[:, 2] + s[:, 4] * h + 0.5 * alpha * h * h, rtol=0, atol=1e-13
    )


def test_held_xy_is_exact_to_rounding_against_a_long_double_reference():
    """The quadrature's error per metre travelled is at rounding level (the number of nodes
    and the piece limits were chosen from this measurement: docs/models.md)."""
    from numpy.polynomial.legendre import leggauss

    x, w = (a.astype(np.longdouble) for a in leggauss(24))
    rng = np.random.default_rng(23)
    worst = 0.0
    for _ in range(200):
        th0, v0 = rng.uniform(-10, 10), rng.normal() * 2
        w0, acc, alpha = rng.normal() * 5, rng.normal() * 5, rng.normal() * 30
        T = rng.choice([0.001, 0.01, 0.1])
        edges = np.linspace(0, T, 65).astype(np.longdouble)
        ref = np.zeros(2, dtype=np.longdouble)
        for a, b in itertools.pairwise(edges):
            u = a + (b - a) * (x + 1) / 2
            th = th0 + w0 * u + np.longdouble(0.5) * alpha * u * u
            speed = v0 + acc * u
            parts = [np.sum(w * speed * np.cos(th)), np.sum(w * speed * np.sin(th))]
            ref += (b - a) / 2 * np.array(parts)
        dx, dy = model.held_xy(np.cos(th0), np.sin(th0), th0, v0, w0, acc, alpha, 0.0, T)
        travelled = abs(v0) * T + abs(acc) * T * T / 2
        worst = max(worst, float(np.abs(np.array([dx, dy]) - ref).max()) / travelled)
    assert worst < 5e-15, worst
