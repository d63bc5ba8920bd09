"""Robot model "double_integrator": a point mass pushed by a force, ``m ḧ = F``.

The model of much of the consensus literature. State per robot ``s = (x, y, vx, vy)``; the
hand point is the position itself (``L`` is not used), the native inputs are the force
components ``F_x, F_y`` [N]. The linearization is ``F = m ν``; ``limits.force`` bounds the
force's norm (a longer force is shortened, its direction kept), ``limits.torque`` does not
apply. A held force is integrated exactly.

A point mass has no heading and no torque, so the log's body columns are derived:
``theta = atan2(vy, vx)`` the direction of travel (0 at rest), ``v = |(vx, vy)|`` the speed,
``omega = 0``; ``F`` is the force's component along the direction of travel (along x at rest)
and ``tau = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numba as nb
import numpy as np

from formationlab._schema import Strict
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
    "DOUBLE_INTEGRATOR",
    "STATE_COLUMNS",
    "DoubleIntegratorParams",
    "dynamics",
    "from_hand",
    "hand",
    "pack",
    "view",
]

STATE_COLUMNS = ("x", "y", "vx", "vy")

# columns of the packed per-robot parameters
P_M = 0  # mass [kg]
P_FMAX = 1  # limit on |F| [N] (inf: none)


class DoubleIntegratorParams(Strict):
    """The point mass has no team-wide parameters: ``m`` comes from ``robots``, the force
    limit from ``limits.force``.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"model": {"name": "double_integrator"}, "limits": {"force": 5.0}})
    >>> type(sc.model.params()).__name__, sc.model.params().model_dump()
    ('DoubleIntegratorParams', {})
    """


def pack(robots: Sequence[Any], params: DoubleIntegratorParams, limits: Any) -> np.ndarray:
    """Per-robot parameter rows ``(N, 2)``: mass and force limit (``None`` → ∞).

    Examples
    --------
    >>> from formationlab.scenario import Limits, Robot
    >>> pack([Robot(m=2.0)], DoubleIntegratorParams(), Limits(force=3.0)).tolist()
    [[2.0, 3.0]]
    """
    f_max = math.inf if limits.force is None else float(limits.force)
    return np.array([[r.m, f_max] for r in robots], dtype=float).reshape(len(robots), 2)


def dynamics(par: np.ndarray, state: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time derivative ``(vx, vy, F_x/m, F_y/m)`` of the state under the force ``u``.

    Examples
    --------
    >>> dynamics(np.array([[2.0, np.inf]]), np.array([[0.0, 0.0, 1.0, -1.0]]),
    ...          np.array([[4.0, 0.0]])).tolist()
    [[1.0, -1.0, 2.0, 0.0]]
    """
    state = np.asarray(state, dtype=float)
    u = np.asarray(u, dtype=float)
    m = par[:, P_M]
    return np.stack([state[..., 2], state[..., 3], u[..., 0] / m, u[..., 1] / m], axis=-1)


def hand(par: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Hand point and velocity ``(..., N, 4)``: the position and velocity themselves.

    Examples
    --------
    >>> hand(np.array([[1.0, np.inf]]), np.array([[1.0, 2.0, 3.0, 4.0]])).tolist()
    [[1.0, 2.0, 3.0, 4.0]]
    """
    return np.array(state, dtype=float)[..., :4]


def from_hand(
    par: np.ndarray, hand: np.ndarray, hand_velocity: np.ndarray | None, heading: np.ndarray
) -> np.ndarray:
    """State ``(N, 4)`` at the hand point with the hand velocity (at rest if ``None``).

    A point mass has no heading: ``heading`` is not used.

    Examples
    --------
    >>> from_hand(np.array([[1.0, np.inf]]), np.array([[1.0, 2.0]]), None, np.zeros(1)).tolist()
    [[1.0, 2.0, 0.0, 0.0]]
    """
    state = np.zeros((len(par), 4))
    state[:, 0:2] = hand
    if hand_velocity is not None:
        state[:, 2:4] = hand_velocity
    return state


def view(par: np.ndarray, state: np.ndarray) -> np.ndarray:
    """The log's body columns ``(..., N, 5)``: x, y, direction of travel, speed, 0.

    Examples
    --------
    >>> view(np.array([[1.0, np.inf]]), np.array([[1.0, 2.0, 0.0, -3.0]])).round(4).tolist()
    [[1.0, 2.0, -1.5708, 3.0, 0.0]]
    """
    state = np.asarray(state, dtype=float)
    vx, vy = state[..., 2], state[..., 3]
    return np.stack(
        [state[..., 0], state[..., 1], np.arctan2(vy, vx), np.hypot(vx, vy), np.zeros_like(vx)],
        axis=-1,
    )


def saturation(par: np.ndarray, body: np.ndarray, force, torque, nu=None) -> np.ndarray:
    """Which logged commands ``(..., N)`` hit ``limits.force``: ``m |ν| > F_max`` (the logged F
    is only the force along the travel, so the law's logged ν decides)."""
    if nu is None:
        raise ValueError("double_integrator.saturation needs the logged nu (…, N, 2)")
    nu = np.asarray(nu, dtype=float)
    m = par[:, P_M]
    return np.hypot(m * nu[..., 0], m * nu[..., 1]) > par[:, P_FMAX]


# --- the compiled functions of the model contract --------------------------------------------


@nb.njit(cache=True, inline="always", error_model="numpy")
def _double_integrator_hand_one(par, s, out):
    for c in range(4):
        out[c] = s[c]


@nb.njit(HAND_SIGNATURE, cache=True, error_model="numpy")
def double_integrator_hand(par, s, i0, i1, out):
    for i in range(i0, i1):
        _double_integrator_hand_one(par[i], s[i], out[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _double_integrator_actuate_one(par, s, nu_x, nu_y, u):
    m = par[P_M]
    fx = m * nu_x
    fy = m * nu_y
    norm = math.hypot(fx, fy)
    f_max = par[P_FMAX]
    saturated = norm > f_max
    if saturated:
        # shorten, keep the direction
        fx *= f_max / norm
        fy *= f_max / norm
    u[U_IN0] = fx
    u[U_IN1] = fy
    speed = math.hypot(s[2], s[3])
    u[U_F] = (fx * s[2] + fy * s[3]) / speed if speed > 0.0 else fx
    u[U_TAU] = 0.0
    u[U_SATURATED] = 1.0 if saturated else 0.0


@nb.njit(ACTUATE_SIGNATURE, cache=True, error_model="numpy")
def double_integrator_actuate(par, s, nu, u, i0, i1):
    for i in range(i0, i1):
        _double_integrator_actuate_one(par[i], s[i], nu[i, 0], nu[i, 1], u[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _double_integrator_advance_one(par, s, u, dt, steps, trace):
    """Exact for a held force: ``x += dt (vx + dt ax / 2)``, ``vx += dt ax`` per step."""
    ax = u[U_IN0] / par[P_M]
    ay = u[U_IN1] / par[P_M]
    x = s[0]
    y = s[1]
    vx = s[2]
    vy = s[3]
    record = trace.shape[0] >= steps
    for q in range(steps):
        x += dt * (vx + 0.5 * dt * ax)
        y += dt * (vy + 0.5 * dt * ay)
        vx += dt * ax
        vy += dt * ay
        if record:
            trace[q, 0] = x
            trace[q, 1] = y
            trace[q, 2] = vx
            trace[q, 3] = vy
    s[0] = x
    s[1] = y
    s[2] = vx
    s[3] = vy


@nb.njit(ADVANCE_SIGNATURE, cache=True, error_model="numpy")
def double_integrator_advance(par, s, u, dt, steps, i0, i1, trace):
    for i in range(i0, i1):
        _double_integrator_advance_one(par[i], s[i], u[i], dt, steps, trace[i])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _double_integrator_view_one(par, s, out):
    out[0] = s[0]
    out[1] = s[1]
    out[2] = math.atan2(s[3], s[2])
    out[3] = math.hypot(s[2], s[3])
    out[4] = 0.0


@nb.njit(VIEW_SIGNATURE, cache=True, error_model="numpy")
def double_integrator_view(par, s, i0, i1, out):
    for i in range(i0, i1):
        _double_integrator_view_one(par[i], s[i], out[i])


DOUBLE_INTEGRATOR = register_model(
    RobotModel(
        name="double_integrator",
        description="a point mass pushed by a force, m ḧ = F (the consensus literature's model)",
        params=DoubleIntegratorParams,
        state_columns=STATE_COLUMNS,
        state_noise=("position", "position", "speed", "speed"),
        inputs=("F_x [N]", "F_y [N]"),
        pack=pack,
        hand_kernel=double_integrator_hand,
        actuate_kernel=double_integrator_actuate,
        advance_kernel=double_integrator_advance,
        view_kernel=double_integrator_view,
        hand=hand,
        from_hand=from_hand,
        dynamics=dynamics,
        saturation=saturation,
    )
)
