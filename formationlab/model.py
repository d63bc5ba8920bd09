"""Robot model: the force/torque unicycle (paper Eq. 1) and its hand-point linearization (Eq. 2).

State per robot ``s = (x, y, theta, v, omega)``, inputs ``(F, tau)``, parameters ``m, J, L``.
The hand point ``h = (x + L cos θ, y + L sin θ)`` obeys ``ḧ = ν`` exactly under
:func:`linearizing_inputs`. The numpy functions broadcast over any leading shape
``(..., 5)``; the ``*_scalar`` variants are the compiled per-robot versions the engine uses.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "STATE_COLUMNS",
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
    """Hand point ``h = (x + L cos θ, y + L sin θ)``, shape ``(..., 2)``."""
    state = np.asarray(state, dtype=float)
    theta = state[..., 2]
    return np.stack([state[..., 0] + L * np.cos(theta), state[..., 1] + L * np.sin(theta)], axis=-1)


def hand_velocity(state: np.ndarray, L) -> np.ndarray:
    """Hand velocity ``ḣ = (v cos θ − Lω sin θ, v sin θ + Lω cos θ)``, shape ``(..., 2)``."""
    state = np.asarray(state, dtype=float)
    theta, v, omega = state[..., 2], state[..., 3], state[..., 4]
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([v * c - L * omega * s, v * s + L * omega * c], axis=-1)


def hand_acceleration(state: np.ndarray, force, torque, m, J, L) -> np.ndarray:
    """Hand acceleration ``ḧ`` produced by the inputs ``(F, τ)``, computed from Eq. 1 directly.

    Differentiating ``ḣ`` gives
    ``ḧ = (F/m) e_θ + L (τ/J) e_θ⊥ + v ω e_θ⊥ − L ω² e_θ`` with ``e_θ = (cos θ, sin θ)``.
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
    """Body position ``(x, y)`` of a robot whose hand point is ``hand`` at heading ``θ``."""
    theta = np.asarray(theta, dtype=float)
    heading = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.asarray(hand, dtype=float) - np.asarray(L, dtype=float)[..., None] * heading


# --- compiled per-robot versions used inside the engine kernel -------------------------------


@nb.njit(cache=True, inline="always")
def _small_angle_cos_sin(delta: float) -> tuple[float, float]:
    """cos and sin of an angle |δ| ≤ 0.05 by Taylor series (error < 1e-19 there).

    The RK4 stages need cos/sin at θ + δ with δ = O(ω dt); rotating the step's one
    (cos θ, sin θ) by δ saves six transcendental calls per robot-step.
    """
    d2 = delta * delta
    c = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    s = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
    return c, s


@nb.njit(cache=True, inline="always")
def _cos_sin_shifted(c0: float, s0: float, theta0: float, delta: float) -> tuple[float, float]:
    if abs(delta) <= 0.05:
        cd, sd = _small_angle_cos_sin(delta)
        return c0 * cd - s0 * sd, s0 * cd + c0 * sd
    return math.cos(theta0 + delta), math.sin(theta0 + delta)


@nb.njit(cache=True, inline="always")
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


@nb.njit(cache=True, inline="always")
def linearize_scalar(theta, v, omega, nu_x, nu_y, m, J, L):
    """Scalar form of :func:`linearizing_inputs` for the kernel."""
    c = math.cos(theta)
    s = math.sin(theta)
    force = m * (nu_x * c + nu_y * s + L * omega * omega)
    torque = (J / L) * (-nu_x * s + nu_y * c - v * omega)
    return force, torque
