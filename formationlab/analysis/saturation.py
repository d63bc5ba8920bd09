"""Where the actuator limits bind: the forces and torques the linear model asks for.

The linear verdict is exact only while no actuator saturates. The lifted model
(:func:`~formationlab.analysis.predict.lift`) gives every tick's applied input ``u = U X``;
from the scenario's own initial error (hand points off their slots, robots at rest while the
reference moves) it is iterated until the response has died out, and the inversion turns
``u`` into what the robot is asked for: ``F = m̂ u∥`` along the heading and ``τ = (Ĵ/L̂) u⊥``
across it (Eq. 2 with the inversion's m̂, Ĵ, L̂; the ``Lω²`` and ``vω`` terms are of second
order about a straight cruise, and the held ``−v'ω'`` is in ``u⊥`` already). The model is
linear, so the peaks scale with the initial error: ``limit / peak`` is the fraction of this
initial error up to which no limit binds, and so up to which the linear verdict is the whole
story. Past it, :mod:`~formationlab.analysis.region` (simulation) says how large an error
still converges.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> sc = parse_scenario({"initial": {"position_noise": 0.5}, "limits": {"force": 4.0},
...                      "seed": 1})
>>> s = saturation(sc)
>>> round(s.force_peak, 2), s.binds, round(s.linear_up_to, 2)
(9.57, True, 0.42)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from formationlab.analysis.predict import _decoupled, _moving_axes, _setting, lift, lifted_size
from formationlab.layout import FR_PSI
from formationlab.scenario import Scenario

__all__ = ["Saturation", "saturation"]

#: Ticks the response is followed for, at most.
MAX_TICKS = 20_000
#: Largest lifted model followed (a tick is one dense product).
MAX_STATES = 2_000


@dataclass(frozen=True)
class Saturation:
    """Peak |F| and |τ| the linear model asks for, next to the limits.

    Examples
    --------
    >>> s = Saturation(force_peak=8.0, torque_peak=0.5, force_limit=4.0, torque_limit=None,
    ...                force_at=0.0, torque_at=0.3)
    >>> s.binds, s.linear_up_to  # up to half this initial error no limit binds
    (True, 0.5)
    """

    force_peak: float
    torque_peak: float
    force_limit: float | None
    torque_limit: float | None
    force_at: float  # when the force peaks [s]
    torque_at: float

    @property
    def linear_up_to(self) -> float | None:
        """The fraction of this initial error up to which no limit binds (None: no limits)."""
        ratios = [
            limit / peak
            for limit, peak in ((self.force_limit, self.force_peak),
                                (self.torque_limit, self.torque_peak))
            if limit is not None and peak > 0
        ]  # fmt: skip
        return min(ratios) if ratios else None

    @property
    def binds(self) -> bool:
        up_to = self.linear_up_to
        return up_to is not None and up_to < 1.0

    def as_dict(self) -> dict[str, Any]:
        def r(x: float | None) -> float | None:
            return None if x is None else round(float(x), 6)

        return {
            "force_peak_N": r(self.force_peak), "force_peak_at_s": r(self.force_at),
            "torque_peak_Nm": r(self.torque_peak), "torque_peak_at_s": r(self.torque_at),
            "force_limit_N": r(self.force_limit), "torque_limit_Nm": r(self.torque_limit),
            "binds": self.binds, "linear_up_to": r(self.linear_up_to),
        }  # fmt: skip


def _initial_errors(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """Each robot's (along, across) hand error and its rate in the reference's frame at t = 0,
    the step of the reference's velocity just after it (a motion waits at rest until t = 0,
    then moves: the first tick still sees it at rest), and its heading off the reference's."""
    from formationlab.compiled import desired_hand

    cs = scenario.compile()
    hand = cs.model.hand(cs.robot_par, cs.state0)
    want = desired_hand(cs.frame[0], cs.shapes[0])
    after = desired_hand(cs.frame[min(1, len(cs.frame) - 1)], cs.shapes[0])
    psi = float(cs.frame[0, FR_PSI])
    c, s = math.cos(psi), math.sin(psi)
    frame = np.array([[c, s], [-s, c]])  # world → (along, across)
    pos = (hand[:, :2] - want[:, :2]) @ frame.T
    vel = (hand[:, 2:4] - want[:, 2:4]) @ frame.T
    step = (after[:, 2:4] - want[:, 2:4]) @ frame.T
    heading = cs.state0[:, 2] - psi if cs.state0.shape[1] > 2 else np.zeros(len(pos))
    return pos, vel, step, heading


def saturation(scenario: Scenario) -> Saturation | None:
    """The peaks of F and τ along the linear response to the scenario's initial error; None
    where the model does not say (a point robot, gains that are not multiples of I, a team
    too large to follow).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> s = saturation(parse_scenario({"initial": {"offset": [0.5, 0.0]}}))
    >>> round(s.force_peak, 2), s.force_limit, s.linear_up_to
    (5.0, None, None)
    >>> saturation(parse_scenario({"model": {"name": "double_integrator"}})) is None
    True
    """
    s = _setting(scenario)
    if s.hand <= 0.0 or not _decoupled(s):
        return None
    pos, vel, step, heading = _initial_errors(scenario)
    from formationlab.models.unicycle import AssumedParams, assumed

    params = scenario.model.params()
    believed = (
        assumed(scenario.robots, params)
        if isinstance(params, AssumedParams)
        else np.array([[r.m, r.J, r.L] for r in scenario.robots], dtype=float)
    )
    force_gain = believed[:, 0]
    torque_gain = believed[:, 1] / believed[:, 2]
    axes = _moving_axes(s)
    if len(axes) == 1:  # one model serves both axes (at rest, an exact or even inversion)
        jobs = [(axes[0], 0), (axes[0], 1)]
    else:
        jobs = [(axis, 1 if axis.lateral or axis.axis == 1 else 0) for axis in axes]
    peaks = {0: (0.0, 0.0), 1: (0.0, 0.0)}
    duration = scenario.integration.duration
    first = np.zeros((len(pos), 2))  # the first tick's ν, (along, across)
    if any(lifted_size(axis) > MAX_STATES for axis, _ in jobs):
        return None  # a large team's full model would not fit
    for axis, k in jobs:
        lifted = lift(axis)
        X = _initial_state(axis, lifted, pos[:, k], vel[:, k], heading if axis.lateral else None)
        first[:, k] = (lifted.U - lifted.W) @ X
        # the first period: the tick-0 input held while the reference moves off (its
        # velocity steps): the error's rate now drops by the step; delayed samples of t = 0
        # keep the error the first tick saw
        jump = np.zeros_like(X)
        zdim = 3 if axis.lateral else 2
        jump[1 : axis.n * zdim : zdim] = step[:, k]
        X1 = lifted.matrix @ X
        now = slice(0, axis.n * zdim)  # the current errors (the history keeps t = 0's)
        X1[now] -= (lifted.base @ jump)[now]
        gain = force_gain if k == 0 else torque_gain
        peak, at = _peak(lifted, X1, gain, duration)
        if peak > peaks[k][0]:
            peaks[k] = (peak, lifted.period + at)
    # the first tick exactly (Eq. 2 at the initial state): a team that starts at rest behind a
    # moving reference is far from the cruise the model is linearized about, and its first
    # inputs are often the largest
    force, torque = _first_inputs(scenario, first, believed)
    for k, value in ((0, force), (1, torque)):
        if value >= peaks[k][0]:
            peaks[k] = (value, 0.0)
    limits = scenario.limits
    return Saturation(
        force_peak=peaks[0][0], torque_peak=peaks[1][0],
        force_limit=None if limits.force is None else float(limits.force),
        torque_limit=None if limits.torque is None else float(limits.torque),
        force_at=peaks[0][1], torque_at=peaks[1][1],
    )  # fmt: skip


def _first_inputs(scenario: Scenario, nu: np.ndarray, believed: np.ndarray) -> tuple[float, float]:
    """max |F| and |τ| of Eq. 2 at the initial state for the first tick's ν (given along and
    across the reference's heading), with the inversion's m̂, Ĵ, L̂."""
    cs = scenario.compile()
    psi = float(cs.frame[0, FR_PSI])
    state = cs.state0
    theta, v, w = state[:, 2] - psi, state[:, 3], state[:, 4]
    c, s = np.cos(theta), np.sin(theta)
    m, J, L = believed[:, 0], believed[:, 1], believed[:, 2]
    force = m * (nu[:, 0] * c + nu[:, 1] * s + L * w * w)
    torque = (J / L) * (-nu[:, 0] * s + nu[:, 1] * c - v * w)
    return float(np.abs(force).max()), float(np.abs(torque).max())


def _initial_state(axis, lifted, e, de, heading) -> np.ndarray:
    """The lifted state at t = 0: every delayed sample reads the start (the engine's history
    before t = 0 is the initial state), no input held yet, the passivity filter at rest on
    the initial error (the law's initial state)."""
    n = axis.n
    zdim = 3 if axis.lateral else 2
    z = np.zeros((n, zdim))
    z[:, 0], z[:, 1] = e, de
    if axis.lateral:
        z[:, 2] = heading
    q_max = max(math.ceil(max(axis.lat_own, axis.lat_nbr) / axis.steps), 0)
    X = np.zeros(len(lifted.base))
    for q in range(q_max + 1):
        X[q * n * zdim : (q + 1) * n * zdim] = z.ravel()
    if axis.filter_A is not None:
        a = float(axis.filter_A[0, 0])
        X[len(X) - n :] = -e / a  # x̂ = −A⁻¹ e: the filter's output starts in steady state
    return X


def _peak(lifted, X: np.ndarray, gain: np.ndarray, duration: float) -> tuple[float, float]:
    """The largest ``gain_i |u_i|`` over the response from X, and when."""
    M, U, T = lifted.matrix, lifted.U, lifted.period
    ticks = min(MAX_TICKS, max(1, math.ceil(duration / T)))
    best, when = 0.0, 0.0
    for k in range(ticks):
        u = np.abs(U @ X) * gain
        top = float(u.max())
        if top > best:
            best, when = top, k * T
        elif top < 1e-6 * best:
            break
        X = M @ X
    return best, when
