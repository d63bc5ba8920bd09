"""Robot model "diff_drive": a two-wheel differential-drive robot driven by its wheel torques.

The "practical two-wheel mobile robot" the paper's unicycle stands for. The state is the
unicycle's, ``s = (x, y, theta, v, omega)`` (so the log's body columns keep their meaning); the
native inputs are the right and left wheel torques ``τ_r, τ_l`` [N·m]. Team-wide parameters
(:class:`DiffDriveParams`): wheel radius ``r``, track ``b`` (distance between the wheels),
motor limits and a viscous wheel friction ``c``; per robot ``m, J, L`` as for the unicycle.

Physics (wheels massless — their inertia is part of ``m`` and ``J`` — rolling without slip)::

    ω_r = (v + ω b/2) / r,   ω_l = (v − ω b/2) / r                  wheel speeds [rad/s]
    F = (τ_r + τ_l) / r,     τ = (b/2)(τ_r − τ_l) / r               drive force and torque
    m v̇ = F − (2c/r²) v,     J ω̇ = τ − (c b²/(2r²)) ω              each wheel feels −c ω_wheel

The friction is a viscous torque ``−c ω_w`` on each wheel: on the body it is the force
``−(c/r)(ω_r + ω_l) = −2cv/r²`` and the torque ``−(b/2)(c/r)(ω_r − ω_l) = −cb²ω/(2r²)``.

Linearization (:func:`linearizing_wheel_torques`): the body force and torque of the
unicycle's Eq. 2 that give ``ḧ = ν`` plus the friction at the measured state, mapped to wheel
torques ``τ_r = rF/2 + rτ/b``, ``τ_l = rF/2 − rτ/b``. Limits, in this order: ``limits.force``
and ``limits.torque`` clip the drive force and torque; then each wheel's torque is clipped to
what its motor can give (:func:`wheel_torque_range`): ``|τ_w| ≤ wheel_torque_max``, and the
torque in the wheel's direction of rotation falls linearly from ``wheel_torque_max`` at rest to
0 at ``wheel_speed_max`` (a voltage-limited DC motor whose current limit is its stall torque;
braking torque stays available in full, and a motor above ``wheel_speed_max`` can only coast or
brake); should a wheel cut on its driving side only leave ``|F|`` or ``|τ|`` beyond the body
limits, both wheel torques are scaled back together. The log's ``F, tau`` are the drive force
and torque the clipped wheel torques produce (friction not included), so :func:`saturation`
recovers both wheel torques from them exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numba as nb
import numpy as np
from pydantic import Field

from formationlab._schema import NonNegFloat, PosFloat
from formationlab.layout import U_F, U_IN0, U_IN1, U_SATURATED, U_TAU
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    RobotModel,
    register_model,
)
from formationlab.models.unicycle import (
    N_TRIG,
    P_FMAX,
    P_J,
    P_L,
    P_M,
    P_TMAX,
    STATE_COLUMNS,
    AssumedParams,
    assumed,
    body_limits,
    cos_sin,
    hand_point,
    hand_velocity,
    on_limit,
    trig_columns,
    unicycle_hand,
    unicycle_view,
)

__all__ = [
    "DIFF_DRIVE",
    "DiffDriveParams",
    "dynamics",
    "from_hand",
    "hand",
    "linearizing_wheel_torques",
    "pack",
    "saturation",
    "wheel_speeds",
    "wheel_torque_range",
]

# columns of the packed per-robot parameters: the unicycle's five (so the unicycle's compiled
# hand and view apply unchanged), then the wheel parameters
P_R = 5  # wheel radius r [m]
P_B = 6  # track b [m]
P_TW = 7  # wheel torque limit [N·m] (inf: none)
P_WW = 8  # wheel speed at which the driving torque reaches 0 [rad/s] (inf: none)
P_C = 9  # viscous wheel friction c [N·m·s/rad]
P_MA = 10  # the m, J, L the inversion assumes (see AssumedParams)
P_JA = 11
P_LA = 12
N_PAR = 13 + N_TRIG  # the unicycle's trigonometry cache last (its hand function uses it)


class DiffDriveParams(AssumedParams):
    """Team-wide parameters of the differential-drive robot (the ``model:`` section).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"model": {"name": "diff_drive", "wheel_torque_max": 0.3}})
    >>> p = sc.model.params()
    >>> type(p).__name__, p.wheel_radius, p.track, p.wheel_torque_max
    ('DiffDriveParams', 0.1, 0.5, 0.3)
    """

    wheel_radius: PosFloat = Field(0.1, description="wheel radius r [m]")
    track: PosFloat = Field(0.5, description="distance b between the two wheels [m]")
    wheel_torque_max: PosFloat | None = Field(
        None,
        description="largest |wheel torque| a motor gives (its stall torque) [N·m]; null: none",
    )
    wheel_speed_max: PosFloat | None = Field(
        None,
        description="wheel speed at which the motor's driving torque has fallen to 0 [rad/s]; "
        "null: none",
    )
    rolling_friction: NonNegFloat = Field(
        0.0, description="viscous wheel friction c: each wheel feels −c·ω_wheel [N·m·s/rad]"
    )


def pack(robots: Sequence[Any], params: DiffDriveParams, limits: Any) -> np.ndarray:
    """Per-robot parameter rows ``(N, N_PAR)`` the compiled functions read (``None`` → ∞;
    the last three columns are the unicycle's trigonometry cache, ``N_TRIG``).

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> pack([Robot()], DiffDriveParams(), Limits(torque=5.0))[0].tolist()
    [10.0, 1.0, 0.5, inf, 5.0, 0.1, 0.5, inf, inf, 0.0, 10.0, 1.0, 0.5, 0.0, 1.0, 0.0]
    """
    f_max, t_max = body_limits(limits)
    tw = math.inf if params.wheel_torque_max is None else params.wheel_torque_max
    ww = math.inf if params.wheel_speed_max is None else params.wheel_speed_max
    par = np.empty((len(robots), N_PAR))
    for i, r in enumerate(robots):
        par[i, P_M], par[i, P_J], par[i, P_L] = r.m, r.J, r.L
        par[i, P_FMAX], par[i, P_TMAX] = f_max, t_max
        par[i, P_R], par[i, P_B] = params.wheel_radius, params.track
        par[i, P_TW], par[i, P_WW] = tw, ww
        par[i, P_C] = params.rolling_friction
    par[:, P_MA : P_LA + 1] = assumed(robots, params)
    par[:, N_PAR - N_TRIG :] = trig_columns(len(robots))
    return par


def wheel_speeds(par: np.ndarray, v, omega) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel speeds ``ω_r = (v + ωb/2)/r``, ``ω_l = (v − ωb/2)/r`` [rad/s].

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(wheel_radius=0.1, track=0.5), Limits())
    >>> [float(w[0]) for w in wheel_speeds(par, 1.0, 2.0)]
    [15.0, 5.0]
    """
    r, half_b = par[:, P_R], 0.5 * par[:, P_B]
    return (v + omega * half_b) / r, (v - omega * half_b) / r


def wheel_torque_range(torque_max, speed_max, wheel_speed) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest torque a wheel's motor can give at ``wheel_speed`` [N·m].

    In the direction the wheel turns, ``torque_max · max(0, 1 − |ω_w|/speed_max)``; against it
    (braking), ``torque_max``. ``torque_max = ∞`` with a finite ``speed_max``: unlimited below
    ``speed_max``, nothing in the driving direction at or above it. Zero is always available.

    Examples
    --------
    >>> [float(x) for x in wheel_torque_range(2.0, 20.0, 15.0)]
    [-2.0, 0.5]
    >>> [float(x) for x in wheel_torque_range(2.0, 20.0, -10.0)]
    [-1.0, 2.0]
    """
    torque_max, speed_max, w = np.broadcast_arrays(
        np.asarray(torque_max, dtype=float),
        np.asarray(speed_max, dtype=float),
        np.asarray(wheel_speed, dtype=float),
    )
    fraction = np.clip(1.0 - np.abs(w) / speed_max, 0.0, 1.0)
    # torque_max · fraction without ∞ · 0
    drive = np.multiply(torque_max, fraction, out=np.zeros(w.shape), where=fraction > 0.0)
    lo = np.where(w < 0.0, -drive, -torque_max)
    hi = np.where(w > 0.0, drive, torque_max)
    return lo, hi


def linearizing_wheel_torques(par: np.ndarray, state: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Wheel torques ``(..., N, 2)`` = (τ_r, τ_l) that make ``ḧ = ν`` at ``state``, no limits.

    The unicycle's Eq. 2 force and torque, plus the friction at this state, mapped to the
    wheels: ``τ_r = rF/2 + rτ/b``, ``τ_l = rF/2 − rτ/b``.

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(), Limits())
    >>> s = np.array([[0.0, 0.0, 0.0, 1.0, 0.0]])
    >>> linearizing_wheel_torques(par, s, np.array([[2.0, 0.0]])).tolist()  # F = m·2 = 20 N
    [[1.0, 1.0]]
    """
    state = np.asarray(state, dtype=float)
    nu = np.asarray(nu, dtype=float)
    m, J, L = par[:, P_M], par[:, P_J], par[:, P_L]
    r, b, c = par[:, P_R], par[:, P_B], par[:, P_C]
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    cs, sn = np.cos(theta), np.sin(theta)
    force = m * (nu[..., 0] * cs + nu[..., 1] * sn + L * omega**2) + 2.0 * c * v / r**2
    torque = (J / L) * (-nu[..., 0] * sn + nu[..., 1] * cs - v * omega) + c * b**2 * omega / (
        2.0 * r**2
    )
    return np.stack([0.5 * r * force + r / b * torque, 0.5 * r * force - r / b * torque], axis=-1)


def dynamics(par: np.ndarray, state: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time derivative of the state under wheel torques ``u = (τ_r, τ_l)`` (module equations).

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(rolling_friction=0.01), Limits())
    >>> dynamics(par, np.array([[0.0, 0.0, 0.0, 1.0, 0.0]]), np.array([[0.5, 0.5]])).round(6)
    array([[1. , 0. , 0. , 0.8, 0. ]])
    """
    state = np.asarray(state, dtype=float)
    u = np.asarray(u, dtype=float)
    m, J, r, b, c = par[:, P_M], par[:, P_J], par[:, P_R], par[:, P_B], par[:, P_C]
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    force = (u[..., 0] + u[..., 1]) / r - 2.0 * c * v / r**2
    torque = 0.5 * b * (u[..., 0] - u[..., 1]) / r - c * b**2 * omega / (2.0 * r**2)
    return np.stack([v * np.cos(theta), v * np.sin(theta), omega, force / m, torque / J], axis=-1)


def hand(par: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Hand point and velocity ``(..., N, 4)``, as for the unicycle.

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(), Limits())
    >>> hand(par, np.array([[1.0, 2.0, 0.0, 1.0, 2.0]])).tolist()
    [[1.5, 2.0, 1.0, 1.0]]
    """
    L = par[:, P_L]
    return np.concatenate([hand_point(state, L), hand_velocity(state, L)], axis=-1)


def from_hand(
    par: np.ndarray, hand: np.ndarray, hand_velocity: np.ndarray | None, heading: np.ndarray
) -> np.ndarray:
    """State ``(N, 5)`` with the given hand point, hand velocity (at rest if ``None``) and
    heading ``θ``.

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(), Limits())
    >>> from_hand(par, np.array([[1.5, 2.0]]), np.array([[1.0, 1.0]]), np.array([0.0])).tolist()
    [[1.0, 2.0, 0.0, 1.0, 2.0]]
    """
    L = par[:, P_L]
    heading = np.asarray(heading, dtype=float)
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


def saturation(par: np.ndarray, body: np.ndarray, force, torque, nu=None) -> np.ndarray:
    """Which logged commands ``(..., N)`` sit on a limit, from the log's body columns and F, τ.

    The wheel torques are ``τ_r, τ_l = rF/2 ± rτ/b`` exactly; a robot is saturated when
    ``|F|`` or ``|τ|`` is at ``limits.force``/``limits.torque`` or a wheel torque is at an end
    of :func:`wheel_torque_range` at the logged wheel speed (within rounding).

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> par = pack([Robot()], DiffDriveParams(wheel_torque_max=1.0), Limits())
    >>> body = np.zeros((2, 1, 5))
    >>> saturation(par, body, np.array([[20.0], [10.0]]), np.zeros((2, 1))).tolist()
    [[True], [False]]
    """
    body = np.asarray(body, dtype=float)
    force = np.asarray(force, dtype=float)
    torque = np.asarray(torque, dtype=float)
    r, b = par[:, P_R], par[:, P_B]
    out = on_limit(force, par[:, P_FMAX]) | on_limit(torque, par[:, P_TMAX])
    torques = (0.5 * r * force + r / b * torque, 0.5 * r * force - r / b * torque)
    scale = np.maximum(np.abs(torques[0]), np.abs(torques[1]))
    tol = 1e-9 * np.where(np.isfinite(par[:, P_TW]), par[:, P_TW], scale)
    for tw, w in zip(torques, wheel_speeds(par, body[..., 3], body[..., 4]), strict=True):
        lo, hi = wheel_torque_range(par[:, P_TW], par[:, P_WW], w)
        out |= (tw >= hi - tol) | (tw <= lo + tol)
    return out


# --- the compiled functions of the model contract --------------------------------------------


@nb.njit(cache=True, inline="always", error_model="numpy")
def _wheel_range(torque_max, speed_max, w):
    """Compiled :func:`wheel_torque_range` for one wheel."""
    spin = abs(w)
    if spin >= speed_max:
        drive = 0.0
    elif torque_max == math.inf:
        drive = math.inf
    else:
        drive = torque_max * (1.0 - spin / speed_max)
    if w > 0.0:
        return -torque_max, drive
    if w < 0.0:
        return -drive, torque_max
    return -torque_max, torque_max


@nb.njit(cache=True, inline="always", error_model="numpy")
def _diff_drive_actuate_one(par, s, nu_x, nu_y, u):
    v = s[3]
    w = s[4]
    c, sn = cos_sin(par, s[2])  # the hand point's, at the same heading: cached
    L = par[P_LA]
    r = par[P_R]
    b = par[P_B]
    fric = par[P_C]
    # Eq. 2 (ḧ = ν) plus the friction at this state, with the m, J, L the inversion assumes
    force = par[P_MA] * (nu_x * c + nu_y * sn + L * w * w) + 2.0 * fric * v / (r * r)
    torque = (par[P_JA] / L) * (-nu_x * sn + nu_y * c - v * w) + fric * b * b * w / (2.0 * r * r)
    f_max = par[P_FMAX]
    t_max = par[P_TMAX]
    f = min(f_max, max(-f_max, force))
    t = min(t_max, max(-t_max, torque))
    clipped = f != force or t != torque
    tr = 0.5 * r * f + (r / b) * t
    tl = 0.5 * r * f - (r / b) * t
    lo, hi = _wheel_range(par[P_TW], par[P_WW], (v + 0.5 * b * w) / r)
    tr_c = min(hi, max(lo, tr))
    lo, hi = _wheel_range(par[P_TW], par[P_WW], (v - 0.5 * b * w) / r)
    tl_c = min(hi, max(lo, tl))
    if tr_c != tr or tl_c != tl:
        clipped = True
        f = (tr_c + tl_c) / r
        t = 0.5 * b * (tr_c - tl_c) / r
        # A wheel cut on its driving side only (speed limit) can leave a larger |F| or |τ|
        # than the body limits allow: scale both wheels back (0 is in each wheel's range).
        k = 1.0
        if abs(f) > f_max:
            k = f_max / abs(f)
        if abs(t) > t_max:
            k = min(k, t_max / abs(t))
        tr_c *= k
        tl_c *= k
        f *= k
        t *= k
    u[U_IN0] = tr_c
    u[U_IN1] = tl_c
    u[U_F] = f
    u[U_TAU] = t
    u[U_SATURATED] = 1.0 if clipped else 0.0


@nb.njit(ACTUATE_SIGNATURE, cache=True, error_model="numpy")
def diff_drive_actuate(par, s, nu, u, i0, i1):
    for i in range(i0, i1):
        _diff_drive_actuate_one(par[i], s[i], nu[i, 0], nu[i, 1], u[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _diff_drive_advance_one(par, s, u, dt, steps, trace):
    """Classical RK4 over the full state with the wheel torques held."""
    r = par[P_R]
    b = par[P_B]
    fric = par[P_C]
    # v̇ = acc − kv·v, ω̇ = alpha − kw·ω
    acc = (u[U_IN0] + u[U_IN1]) / (r * par[P_M])
    alpha = 0.5 * b * (u[U_IN0] - u[U_IN1]) / (r * par[P_J])
    kv = 2.0 * fric / (r * r * par[P_M])
    kw = fric * b * b / (2.0 * r * r * par[P_J])
    x = s[0]
    y = s[1]
    th = s[2]
    v = s[3]
    w = s[4]
    h = dt
    half = 0.5 * h
    record = trace.shape[0] >= steps
    for q in range(steps):
        # stage 1
        c1 = math.cos(th)
        s1 = math.sin(th)
        dv1 = acc - kv * v
        dw1 = alpha - kw * w
        # stage 2
        th2 = th + half * w
        v2 = v + half * dv1
        w2 = w + half * dw1
        c2 = math.cos(th2)
        s2 = math.sin(th2)
        dv2 = acc - kv * v2
        dw2 = alpha - kw * w2
        # stage 3
        th3 = th + half * w2
        v3 = v + half * dv2
        w3 = w + half * dw2
        c3 = math.cos(th3)
        s3 = math.sin(th3)
        dv3 = acc - kv * v3
        dw3 = alpha - kw * w3
        # stage 4
        th4 = th + h * w3
        v4 = v + h * dv3
        w4 = w + h * dw3
        c4 = math.cos(th4)
        s4 = math.sin(th4)
        dv4 = acc - kv * v4
        dw4 = alpha - kw * w4
        sixth = h / 6.0
        x += sixth * (v * c1 + 2.0 * (v2 * c2 + v3 * c3) + v4 * c4)
        y += sixth * (v * s1 + 2.0 * (v2 * s2 + v3 * s3) + v4 * s4)
        th += sixth * (w + 2.0 * (w2 + w3) + w4)
        v += sixth * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        w += sixth * (dw1 + 2.0 * (dw2 + dw3) + dw4)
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


@nb.njit(ADVANCE_SIGNATURE, cache=True, error_model="numpy")
def diff_drive_advance(par, s, u, dt, steps, i0, i1, trace):
    for i in range(i0, i1):
        _diff_drive_advance_one(par[i], s[i], u[i], dt, steps, trace[i])


DIFF_DRIVE = register_model(
    RobotModel(
        name="diff_drive",
        description="a two-wheel differential-drive robot driven by its wheel torques",
        params=DiffDriveParams,
        state_columns=STATE_COLUMNS,
        state_noise=("position", "position", "heading", "speed", "turn_rate"),
        inputs=("τ_r [N·m]", "τ_l [N·m]"),
        pack=pack,
        hand_kernel=unicycle_hand,
        actuate_kernel=diff_drive_actuate,
        advance_kernel=diff_drive_advance,
        view_kernel=unicycle_view,
        hand=hand,
        from_hand=from_hand,
        dynamics=dynamics,
        saturation=saturation,
    )
)
