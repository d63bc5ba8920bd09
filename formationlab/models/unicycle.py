"""Robot model "unicycle": the paper's force/torque unicycle (Eq. 1) and its hand-point
linearization (Eq. 2). The default model.

State per robot ``s = (x, y, theta, v, omega)``, inputs ``(F, tau)``, parameters ``m, J, L``.
The hand point ``h = (x + L cos θ, y + L sin θ)`` obeys ``ḧ = ν`` exactly under
:func:`linearizing_inputs`. The numpy functions broadcast over any leading shape
``(..., 5)``; the compiled functions at the end are what the engine runs (see
:mod:`formationlab.models.base`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numba as nb
import numpy as np
from pydantic import Field, field_validator

from formationlab._schema import Finite, PosFloat, Strict
from formationlab.layout import U_F, U_IN0, U_IN1, U_SATURATED, U_TAU
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    HAND_SIGNATURE,
    VIEW_SIGNATURE,
    RobotModel,
    register_model,
)

__all__ = [
    "STATE_COLUMNS",
    "UNICYCLE",
    "dynamics",
    "hand_acceleration",
    "hand_point",
    "hand_velocity",
    "linearizing_inputs",
    "robot_from_hand",
]

STATE_COLUMNS = ("x", "y", "theta", "v", "omega")


def dynamics(state: np.ndarray, force, torque, m, J) -> np.ndarray:
    """Time derivative of the state (paper Eq. 1).

    Examples
    --------
    >>> dynamics(np.array([0.0, 0.0, 0.0, 1.0, 0.0]), 2.0, 0.0, 1.0, 1.0)
    array([1., 0., 0., 2., 0.])
    """
    state = np.asarray(state, dtype=float)
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    return np.stack(
        [
            v * np.cos(theta),
            v * np.sin(theta),
            omega,
            np.broadcast_to(np.asarray(force) / m, theta.shape),
            np.broadcast_to(np.asarray(torque) / J, theta.shape),
        ],
        axis=-1,
    )


def hand_point(state: np.ndarray, L) -> np.ndarray:
    """Hand point ``h = (x + L cos θ, y + L sin θ)``, shape ``(..., 2)``.

    Examples
    --------
    A robot at (1, 2) heading along +y (θ = π/2) at v = 0.5 m/s, turning at ω = 0.2 rad/s:

    >>> state = np.array([1.0, 2.0, np.pi / 2, 0.5, 0.2])
    >>> hand_point(state, L=0.5).round(9).tolist()
    [1.0, 2.5]
    """
    state = np.asarray(state, dtype=float)
    theta = state[..., 2]
    return np.stack([state[..., 0] + L * np.cos(theta), state[..., 1] + L * np.sin(theta)], axis=-1)


def hand_velocity(state: np.ndarray, L) -> np.ndarray:
    """Hand velocity ``ḣ = (v cos θ − Lω sin θ, v sin θ + Lω cos θ)``, shape ``(..., 2)``.

    Examples
    --------
    A robot at (1, 2) heading along +y (θ = π/2) at v = 0.5 m/s, turning at ω = 0.2 rad/s:

    >>> state = np.array([1.0, 2.0, np.pi / 2, 0.5, 0.2])
    >>> hand_velocity(state, L=0.5).round(9).tolist()  # v along +y, Lω towards −x
    [-0.1, 0.5]
    """
    state = np.asarray(state, dtype=float)
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([v * c - L * omega * s, v * s + L * omega * c], axis=-1)


def hand_acceleration(state: np.ndarray, force, torque, m, J, L) -> np.ndarray:
    """Hand acceleration ``ḧ`` produced by the inputs ``(F, τ)``, computed from Eq. 1 directly.

    Differentiating ``ḣ`` gives
    ``ḧ = (F/m) e_θ + L (τ/J) e_θ⊥ + v ω e_θ⊥ − L ω² e_θ`` with ``e_θ = (cos θ, sin θ)``.

    Examples
    --------
    A robot at (1, 2) heading along +y (θ = π/2) at v = 0.5 m/s, turning at ω = 0.2 rad/s:

    >>> state = np.array([1.0, 2.0, np.pi / 2, 0.5, 0.2])
    >>> hand_acceleration(state, force=10.0, torque=1.0, m=10.0, J=1.0, L=0.5).round(9).tolist()
    [-0.6, 0.98]
    """
    state = np.asarray(state, dtype=float)
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    c, s = np.cos(theta), np.sin(theta)
    a = np.asarray(force) / m
    alpha = np.asarray(torque) / J
    along = a - L * omega**2
    across = L * alpha + v * omega
    return np.stack([along * c - across * s, along * s + across * c], axis=-1)


def linearizing_inputs(state: np.ndarray, nu: np.ndarray, m, J, L) -> tuple[np.ndarray, np.ndarray]:
    """Inputs ``(F, τ)`` that make the hand point accelerate at ``ν`` (paper Eq. 2).

    ``F = m (ν_x cos θ + ν_y sin θ + L ω²)`` and ``τ = (J/L)(−ν_x sin θ + ν_y cos θ − v ω)``.

    Examples
    --------
    >>> s = np.array([0.3, -1.0, 0.7, 0.4, -0.2])
    >>> F, tau = linearizing_inputs(s, np.array([0.5, -1.5]), 10.0, 1.2, 0.4)
    >>> np.allclose(hand_acceleration(s, F, tau, 10.0, 1.2, 0.4), [0.5, -1.5])
    True
    """
    state = np.asarray(state, dtype=float)
    nu = np.asarray(nu, dtype=float)
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    c, s = np.cos(theta), np.sin(theta)
    force = m * (nu[..., 0] * c + nu[..., 1] * s + L * omega**2)
    torque = (J / L) * (-nu[..., 0] * s + nu[..., 1] * c - v * omega)
    return force, torque


def robot_from_hand(hand: np.ndarray, theta, L) -> np.ndarray:
    """Body position ``(x, y)`` of a robot whose hand point is ``hand`` at heading ``θ``.

    Examples
    --------
    >>> robot_from_hand(np.array([1.0, 2.5]), theta=np.pi / 2, L=0.5).round(9).tolist()
    [1.0, 2.0]
    """
    theta = np.asarray(theta, dtype=float)
    heading = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.asarray(hand, dtype=float) - np.asarray(L, dtype=float)[..., None] * heading


# --- compiled per-robot versions used inside the engine kernel -------------------------------


# Taylor coefficients of cos and sin (Estrin's scheme: short dependency chains in the hot loop,
# multiplications where divisions by 2, 24, 720 … would each cost ~15 cycles).
_C2, _C4, _C6, _C8 = 1.0 / 2.0, 1.0 / 24.0, 1.0 / 720.0, 1.0 / 40320.0
_S3, _S5, _S7, _S9 = 1.0 / 6.0, 1.0 / 120.0, 1.0 / 5040.0, 1.0 / 362880.0


@nb.njit(cache=True, inline="always", error_model="numpy")
def _small_angle_cos_sin(delta: float) -> tuple[float, float]:
    """cos and sin of an angle |δ| ≤ 0.05 by Taylor series (error < 1e-19 there).

    The RK4 stages and the quadrature nodes need cos/sin at θ + δ with δ = O(ω dt); rotating
    the tick's one (cos θ, sin θ) by δ saves the transcendental calls.
    """
    d2 = delta * delta
    d4 = d2 * d2
    c = (1.0 - d2 * _C2) + d4 * (_C4 - d2 * _C6) + d4 * d4 * _C8
    s = delta * ((1.0 - d2 * _S3) + d4 * (_S5 - d2 * _S7) + d4 * d4 * _S9)
    return c, s


@nb.njit(cache=True, inline="always", error_model="numpy")
def _cos_sin_shifted(c0: float, s0: float, theta0: float, delta: float) -> tuple[float, float]:
    if abs(delta) <= 0.05:
        cd, sd = _small_angle_cos_sin(delta)
        return c0 * cd - s0 * sd, s0 * cd + c0 * sd
    return math.cos(theta0 + delta), math.sin(theta0 + delta)


@nb.njit(cache=True, inline="always", error_model="numpy")
def rk4_step(x, y, theta, v, omega, acc, alpha, h):
    """One classical RK4 step of Eq. 1 with constant ``F/m = acc`` and ``τ/J = alpha``.

    v and ω are linear in time under constant inputs, so their RK4 update is exact and the
    stage headings are known in closed form; only x, y need the trigonometric stages.
    """
    c0 = math.cos(theta)
    s0 = math.sin(theta)
    half = 0.5 * h
    v2 = v + half * acc
    w2 = omega + half * alpha
    c2, s2 = _cos_sin_shifted(c0, s0, theta, half * omega)
    c3, s3 = _cos_sin_shifted(c0, s0, theta, half * w2)
    v4 = v + h * acc
    w4 = omega + h * alpha
    c4, s4 = _cos_sin_shifted(c0, s0, theta, h * w2)
    sixth = h / 6.0
    x_new = x + sixth * (v * c0 + 2.0 * v2 * (c2 + c3) + v4 * c4)
    y_new = y + sixth * (v * s0 + 2.0 * v2 * (s2 + s3) + v4 * s4)
    theta_new = theta + sixth * (omega + 4.0 * w2 + w4)
    return x_new, y_new, theta_new, v4, w4


def _gauss_legendre_01(n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    x, w = np.polynomial.legendre.leggauss(n)
    return tuple(float(v) for v in (x + 1.0) / 2.0), tuple(float(v) for v in w / 2.0)


#: Gauss–Legendre nodes on [0, 1] and weights of the rule :func:`held_xy` uses per piece. Four
#: nodes on pieces within :data:`MAX_PIECE_TURN` and :data:`MAX_PIECE_BEND` integrate to the
#: rounding of the distance travelled (≤ 2.4e-16 per metre against a 24-node long-double
#: reference; three nodes leave 1.6e-12 there, docs/models.md "Integration").
GL_NODES, GL_WEIGHTS = _gauss_legendre_01(4)
#: Largest ``|ω| h`` [rad] of one quadrature piece (the nodes' angles then stay where the
#: Taylor cos/sin are exact to rounding).
MAX_PIECE_TURN = 0.045
#: Largest ``|α| h²/2`` [rad] of one piece: the quadratic part of θ is what limits the rule.
MAX_PIECE_BEND = 3e-3
#: Pieces per interval at most: only a diverging robot (spinning by radians per step) needs more.
MAX_PIECES = 256


@nb.njit(cache=True, inline="always", error_model="numpy")
def _held_piece(ca, sa, w, v, acc, alpha, h):
    """``∫₀ʰ v(u) (cos, sin) θ(u) du`` over one short piece: ``ca, sa`` the cos/sin at its
    start, ``w, v`` the turn rate and speed there; 4-node Gauss–Legendre."""
    px = 0.0
    py = 0.0
    for q in range(4):
        r = GL_NODES[q] * h
        cd, sd = _small_angle_cos_sin(r * (w + 0.5 * alpha * r))
        vw = GL_WEIGHTS[q] * (v + acc * r)
        px += vw * (ca * cd - sa * sd)
        py += vw * (sa * cd + ca * sd)
    return h * px, h * py


@nb.njit(cache=True, inline="always", error_model="numpy")
def held_xy(c0, s0, th0, v0, w0, acc, alpha, sa, sb):
    """Displacement ``(Δx, Δy)`` from ``sa`` to ``sb`` [s after the tick] with F, τ held.

    ``v(u) = v₀ + a u`` and ``θ(u) = θ₀ + ω₀ u + α u²/2`` are exact, so
    ``Δx = ∫ v(u) cos θ(u) du`` is a smooth one-dimensional integral: the interval is cut into
    pieces short enough for the 4-node Gauss–Legendre rule to be exact to rounding (one piece
    per control tick but for fast turns); ``cos θ, sin θ`` at the nodes are ``c0 = cos θ₀,
    s0 = sin θ₀`` rotated by the small angle turned, with no trigonometric call.
    """
    h = sb - sa
    w_a = w0 + alpha * sa
    v_a = v0 + acc * sa
    if sa == 0.0:
        ca, sna = c0, s0
    else:
        ca, sna = _cos_sin_shifted(c0, s0, th0, sa * (w0 + 0.5 * alpha * sa))
    turn = abs(w_a) * h
    bend = 0.5 * abs(alpha) * h * h
    if turn <= MAX_PIECE_TURN and bend <= MAX_PIECE_BEND:
        return _held_piece(ca, sna, w_a, v_a, acc, alpha, h)
    need = max(turn / MAX_PIECE_TURN, math.sqrt(bend / MAX_PIECE_BEND))
    if need >= MAX_PIECES:  # spinning by radians per step (diverging): cos/sin at every node
        return _held_by_nodes(c0, s0, th0, v0, w0, acc, alpha, sa, h / MAX_PIECES, MAX_PIECES)
    pieces = int(need) + 1
    hp = h / pieces
    dx = 0.0
    dy = 0.0
    for j in range(pieces):
        ua = sa + j * hp
        if j > 0:
            ca, sna = _cos_sin_shifted(c0, s0, th0, ua * (w0 + 0.5 * alpha * ua))
        px, py = _held_piece(ca, sna, w0 + alpha * ua, v0 + acc * ua, acc, alpha, hp)
        dx += px
        dy += py
    return dx, dy


@nb.njit(cache=True, error_model="numpy")
def _held_by_nodes(c0, s0, th0, v0, w0, acc, alpha, sa, hp, pieces):
    dx = 0.0
    dy = 0.0
    for j in range(pieces):
        ua = sa + j * hp
        for q in range(4):
            u = ua + GL_NODES[q] * hp
            th = th0 + u * (w0 + 0.5 * alpha * u)
            vw = hp * GL_WEIGHTS[q] * (v0 + acc * u)
            dx += vw * math.cos(th)
            dy += vw * math.sin(th)
    return dx, dy


# --- what the engine runs: the compiled functions of the model contract ----------------------

# columns of the packed per-robot parameters
P_M = 0
P_J = 1
P_L = 2
P_FMAX = 3
P_TMAX = 4
# what the inversion (Eq. 2) assumes m, J, L to be (the true ones unless model.assumed_* say)
P_MA = 5
P_JA = 6
P_LA = 7
# 1.0: each tick solved exactly (model.integrator = "exact"), 0.0: RK4 at dt
P_EXACT = 8
#: The last columns of every row: a one-entry cache of (θ, cos θ, sin θ) (:func:`cos_sin`).
#: They come last so that every model whose robots use these compiled functions (the
#: differential drive too) keeps them where :func:`cos_sin` looks, whatever its other columns.
N_TRIG = 3
#: What the cache starts as: θ = +0, exactly (a real entry, no NaN in the parameters).
TRIG_START = (0.0, 1.0, 0.0)
#: Rows shorter than the unicycle's packed row (parameters written by hand, without the
#: cache) get cos and sin computed afresh.
_TRIG_ROW = P_EXACT + 1 + N_TRIG


@nb.njit(cache=True, inline="always", error_model="numpy")
def cos_sin(par, theta):
    """``(cos θ, sin θ)``, from the robot's one-entry cache in ``par``'s last columns when θ
    is the θ of the previous call.

    Within a control tick the hand point, Eq. 2 and the held tick all need the trigonometry of
    the same heading (the measurement is the true state unless there is latency or noise):
    one ``sincos`` per robot-tick instead of three, each value exactly what ``math.cos`` and
    ``math.sin`` return (the sign of a zero heading is part of the key). The engine gives
    every run its own copy of the parameters, so no two threads share a cache.
    """
    if par.shape[0] < _TRIG_ROW:
        return math.cos(theta), math.sin(theta)
    k = par.shape[0] - N_TRIG
    key = par[k]
    if theta == key and (theta != 0.0 or math.copysign(1.0, theta) == math.copysign(1.0, key)):
        return par[k + 1], par[k + 2]
    c = math.cos(theta)
    sn = math.sin(theta)
    par[k] = theta
    par[k + 1] = c
    par[k + 2] = sn
    return c, sn


@nb.njit(cache=True, inline="always", error_model="numpy")
def hand_kinematics(x, y, v, w, L, c, sn):
    """Hand point and its velocity ``(hx, hy, hvx, hvy)`` of a unicycle at ``(x, y)`` heading
    ``θ`` (``c, sn = cos θ, sin θ``) with speed ``v``, turn rate ``w`` and hand distance
    ``L`` (the model's and the lanes' tick's one formula, :mod:`formationlab.lanes`)."""
    return x + L * c, y + L * sn, v * c - L * w * sn, v * sn + L * w * c


@nb.njit(cache=True, inline="always", error_model="numpy")
def inversion(nu_x, nu_y, v, w, c, sn, m, j, L):
    """Eq. 2: force and torque ``(F, τ)`` that give the hand the acceleration ``ν`` (before
    the actuator limits), for the mass, inertia and hand distance ``m, j, L`` assumed."""
    force = m * (nu_x * c + nu_y * sn + L * w * w)
    torque = (j / L) * (-nu_x * sn + nu_y * c - v * w)
    return force, torque


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_hand_one(par, s, out):
    c, sn = cos_sin(par, s[2])
    out[0], out[1], out[2], out[3] = hand_kinematics(s[0], s[1], s[3], s[4], par[P_L], c, sn)


@nb.njit(HAND_SIGNATURE, cache=True, error_model="numpy")
def unicycle_hand(par, s, i0, i1, out):
    for i in range(i0, i1):
        _unicycle_hand_one(par[i], s[i], out[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_actuate_one(par, s, nu_x, nu_y, u):
    v = s[3]
    w = s[4]
    c, sn = cos_sin(par, s[2])
    force, torque = inversion(nu_x, nu_y, v, w, c, sn, par[P_MA], par[P_JA], par[P_LA])
    f_max = par[P_FMAX]
    t_max = par[P_TMAX]
    u[U_IN0] = min(f_max, max(-f_max, force))
    u[U_IN1] = min(t_max, max(-t_max, torque))
    u[U_F] = u[U_IN0]
    u[U_TAU] = u[U_IN1]
    u[U_SATURATED] = 1.0 if (u[U_IN0] != force or u[U_IN1] != torque) else 0.0


@nb.njit(ACTUATE_SIGNATURE, cache=True, error_model="numpy")
def unicycle_actuate(par, s, nu, u, i0, i1):
    for i in range(i0, i1):
        _unicycle_actuate_one(par[i], s[i], nu[i, 0], nu[i, 1], u[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_rk4_one(par, s, u, dt, steps, trace):
    acc = u[U_IN0] / par[P_M]
    alpha = u[U_IN1] / par[P_J]
    x = s[0]
    y = s[1]
    th = s[2]
    v = s[3]
    w = s[4]
    record = trace.shape[0] >= steps
    for q in range(steps):
        x, y, th, v, w = rk4_step(x, y, th, v, w, acc, alpha, dt)
        if record:
            trace[q, 0] = x
            trace[q, 1] = y
            trace[q, 2] = th
            trace[q, 3] = v
            trace[q, 4] = w
    s[0] = x
    s[1] = y
    s[2] = th
    s[3] = v
    s[4] = w


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_exact_one(par, s, u, dt, steps, trace):
    """The held tick solved exactly (DESIGN §8): v, ω, θ in closed form, x, y by
    :func:`held_xy`; at every physics step too when the engine keeps them (latency).

    The end of the tick is always the one integral over the whole tick, so a robot's path
    does not depend on whether a trace was asked for (a team without latency batched with
    one that has some runs exactly as alone)."""
    acc = u[U_IN0] / par[P_M]
    alpha = u[U_IN1] / par[P_J]
    x0 = s[0]
    y0 = s[1]
    th0 = s[2]
    v0 = s[3]
    w0 = s[4]
    c0, s0 = cos_sin(par, th0)
    h = steps * dt
    dx, dy = held_xy(c0, s0, th0, v0, w0, acc, alpha, 0.0, h)
    s[0] = x0 + dx
    s[1] = y0 + dy
    s[2] = th0 + h * (w0 + 0.5 * alpha * h)
    s[3] = v0 + acc * h
    s[4] = w0 + alpha * h
    if trace.shape[0] >= steps:
        x = x0
        y = y0
        for q in range(steps - 1):
            sa = q * dt
            sb = (q + 1) * dt
            px, py = held_xy(c0, s0, th0, v0, w0, acc, alpha, sa, sb)
            x += px
            y += py
            trace[q, 0] = x
            trace[q, 1] = y
            trace[q, 2] = th0 + sb * (w0 + 0.5 * alpha * sb)
            trace[q, 3] = v0 + acc * sb
            trace[q, 4] = w0 + alpha * sb
        for c in range(5):
            trace[steps - 1, c] = s[c]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_advance_one(par, s, u, dt, steps, trace):
    if par[P_EXACT] != 0.0:
        _unicycle_exact_one(par, s, u, dt, steps, trace)
    else:
        _unicycle_rk4_one(par, s, u, dt, steps, trace)


@nb.njit(ADVANCE_SIGNATURE, cache=True, error_model="numpy")
def unicycle_advance(par, s, u, dt, steps, i0, i1, trace):
    for i in range(i0, i1):
        _unicycle_advance_one(par[i], s[i], u[i], dt, steps, trace[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _unicycle_view_one(par, s, out):
    for c in range(5):
        out[c] = s[c]


@nb.njit(VIEW_SIGNATURE, cache=True, error_model="numpy")
def unicycle_view(par, s, i0, i1, out):
    for i in range(i0, i1):
        _unicycle_view_one(par[i], s[i], out[i])


# --- the registered model -------------------------------------------------------------------


class AssumedParams(Strict):
    """What the controller's inversion (Eq. 2) believes every robot's m, J, L to be.

    The robot moves with its own ``m``, ``J`` (from ``robots``) and its hand point is measured
    at its own ``L``; the inversion computes F and τ with these instead. A wrong mass scales
    the hand's acceleration along the heading by ``assumed_m / m``, a wrong J or L the one
    across it by ``L·assumed_J / (assumed_L·J)`` (docs/analysis.md).
    """

    assumed_m: PosFloat | None = Field(
        None, description="mass the inversion assumes for every robot [kg]; null: each robot's m"
    )
    assumed_J: PosFloat | None = Field(
        None,
        description="moment of inertia the inversion assumes [kg·m²]; null: each robot's J",
    )
    assumed_L: Finite | None = Field(
        None,
        description="hand distance the inversion assumes [m], ≠ 0 (the hand is still measured "
        "at each robot's L); null: each robot's L",
    )

    @field_validator("assumed_L")
    @classmethod
    def _nonzero(cls, value: float | None) -> float | None:
        if value == 0:
            raise ValueError("a hand-point distance ≠ 0 m (the inversion divides by it)")
        return value


class UnicycleParams(AssumedParams):
    """The unicycle's team-wide parameters: how a tick is integrated and what the inversion
    assumes (m, J, L come from ``robots``, limits from ``limits``)."""

    integrator: Literal["exact", "rk4"] = Field(
        "exact",
        description="exact: each control tick solved in closed form (v, ω, θ) and by "
        "Gauss–Legendre quadrature (x, y), at machine precision; rk4: classical RK4 at "
        "sim.dt (the reference the exact solution is checked against)",
    )


def assumed(robots: Sequence[Any], params: AssumedParams) -> np.ndarray:
    """Per robot, the (m, J, L) the inversion uses, shape ``(N, 3)``."""
    return np.array(
        [
            [
                r.m if params.assumed_m is None else params.assumed_m,
                r.J if params.assumed_J is None else params.assumed_J,
                r.L if params.assumed_L is None else params.assumed_L,
            ]
            for r in robots
        ],
        dtype=float,
    )


def body_limits(limits: Any) -> tuple[float, float]:
    """``limits.force``, ``limits.torque`` with ``None`` → ∞."""
    f_max = math.inf if limits.force is None else float(limits.force)
    t_max = math.inf if limits.torque is None else float(limits.torque)
    return f_max, t_max


def _pack(robots: Sequence[Any], params: UnicycleParams, limits: Any) -> np.ndarray:
    f_max, t_max = body_limits(limits)
    true = np.array([[r.m, r.J, r.L, f_max, t_max] for r in robots], dtype=float)
    exact = np.full((len(robots), 1), 1.0 if params.integrator == "exact" else 0.0)
    return np.hstack([true, assumed(robots, params), exact, trig_columns(len(robots))])


def trig_columns(n: int) -> np.ndarray:
    """The :data:`N_TRIG` cache columns a packed parameter row ends with, ``(n, N_TRIG)``.

    Examples
    --------
    >>> trig_columns(2).tolist()
    [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
    """
    return np.tile(TRIG_START, (n, 1))


def _hand(par: np.ndarray, state: np.ndarray) -> np.ndarray:
    L = par[:, P_L]
    return np.concatenate([hand_point(state, L), hand_velocity(state, L)], axis=-1)


def _from_hand(
    par: np.ndarray, hand: np.ndarray, hand_velocity: np.ndarray | None, heading: np.ndarray
) -> np.ndarray:
    L = par[:, P_L]
    c, s = np.cos(heading), np.sin(heading)
    state = np.zeros((len(par), 5))
    state[:, 0] = hand[:, 0] - L * c
    state[:, 1] = hand[:, 1] - L * s
    state[:, 2] = heading
    if hand_velocity is not None:
        vx, vy = hand_velocity[:, 0], hand_velocity[:, 1]
        state[:, 3] = vx * c + vy * s
        state[:, 4] = (-vx * s + vy * c) / L
    return state


def _dynamics(par: np.ndarray, state: np.ndarray, u: np.ndarray) -> np.ndarray:
    return dynamics(state, u[..., 0], u[..., 1], par[:, P_M], par[:, P_J])


def _saturation(par: np.ndarray, body: np.ndarray, force, torque, nu=None) -> np.ndarray:
    return on_limit(force, par[:, P_FMAX]) | on_limit(torque, par[:, P_TMAX])


def on_limit(value: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """``|value|`` at (within rounding of) a finite ``limit``.

    Examples
    --------
    >>> on_limit(np.array([[5.0, 2.0]]), np.array([5.0, np.inf])).tolist()
    [[True, False]]
    """
    limit = np.asarray(limit, dtype=float)
    finite = np.isfinite(limit)
    if not finite.any():  # unlimited (the default): nothing sits on a limit, no pass over value
        return np.zeros(np.broadcast_shapes(np.shape(value), limit.shape), dtype=bool)
    return finite & (np.abs(value) >= limit * (1.0 - 1e-12))


UNICYCLE = register_model(
    RobotModel(
        name="unicycle",
        description="the paper's unicycle driven by a force F and a torque τ (Eq. 1)",
        params=UnicycleParams,
        state_columns=STATE_COLUMNS,
        state_noise=("position", "position", "heading", "speed", "turn_rate"),
        inputs=("F [N]", "τ [N·m]"),
        pack=_pack,
        hand_kernel=unicycle_hand,
        actuate_kernel=unicycle_actuate,
        advance_kernel=unicycle_advance,
        view_kernel=unicycle_view,
        hand=_hand,
        from_hand=_from_hand,
        dynamics=_dynamics,
        saturation=_saturation,
    )
)
