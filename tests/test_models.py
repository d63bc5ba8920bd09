"""Behaviour of every registered robot model (formationlab.models): integration fidelity, the
hand-point linearization ``ḧ = ν``, the initial-state map, limits and saturation flags.

The generic checks are parametrized over :data:`formationlab.models.MODELS`, so a model
registered by the package is checked without touching this file. They are not circular: the
compiled ``advance`` is compared with a textbook RK4 written here (and with an accurate ODE
solver), the numpy ``hand`` velocity is first shown to be the time derivative of the hand point
along the model's ``dynamics``, and ``ḧ = ν`` is then checked by differentiating that velocity
along ``dynamics`` with the inputs the compiled ``actuate`` chose.
"""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import formationlab as fl
from formationlab.layout import N_U, U_F, U_IN0, U_IN1, U_SATURATED, U_TAU
from formationlab.models import MODELS, get_model
from formationlab.models import diff_drive as dd
from formationlab.models import double_integrator as di
from formationlab.scenario import Limits, Noise, Robot

ROOT = Path(__file__).resolve().parent.parent

#: Parameter sets the generic checks run each model with, beyond its defaults.
VARIANTS: dict[str, list[dict]] = {
    "diff_drive": [{"wheel_radius": 0.07, "track": 0.35, "rolling_friction": 0.05}],
    "unicycle": [{"integrator": "rk4"}],
}


def cases() -> list:
    out = []
    for name in MODELS.names():
        for k, params in enumerate([{}, *VARIANTS.get(name, [])]):
            out.append(pytest.param(name, params, id=f"{name}-{k}"))
    return out


# --------------------------------------------------------------------------- helpers


def random_team(model, rng, n: int, params: dict | None = None, limits: Limits | None = None):
    """Packed parameters of n robots: masses, inertias log-uniform, |L| ∈ [0.1, 1] either sign."""
    robots = [
        Robot(
            m=10.0 ** rng.uniform(-0.5, 1.5),
            J=10.0 ** rng.uniform(-1.0, 1.0),
            L=rng.uniform(0.1, 1.0) * rng.choice([-1.0, 1.0]),
        )
        for _ in range(n)
    ]
    return model.pack(robots, model.params(**(params or {})), limits or Limits())


def random_states(model, par, rng, speed: float = 2.0) -> np.ndarray:
    """States from random hand points, hand velocities and (unwrapped) headings."""
    n = len(par)
    hand = rng.uniform(-50.0, 50.0, (n, 2))
    hand_velocity = rng.uniform(-speed, speed, (n, 2))
    heading = rng.uniform(-20.0, 20.0, n)
    return np.ascontiguousarray(model.from_hand(par, hand, hand_velocity, heading))


def actuate(model, par, state, nu) -> np.ndarray:
    """The compiled actuate over the whole team → (N, N_U)."""
    u = np.zeros((len(par), N_U))
    nu = np.ascontiguousarray(nu, dtype=float)
    model.actuate_kernel(np.ascontiguousarray(par), np.ascontiguousarray(state), nu, u, 0, len(par))
    return u


def view(model, par, state) -> np.ndarray:
    """The compiled view over the whole team → (N, 5)."""
    body = np.empty((len(par), 5))
    model.view_kernel(np.ascontiguousarray(par), np.ascontiguousarray(state), 0, len(par), body)
    return body


def advance(model, par, state, u, dt: float, steps: int, trace: bool = False):
    """The compiled advance from copies of the states → final states (and traces)."""
    n, size = state.shape
    out = state.copy()
    traces = np.zeros((n, steps if trace else 0, size))
    u = np.ascontiguousarray(u, dtype=float)
    model.advance_kernel(np.ascontiguousarray(par), out, u, dt, steps, 0, n, traces)
    return (out, traces) if trace else out


def inputs_of(u: np.ndarray) -> np.ndarray:
    return u[:, [U_IN0, U_IN1]]


def textbook_rk4(model, par, state, inputs, dt: float, steps: int) -> list[np.ndarray]:
    """Classical RK4 of the model's numpy dynamics; the state after every step."""

    def f(s):
        return model.dynamics(par, s, inputs)

    out = []
    s = state
    for _ in range(steps):
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out.append(s)
    return out


def five_point_derivative(g, eps: float) -> np.ndarray:
    """g'(0) ≈ [g(−2ε) − 8g(−ε) + 8g(ε) − g(2ε)] / 12ε, truncation error ε⁴|g⁽⁵⁾|/30."""
    return (g(-2 * eps) - 8 * g(-eps) + 8 * g(eps) - g(2 * eps)) / (12 * eps)


def relative_error(got: np.ndarray, want: np.ndarray) -> float:
    """Largest error per state column, relative to that column's largest magnitude."""
    scale = np.maximum(np.abs(want).max(axis=0), 1.0)
    return float((np.abs(got - want) / scale).max())


# --------------------------------------------------------------------------- generic checks
# module-level functions, so the worked example of docs/models.md is run through them too


#: How each model's ``advance`` integrates a held input by default: "rk4" (classical RK4) or
#: "exact" (the flow of the held tick); a model's ``integrator`` parameter overrides it.
INTEGRATOR = {"double_integrator": "exact", "drag_point": "exact", "unicycle": "exact"}


def integrator_of(model, params: dict) -> str:
    return params.get("integrator", INTEGRATOR.get(model.name, "rk4"))


def check_advance_fidelity(model, params: dict, seed: int = 1) -> float:
    """ "rk4": the compiled advance is a textbook RK4 of ``dynamics`` (to rounding), traces
    included. "exact": it is the flow of ``dynamics`` even over long steps (20 × 50 ms)."""
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 64, params)
    state = random_states(model, par, rng)
    u = actuate(model, par, state, rng.uniform(-3.0, 3.0, (64, 2)))
    worst = 0.0
    if integrator_of(model, params) == "rk4":
        for dt, steps in ((1e-3, 10), (4e-3, 25)):
            got, trace = advance(model, par, state, u, dt, steps, trace=True)
            want = textbook_rk4(model, par, state, inputs_of(u), dt, steps)
            worst = max(worst, relative_error(got, want[-1]))
            for q in range(steps):
                worst = max(worst, relative_error(trace[:, q], want[q]))
        assert worst < 1e-12, worst
        return worst
    got, trace = advance(model, par, state, u, 0.05, 20, trace=True)
    times = 0.05 * np.arange(1, 21)
    want = np.empty_like(trace)
    for i in range(64):

        def f(t, s, i=i):
            return model.dynamics(par[i : i + 1], s[None, :], inputs_of(u)[i : i + 1])[0]

        sol = solve_ivp(
            f, (0.0, 1.0), state[i], method="DOP853", t_eval=times, rtol=1e-13, atol=1e-13
        )
        want[i] = sol.y.T
    for q in range(20):
        worst = max(worst, relative_error(trace[:, q], want[:, q]))
    np.testing.assert_array_equal(got, trace[:, -1])
    assert worst < 1e-11, worst
    return worst


def check_advance_is_accurate(model, params: dict, seed: int = 2) -> float:
    """One control period (10 × 1 ms) against an 8th-order solver at tolerance 1e-13: within
    1e-9 (m, rad, m/s, rad/s). The bound is RK4's truncation error for the stiffest case drawn:
    diff_drive's friction variant on a 0.3 kg robot decays v with a 15 ms time constant."""
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 8, params)
    state = random_states(model, par, rng)
    u = actuate(model, par, state, rng.uniform(-3.0, 3.0, (8, 2)))
    got = advance(model, par, state, u, 1e-3, 10)
    worst = 0.0
    for i in range(8):

        def f(t, s, i=i):
            return model.dynamics(par[i : i + 1], s[None, :], inputs_of(u)[i : i + 1])[0]

        sol = solve_ivp(f, (0.0, 0.01), state[i], method="DOP853", rtol=1e-13, atol=1e-13)
        worst = max(worst, float(np.abs(got[i] - sol.y[:, -1]).max()))
    assert worst < 1e-9, worst
    return worst


def check_hand_velocity_is_derivative(model, params: dict, seed: int = 3) -> float:
    """ḣ from numpy ``hand`` is d/dt of the hand point along ``dynamics``."""
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 64, params)
    state = random_states(model, par, rng)
    u = actuate(model, par, state, rng.uniform(-3.0, 3.0, (64, 2)))
    sdot = model.dynamics(par, state, inputs_of(u))
    got = five_point_derivative(lambda e: model.hand(par, state + e * sdot)[:, 0:2], 1e-4)
    want = model.hand(par, state)[:, 2:4]
    err = float(np.abs(got - want).max() / max(np.abs(want).max(), 1.0))
    assert err < 1e-8, err
    return err


def check_linearization(model, params: dict, seed: int = 4) -> float:
    """The compiled actuate (no limits) makes ḧ = ν: ḧ = d/dε ḣ(s + ε ṡ(s, u)) at ε = 0."""
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 64, params)
    state = random_states(model, par, rng)
    nu = rng.uniform(-3.0, 3.0, (64, 2))
    u = actuate(model, par, state, nu)
    assert not u[:, U_SATURATED].any()
    sdot = model.dynamics(par, state, inputs_of(u))
    hdd = five_point_derivative(lambda e: model.hand(par, state + e * sdot)[:, 2:4], 1e-4)
    # the drift terms (L ω², v ω for the unicycle) set the scale of the cancellation
    scale = max(np.abs(sdot).max(), 1.0)
    err = float(np.abs(hdd - nu).max() / scale)
    assert err < 1e-8, err
    return err


def check_from_hand(model, params: dict, seed: int = 5) -> float:
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 64, params)
    h = rng.uniform(-50.0, 50.0, (64, 2))
    hv = rng.uniform(-2.0, 2.0, (64, 2))
    heading = rng.uniform(-20.0, 20.0, 64)
    got = model.hand(par, model.from_hand(par, h, hv, heading))
    err = float(np.abs(got - np.hstack([h, hv])).max())
    at_rest = model.hand(par, model.from_hand(par, h, None, heading))
    err = max(err, float(np.abs(at_rest[:, 0:2] - h).max()))
    assert err < 1e-12, err
    return err


def check_compiled_hand(model, params: dict, seed: int = 6) -> float:
    rng = np.random.default_rng(seed)
    par = random_team(model, rng, 64, params)
    state = random_states(model, par, rng)
    got = np.empty((64, 4))
    model.hand_kernel(par, state, 0, 64, got)
    err = relative_error(got, model.hand(par, state))
    assert err < 1e-14, err
    return err


def check_limits_flag(model, params: dict, seed: int = 7) -> None:
    """With limits.force and limits.torque, the flag is set exactly when the command changed,
    the logged |F|, |τ| respect the limits and the numpy ``saturation`` agrees from the log."""
    rng = np.random.default_rng(seed)
    n = 400
    par_free = random_team(model, np.random.default_rng(seed), n, params)
    state = random_states(model, par_free, rng)
    nu = rng.uniform(-3.0, 3.0, (n, 2))
    free = actuate(model, par_free, state, nu)
    f_max = float(np.median(np.abs(free[:, U_F])))
    t_max = float(np.median(np.abs(free[:, U_TAU]))) or 1.0
    limits = Limits(force=f_max, torque=t_max)
    par = random_team(model, np.random.default_rng(seed), n, params, limits)
    u = actuate(model, par, state, nu)
    flag = u[:, U_SATURATED] == 1.0
    changed = (inputs_of(u) != inputs_of(free)).any(axis=1)
    np.testing.assert_array_equal(flag, changed)
    assert 0.2 < flag.mean() < 0.95
    assert (np.abs(u[:, U_F]) <= f_max * (1 + 1e-12)).all()
    assert (np.abs(u[:, U_TAU]) <= t_max * (1 + 1e-12)).all()
    assert not free[:, U_SATURATED].any()
    if model.saturation is not None:
        body = view(model, par, state)
        got = model.saturation(par, body, u[:, U_F], u[:, U_TAU], nu=nu)
        np.testing.assert_array_equal(got, flag)


GENERIC = {
    "advance_fidelity": check_advance_fidelity,
    "advance_is_accurate": check_advance_is_accurate,
    "hand_velocity_is_derivative": check_hand_velocity_is_derivative,
    "linearization": check_linearization,
    "from_hand": check_from_hand,
    "compiled_hand": check_compiled_hand,
    "limits_flag": check_limits_flag,
}


@pytest.mark.parametrize(("name", "params"), cases())
@pytest.mark.parametrize("check", list(GENERIC))
def test_every_model(name, params, check):
    GENERIC[check](get_model(name), params)


@pytest.mark.parametrize("name", MODELS.names())
def test_registered_model_is_consistent(name):
    model = get_model(name)
    assert model.state_columns[:2] == ("x", "y")
    par = random_team(model, np.random.default_rng(0), 3)
    assert par.shape[0] == 3 and par.dtype == np.float64
    state = model.from_hand(par, np.zeros((3, 2)), None, np.zeros(3))
    assert state.shape == (3, model.state_size)
    assert model.dynamics(par, state, np.zeros((3, 2))).shape == state.shape
    assert model.hand(par, state[None]).shape == (1, 3, 4)


# --------------------------------------------------------------------------- unicycle family


@pytest.mark.parametrize("name", ["unicycle", "diff_drive"])
def test_view_of_a_unicycle_state_is_the_state(name):
    model = get_model(name)
    rng = np.random.default_rng(8)
    par = random_team(model, rng, 16)
    state = random_states(model, par, rng)
    np.testing.assert_array_equal(view(model, par, state), state)


# --------------------------------------------------------------------------- diff_drive

WHEELS = {"wheel_radius": 0.1, "track": 0.5}


def wheel_torques(u: np.ndarray) -> np.ndarray:
    return inputs_of(u)


def test_diff_drive_wheel_speeds_and_body_wrench():
    """ω_r, ω_l of a robot turning on the spot and driving straight; F, τ of the wheels."""
    par = dd.pack([Robot()], dd.DiffDriveParams(**WHEELS), Limits())
    right, left = dd.wheel_speeds(par, 0.0, 2.0)  # spin at 2 rad/s: wheels at ±b/2·ω = ±0.5 m/s
    assert (right[0], left[0]) == pytest.approx((5.0, -5.0))
    right, left = dd.wheel_speeds(par, 1.0, 0.0)
    assert (right[0], left[0]) == pytest.approx((10.0, 10.0))
    # τ_r = 1, τ_l = 0 N·m: F = 1/r = 10 N, τ = (b/2)/r = 2.5 N·m; m = 10, J = 1
    sdot = dd.dynamics(par, np.array([[0.0, 0.0, 0.0, 0.0, 0.0]]), np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(sdot[0], [0.0, 0.0, 0.0, 1.0, 2.5], atol=1e-15)


def test_diff_drive_friction_is_viscous_wheel_friction():
    """Each wheel feels −c ω_w: body force −(c/r)(ω_r + ω_l), torque −(b/2)(c/r)(ω_r − ω_l)."""
    c = 0.02
    par = dd.pack([Robot(m=4.0, J=0.5)], dd.DiffDriveParams(**WHEELS, rolling_friction=c), Limits())
    state = np.array([[0.0, 0.0, 0.3, 1.2, -0.8]])
    w_r, w_l = dd.wheel_speeds(par, 1.2, -0.8)
    sdot = dd.dynamics(par, state, np.zeros((1, 2)))
    assert sdot[0, 3] == pytest.approx(-(c / 0.1) * (w_r[0] + w_l[0]) / 4.0, rel=1e-14)
    assert sdot[0, 4] == pytest.approx(-0.25 * (c / 0.1) * (w_r[0] - w_l[0]) / 0.5, rel=1e-14)


def test_diff_drive_velocity_decay_matches_the_exact_solution():
    """With held torques v̇ = a − k v is linear: v(t) = v∞ + (v0 − v∞) e^{−kt}, same for ω."""
    c = 0.05
    params = dd.DiffDriveParams(**WHEELS, rolling_friction=c)
    robot = Robot(m=2.0, J=0.2)
    par = dd.pack([robot], params, Limits())
    s0 = np.array([0.0, 0.0, 0.4, 1.5, -1.0])
    u = np.array([0.3, 0.1, 0.0, 0.0, 0.0])
    s = advance(dd.DIFF_DRIVE, par, s0[None], u[None], 1e-3, 2000)[0]
    r, b, t = 0.1, 0.5, 2.0
    kv, a = 2 * c / (r**2 * robot.m), (u[0] + u[1]) / (r * robot.m)
    kw, alpha = c * b**2 / (2 * r**2 * robot.J), 0.5 * b * (u[0] - u[1]) / (r * robot.J)
    v_exact = a / kv + (s0[3] - a / kv) * math.exp(-kv * t)
    w_exact = alpha / kw + (s0[4] - alpha / kw) * math.exp(-kw * t)
    theta_exact = s0[2] + alpha / kw * t + (s0[4] - alpha / kw) * (1 - math.exp(-kw * t)) / kw
    assert s[3] == pytest.approx(v_exact, rel=1e-12)
    assert s[4] == pytest.approx(w_exact, rel=1e-12)
    assert s[2] == pytest.approx(theta_exact, rel=1e-12)


def test_diff_drive_numpy_linearization_is_the_compiled_one():
    rng = np.random.default_rng(14)
    params = {"wheel_radius": 0.08, "track": 0.4, "rolling_friction": 0.03}
    par = random_team(dd.DIFF_DRIVE, rng, 64, params)
    state = random_states(dd.DIFF_DRIVE, par, rng)
    nu = rng.uniform(-3.0, 3.0, (64, 2))
    got = wheel_torques(actuate(dd.DIFF_DRIVE, par, state, nu))
    np.testing.assert_allclose(
        got, dd.linearizing_wheel_torques(par, state, nu), rtol=1e-13, atol=1e-13
    )


def test_diff_drive_without_limits_or_friction_is_the_unicycle():
    """Frictionless and unlimited, the wheel torques produce exactly the unicycle's F and τ."""
    rng = np.random.default_rng(9)
    uni = get_model("unicycle")
    par_u = random_team(uni, np.random.default_rng(9), 64)
    par_d = random_team(dd.DIFF_DRIVE, np.random.default_rng(9), 64)
    state = random_states(uni, par_u, rng)
    nu = rng.uniform(-3.0, 3.0, (64, 2))
    u_u = actuate(uni, par_u, state, nu)
    u_d = actuate(dd.DIFF_DRIVE, par_d, state, nu)
    np.testing.assert_allclose(u_d[:, [U_F, U_TAU]], u_u[:, [U_F, U_TAU]], rtol=1e-14)
    np.testing.assert_allclose(
        dd.dynamics(par_d, state, inputs_of(u_d)),
        uni.dynamics(par_u, state, inputs_of(u_u)),
        rtol=1e-12,
        atol=1e-12,
    )


def test_diff_drive_wheel_torque_limit_clips_each_wheel():
    """|τ_w| ≤ wheel_torque_max always; a wheel over it is cut to it, the other left alone; the
    flag is set exactly when a wheel was cut; F, τ are what the cut torques produce."""
    rng = np.random.default_rng(10)
    n = 400
    free_par = random_team(dd.DIFF_DRIVE, np.random.default_rng(10), n, WHEELS)
    state = random_states(dd.DIFF_DRIVE, free_par, rng)
    nu = rng.uniform(-3.0, 3.0, (n, 2))
    free = wheel_torques(actuate(dd.DIFF_DRIVE, free_par, state, nu))
    t_max = float(np.median(np.abs(free)))
    par = random_team(
        dd.DIFF_DRIVE, np.random.default_rng(10), n, {**WHEELS, "wheel_torque_max": t_max}
    )
    u = actuate(dd.DIFF_DRIVE, par, state, nu)
    got = wheel_torques(u)
    assert (np.abs(got) <= t_max).all()
    np.testing.assert_array_equal(got, np.clip(free, -t_max, t_max))
    np.testing.assert_array_equal(u[:, U_SATURATED] == 1.0, (np.abs(free) > t_max).any(axis=1))
    np.testing.assert_allclose(u[:, U_F], got.sum(axis=1) / 0.1, rtol=1e-14)
    np.testing.assert_allclose(
        u[:, U_TAU], 0.25 * (got[:, 0] - got[:, 1]) / 0.1, rtol=1e-13, atol=1e-14 * t_max / 0.1
    )
    np.testing.assert_array_equal(
        dd.saturation(par, state, u[:, U_F], u[:, U_TAU]), u[:, U_SATURATED] == 1.0
    )


def test_diff_drive_wheel_speed_limit_is_a_dc_motor_line():
    """Driving torque available: T (1 − |ω_w|/Ω) in the turning direction, 0 beyond Ω; braking:
    T. Wheel speeds drawn across ±1.5 Ω; every command is the free one clipped to that range."""
    T, omega_max = 2.0, 20.0
    rng = np.random.default_rng(11)
    n = 600
    params = {**WHEELS, "wheel_torque_max": T, "wheel_speed_max": omega_max}
    free_par = random_team(dd.DIFF_DRIVE, np.random.default_rng(11), n, WHEELS)
    par = random_team(dd.DIFF_DRIVE, np.random.default_rng(11), n, params)
    state = random_states(dd.DIFF_DRIVE, par, rng, speed=3.0)  # wheels up to ±30 rad/s and more
    nu = rng.uniform(-3.0, 3.0, (n, 2))
    free = wheel_torques(actuate(dd.DIFF_DRIVE, free_par, state, nu))
    u = actuate(dd.DIFF_DRIVE, par, state, nu)
    got = wheel_torques(u)
    speeds = np.stack(dd.wheel_speeds(par, state[:, 3], state[:, 4]), axis=1)
    assert (np.abs(speeds) > omega_max).any(axis=1).mean() > 0.2
    drive = T * np.clip(1 - np.abs(speeds) / omega_max, 0, 1)  # the analytic line
    lo = np.where(speeds > 0, -T, -drive)
    hi = np.where(speeds > 0, drive, T)
    np.testing.assert_allclose(got, np.clip(free, lo, hi), rtol=1e-15, atol=1e-15)
    # no wheel above Ω is ever driven further in its turning direction
    over = np.abs(speeds) >= omega_max
    assert (got[over] * np.sign(speeds[over]) <= 0.0).all()
    flag = u[:, U_SATURATED] == 1.0
    np.testing.assert_array_equal(flag, (got != free).any(axis=1))
    np.testing.assert_array_equal(dd.saturation(par, state, u[:, U_F], u[:, U_TAU]), flag)


def test_diff_drive_unlimited_torque_with_a_speed_limit_cuts_off_at_the_limit():
    params = {**WHEELS, "wheel_speed_max": 20.0}
    par = dd.pack([Robot()], dd.DiffDriveParams(**params), Limits())
    for v, cut in ((1.9, False), (2.0, True), (2.5, True)):  # wheel speed v/r = 19, 20, 25 rad/s
        u = actuate(dd.DIFF_DRIVE, par, np.array([[0.0, 0.0, 0.0, v, 0.0]]), np.array([[5.0, 0]]))
        want = 0.0 if cut else 0.5 * 0.1 * 10.0 * 5.0
        np.testing.assert_allclose(wheel_torques(u)[0], [want, want], atol=1e-15)
        assert (u[0, U_SATURATED] == 1.0) == cut
        assert dd.saturation(par, np.array([[0, 0, 0, v, 0.0]]), u[:, U_F], u[:, U_TAU])[0] == cut


def test_diff_drive_top_speed_is_approached_never_passed():
    """Full forward demand from rest: the held torque T(1 − v/(rΩ)) per period gives
    v_{k+1} = v_k + Δt·2T(1 − v_k/(rΩ))/(m r) exactly (no friction), which tends to rΩ
    without passing it."""
    T, omega_max, r = 2.0, 20.0, 0.1
    robot = Robot(m=10.0, J=1.0, L=0.5)
    params = dd.DiffDriveParams(**WHEELS, wheel_torque_max=T, wheel_speed_max=omega_max)
    par = dd.pack([robot], params, Limits())
    s = np.zeros((1, 5))
    v_model = 0.0
    period = 0.01
    top = r * omega_max
    for _ in range(1500):
        u = actuate(dd.DIFF_DRIVE, par, s, np.array([[10.0, 0.0]]))
        assert u[0, U_SATURATED] == 1.0
        s = advance(dd.DIFF_DRIVE, par, s, u, 1e-3, 10)
        v_model += period * 2 * T * (1 - v_model / top) / (robot.m * r)
        assert s[0, 3] == pytest.approx(v_model, rel=1e-12)
        assert s[0, 3] <= top
    assert s[0, 3] > 0.999 * top
    assert s[0, 4] == 0.0


def test_diff_drive_above_top_speed_only_brakes():
    params = dd.DiffDriveParams(**WHEELS, wheel_torque_max=2.0, wheel_speed_max=20.0)
    par = dd.pack([Robot()], params, Limits())
    s = np.array([[0.0, 0.0, 0.0, 2.5, 0.0]])  # 25 rad/s on both wheels
    u = actuate(dd.DIFF_DRIVE, par, s, np.array([[10.0, 0.0]]))
    np.testing.assert_array_equal(wheel_torques(u)[0], [0.0, 0.0])
    u = actuate(dd.DIFF_DRIVE, par, s, np.array([[-10.0, 0.0]]))  # braking: the full torque
    np.testing.assert_array_equal(wheel_torques(u)[0], [-2.0, -2.0])


def test_diff_drive_body_limits_hold_even_when_one_wheel_is_speed_limited():
    """A wheel cut on its driving side only can leave a larger body force than limits.force
    allows; both wheels are then scaled back, so |F| ≤ limits.force still."""
    params = dd.DiffDriveParams(**WHEELS, wheel_torque_max=5.0, wheel_speed_max=20.0)
    par = dd.pack([Robot()], params, Limits(force=3.0))
    s = np.array([[0.0, 0.0, 0.0, 0.95, 2.0]])  # ω_r = 14.5 rad/s, ω_l = 4.5 rad/s
    # ν_x = −Lω² makes F* = 0: a pure turn, τ* = (J/L)(ν_y − vω) = 36.2 N·m, τ_r = −τ_l = 7.24
    nu = np.array([[-2.0, 20.0]])
    free_par = dd.pack([Robot()], dd.DiffDriveParams(**WHEELS), Limits())
    tr, tl = wheel_torques(actuate(dd.DIFF_DRIVE, free_par, s, nu))[0]
    assert tr == pytest.approx(7.24) and tl == pytest.approx(-7.24)
    # clipped alone: τ_r → 5(1 − 14.5/20) = 1.375, τ_l → −5, hence |F| = 36.25 N
    u = actuate(dd.DIFF_DRIVE, par, s, nu)
    got = wheel_torques(u)[0]
    k = 3.0 / 36.25
    np.testing.assert_allclose(got, [1.375 * k, -5.0 * k], rtol=1e-12)
    assert u[0, U_F] == pytest.approx(-3.0, rel=1e-15) and u[0, U_SATURATED] == 1.0
    lo, hi = dd.wheel_torque_range(5.0, 20.0, np.concatenate(dd.wheel_speeds(par, 0.95, 2.0)))
    assert (lo <= got).all() and (got <= hi).all()
    assert dd.saturation(par, s, u[:, U_F], u[:, U_TAU])[0]


# --------------------------------------------------------------------------- double_integrator


def test_double_integrator_advance_is_the_exact_solution():
    rng = np.random.default_rng(12)
    par = random_team(di.DOUBLE_INTEGRATOR, rng, 16)
    state = rng.uniform(-5.0, 5.0, (16, 4))
    u = np.zeros((16, N_U))
    u[:, 0:2] = rng.uniform(-10.0, 10.0, (16, 2))
    got = advance(di.DOUBLE_INTEGRATOR, par, state, u, 1e-3, 500)
    t = 0.5
    acc = u[:, 0:2] / par[:, [di.P_M]]
    want = np.hstack(
        [state[:, 0:2] + state[:, 2:4] * t + 0.5 * acc * t**2, state[:, 2:4] + acc * t]
    )
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_double_integrator_inputs_are_m_nu_and_log_columns_follow_the_travel():
    par = di.pack([Robot(m=2.0)], di.DoubleIntegratorParams(), Limits())
    s = np.array([[1.0, 2.0, 0.0, -3.0]])  # moving along −y at 3 m/s
    u = actuate(di.DOUBLE_INTEGRATOR, par, s, np.array([[0.5, 1.0]]))
    np.testing.assert_array_equal(inputs_of(u)[0], [1.0, 2.0])
    assert u[0, U_F] == pytest.approx(-2.0, abs=1e-15)  # along the travel: (1, 2)·(0, −1)
    assert u[0, U_TAU] == 0.0
    body = view(di.DOUBLE_INTEGRATOR, par, s)[0]
    np.testing.assert_allclose(body, [1.0, 2.0, -np.pi / 2, 3.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(di.view(par, s)[0], body, atol=1e-15)
    rest = np.zeros((1, 4))
    u = actuate(di.DOUBLE_INTEGRATOR, par, rest, np.array([[0.5, 1.0]]))
    assert u[0, U_F] == 1.0  # at rest θ = 0: the x component
    np.testing.assert_array_equal(view(di.DOUBLE_INTEGRATOR, par, rest)[0], np.zeros(5))


def test_double_integrator_force_limit_shortens_the_force_keeping_its_direction():
    rng = np.random.default_rng(13)
    n = 400
    par = random_team(di.DOUBLE_INTEGRATOR, np.random.default_rng(13), n, limits=Limits(force=10.0))
    state = rng.uniform(-2.0, 2.0, (n, 4))
    nu = rng.uniform(-3.0, 3.0, (n, 2))
    u = actuate(di.DOUBLE_INTEGRATOR, par, state, nu)
    force = inputs_of(u)
    wanted = par[:, [di.P_M]] * nu
    over = np.hypot(*wanted.T) > 10.0
    assert 0.2 < over.mean() < 0.8
    np.testing.assert_array_equal(u[:, U_SATURATED] == 1.0, over)
    np.testing.assert_allclose(np.hypot(*force[over].T), 10.0, rtol=1e-15)
    np.testing.assert_array_equal(force[~over], wanted[~over])
    cross = force[:, 0] * wanted[:, 1] - force[:, 1] * wanted[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    assert ((force * wanted).sum(axis=1) > 0).all()


def test_double_integrator_ignores_heading_and_torque_limit():
    par = di.pack([Robot(L=-0.7)], di.DoubleIntegratorParams(), Limits(torque=0.1))
    s = di.from_hand(par, np.array([[3.0, 4.0]]), np.array([[1.0, 0.0]]), np.array([2.0]))
    np.testing.assert_array_equal(s, [[3.0, 4.0, 1.0, 0.0]])
    u = actuate(di.DOUBLE_INTEGRATOR, par, np.ascontiguousarray(s), np.array([[0.0, 50.0]]))
    assert u[0, U_SATURATED] == 0.0 and u[0, U_IN1] == 10.0 * 50.0


# --------------------------------------------------------------------------- in the engine


@pytest.mark.parametrize("name", MODELS.names())
def test_default_scenario_converges_with_every_model(name):
    result = fl.simulate(
        {
            "model": {"name": name},
            "initial": {"offset": [0.3, 0.0]},
            "integration": {"duration": 10},
        }
    )
    team = result.metrics()["team"]
    assert not team["diverged"]
    assert team["final_error_m"] < 1e-3
    assert team["max_error_m"] > 0.25  # it did have an error to correct


@pytest.mark.parametrize("name", MODELS.names())
def test_noise_maps_to_the_model_state_columns(name):
    model = get_model(name)
    noise = model.noise_vector(Noise(position=1.0, heading=2.0, speed=3.0, turn_rate=4.0))
    kinds = {"position": 1.0, "heading": 2.0, "speed": 3.0, "turn_rate": 4.0, "none": 0.0}
    want = [kinds[k] for k in model.state_noise]
    np.testing.assert_array_equal(noise[: model.state_size], want)
    assert not noise[model.state_size :].any()


def door(**model) -> tuple:
    scenario = fl.get_scenario("door-crossing").with_overrides({"model": model})
    return scenario, fl.simulate(scenario)


def logged_saturation(scenario, result) -> np.ndarray:
    model = get_model(scenario.model.name)
    par = model.pack(scenario.robots, scenario.model.params(), scenario.limits)
    nu = np.stack([result.column("nu_x"), result.column("nu_y")], axis=-1)
    body = result.log[:, :, 0:5]
    return model.saturation(par, body, result.column("F"), result.column("tau"), nu=nu)


def test_unlimited_frictionless_diff_drive_team_is_the_unicycle_team():
    """The door crossing of the paper, run by diff-drive robots without limits or friction:
    the log is the unicycle's to rounding (the models differ only in how they integrate)."""
    _, unicycle = door(name="unicycle")
    _, diff = door(name="diff_drive")
    np.testing.assert_allclose(diff.log, unicycle.log, rtol=0, atol=1e-10)


def test_diff_drive_team_crosses_the_door_with_binding_wheel_limits():
    """Motors of 0.3 N·m stall torque and 8 rad/s no-load speed (top speed 0.8 m/s): the limits
    bind (at the door's turns), the team still crosses without a collision and converges."""
    scenario, result = door(name="diff_drive", wheel_torque_max=0.3, wheel_speed_max=8.0)
    team = result.metrics()["team"]
    assert team["collisions"] == 0 and team["world_collisions"] == 0
    assert team["min_clearance_m"] > 0.2 and team["min_separation_m"] > 0.4
    assert team["final_error_m"] < 1e-3
    saturated = logged_saturation(scenario, result)
    assert 0.0 < saturated.mean() < 0.1
    p = scenario.model.params()
    r, b = p.wheel_radius, p.track
    F, tau = result.column("F"), result.column("tau")
    wheel_torques = np.stack([r * F / 2 + r / b * tau, r * F / 2 - r / b * tau])
    assert np.abs(wheel_torques).max() <= 0.3 * (1 + 1e-12)


def test_diff_drive_with_friction_and_weak_motors_still_crosses():
    scenario, result = door(
        name="diff_drive", wheel_torque_max=0.15, wheel_speed_max=8.0, rolling_friction=0.01
    )
    team = result.metrics()["team"]
    assert team["collisions"] == 0 and team["world_collisions"] == 0
    assert team["final_error_m"] < 1e-3
    assert logged_saturation(scenario, result).mean() > 0.3  # the motors work at their limit


# --------------------------------------------------------------------------- worked example


def example_section() -> str:
    text = (ROOT / "docs" / "models.md").read_text(encoding="utf-8")
    return text.split("\n## Adding a model\n", 1)[1]


def example_code() -> str:
    return re.search(r"```python\n(.*?)```", example_section(), flags=re.S).group(1)


def import_example(tmp_path: Path, monkeypatch):
    """The docs/models.md example, saved as a module file and imported (numba caches to a
    file next to it, as for a real module)."""
    path = tmp_path / "drag_point.py"
    path.write_text(example_code(), encoding="utf-8")
    spec = importlib.util.spec_from_file_location("drag_point", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "drag_point", module)
    spec.loader.exec_module(module)
    return module


def test_worked_example_registers_a_model_that_passes_every_check(tmp_path, monkeypatch):
    with MODELS.temporarily():
        module = import_example(tmp_path, monkeypatch)
        model = get_model("drag_point")
        assert model is module.DRAG_POINT
        for check in GENERIC.values():
            check(model, {})
            check(model, {"drag": 3.0})
        # the doc's second block: the new model in a scenario
        usage = re.findall(r"```python\n(.*?)```", example_section(), flags=re.S)[1]
        namespace: dict = {}
        exec(compile(usage, "docs/models.md", "exec"), namespace)
        team = namespace["result"].metrics()["team"]
        assert team["final_error_m"] < 1e-3 and not team["diverged"]
    assert "drag_point" not in MODELS


# --------------------------------------------------------------------------- a wrong inversion


@pytest.mark.parametrize("name", ["unicycle", "diff_drive"])
def test_a_wrong_inversion_scales_the_hand_acceleration_along_and_across_the_heading(name):
    """With ``model.assumed_*`` the inversion uses m̂, Ĵ, L̂ while the robot moves with its own
    m, J and its hand is measured at its own L: at rest (v = ω = 0) the hand gets
    ḧ = R(θ) diag(m̂/m, L Ĵ/(L̂ J)) R(θ)ᵀ ν, differentiated along the model's dynamics."""
    model = get_model(name)
    rng = np.random.default_rng(7)
    robots = [Robot(m=8.0, J=0.7, L=0.4), Robot(m=12.0, J=1.5, L=-0.6)]
    params = model.params(assumed_m=10.0, assumed_J=1.1, assumed_L=0.5)
    par = model.pack(robots, params, Limits())
    heading = rng.uniform(-3.0, 3.0, 2)
    state = model.from_hand(par, rng.uniform(-5, 5, (2, 2)), None, heading)
    nu = rng.uniform(-1.0, 1.0, (2, 2))
    u = actuate(model, par, state, nu)

    def hand_velocity_at(t):
        ds = model.dynamics(par, state, inputs_of(u))
        return model.hand(par, state + t * ds)[:, 2:]

    got = five_point_derivative(hand_velocity_at, 1e-4)
    for i, robot in enumerate(robots):
        along = 10.0 / robot.m
        across = robot.L * 1.1 / (0.5 * robot.J)
        c, s = math.cos(heading[i]), math.sin(heading[i])
        rot = np.array([[c, -s], [s, c]])
        want = rot @ np.diag([along, across]) @ rot.T @ nu[i]
        assert got[i] == pytest.approx(want, rel=1e-6, abs=1e-9)


def test_an_inversion_assuming_the_true_values_is_the_exact_one():
    """Naming each robot's own m, J, L changes nothing, bit for bit; naming others does."""
    base = {"robots": {"count": 4}, "initial": {"position_noise": 0.2}, "seed": 2,
            "integration": {"duration": 5.0}}  # fmt: skip
    exact = fl.simulate(fl.parse_scenario(base))
    named = fl.simulate(fl.parse_scenario(
        {**base, "model": {"assumed_m": 10.0, "assumed_J": 1.0, "assumed_L": 0.5}}
    ))  # fmt: skip
    assert np.array_equal(exact.log, named.log)
    wrong = fl.simulate(fl.parse_scenario({**base, "model": {"assumed_m": 11.0}}))
    assert not np.array_equal(exact.log, wrong.log)


def test_an_assumed_hand_distance_of_zero_is_a_one_line_error():
    with pytest.raises(fl.ScenarioError, match=r"model\.assumed_L.*≠ 0") as info:
        fl.parse_scenario({"model": {"assumed_L": 0.0}})
    assert "\n" not in str(info.value)
