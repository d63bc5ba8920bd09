"""What a robot model is, and the registry models plug into.

A robot model is the physics the laws steer: its state, its inputs, how it moves, and the
feedback linearization that turns the law's output ν (the hand point's desired acceleration)
into its inputs, so that ``ḧ = ν`` holds at the control tick. Like a law, a model is data
(declared parameters, a pydantic model of its ``model:`` section) plus compiled functions with
fixed signatures; the engine kernel receives those functions as first-class function values, so
the kernel is compiled and cached once for every model, and a new model plugs in by calling
:func:`register_model` — the engine is not touched.

The four compiled functions work on robots ``i0 ≤ i < i1`` of one team (``par (N, P)`` the
packed parameters, ``s (N, S)`` the states), so the engine makes one call per block of robots
rather than one per robot:

``hand(par, s, i0, i1, out)``
    hand point and velocity → ``out[i, 0:4] = hx, hy, hvx, hvy``;
``actuate(par, s, nu, u, i0, i1)``
    the linearization at the (measured) states ``s`` of the law's outputs ``nu (N, 2)``, with
    actuator limits → ``u[i, U_IN0], u[i, U_IN1]`` the model's two native inputs (held for the
    control period), ``u[i, U_F], u[i, U_TAU]`` the equivalent body force [N] and torque [N·m]
    that trajectory.parquet logs as ``F, tau``, ``u[i, U_SATURATED]`` 1.0 when a limit cut the
    command, else 0.0;
``advance(par, s, u, dt, steps, i0, i1, trace)``
    integrate ``steps`` physics steps of length ``dt`` with ``u`` held, in place; when
    ``trace.shape[1] >= steps`` also write robot i's state after step q into ``trace[i, q]``
    (the engine needs every step's state for delayed measurements);
``view(par, s, i0, i1, out)``
    the five body columns of the log, ``out[i, 0:5] = x, y, theta, v, omega``.

A model usually writes each as a per-robot function (``@numba.njit(inline="always")``) and a
short loop over ``i0 … i1`` compiled with the signature (see :mod:`~formationlab.models.unicycle`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import types
from pydantic import BaseModel

from formationlab.layout import MAX_STATE
from formationlab.registry import Registry

__all__ = [
    "ACTUATE_SIGNATURE",
    "ADVANCE_SIGNATURE",
    "HAND_SIGNATURE",
    "MODELS",
    "NOISE_KINDS",
    "VIEW_SIGNATURE",
    "RobotModel",
    "get_model",
    "model_names",
    "register_model",
]

_f8_2 = types.float64[:, ::1]
_f8_3 = types.float64[:, :, ::1]
_i8 = types.int64

HAND_SIGNATURE = types.void(_f8_2, _f8_2, _i8, _i8, _f8_2)
ACTUATE_SIGNATURE = types.void(_f8_2, _f8_2, _f8_2, _f8_2, _i8, _i8)
ADVANCE_SIGNATURE = types.void(_f8_2, _f8_2, _f8_2, types.float64, _i8, _i8, _i8, _f8_3)
VIEW_SIGNATURE = types.void(_f8_2, _f8_2, _i8, _i8, _f8_2)

#: The scenario's ``noise`` fields a model maps its state columns to.
NOISE_KINDS = ("position", "heading", "speed", "turn_rate", "none")

MODELS: Registry[RobotModel] = Registry("robot model", "model.name")


@dataclass(frozen=True)
class RobotModel:
    """A registered robot model.

    Parameters
    ----------
    name, description : str
        Registry key and one line for the documentation.
    params : type[pydantic.BaseModel]
        Strict pydantic model of the scenario's ``model:`` section (without ``name``): the
        model's own team-wide parameters with defaults, units and bounds.
    state_columns : tuple of str
        Names of the state vector's entries; the first two are always the body's position
        ``x, y`` [m] (the robot's disc is centred there).
    state_noise : tuple of str
        For each state column, the ``noise`` field (one of :data:`NOISE_KINDS`) whose
        standard deviation its measurement gets.
    inputs : tuple of str
        Names (with units) of the two native inputs, for the documentation.
    pack : callable
        ``pack(robots, params, limits) → (N, P)`` float array: what the compiled functions
        read as ``par`` (``robots`` the scenario's robot entries, ``limits`` its actuator
        limits).
    hand_kernel, actuate_kernel, advance_kernel, view_kernel
        The compiled functions (signatures :data:`HAND_SIGNATURE` …).
    hand : callable
        numpy ``hand(par (N, P), state (..., N, S)) → (..., N, 4)``.
    from_hand : callable
        numpy ``from_hand(par, hand (N, 2), hand_velocity (N, 2) or None, heading (N,))``
        → state ``(N, S)`` whose hand point (and velocity, if given) are those.
    dynamics : callable
        numpy ``dynamics(par, state (..., N, S), u (..., N, 2)) → ṡ``, the continuous model
        the compiled ``advance`` integrates (used by the fidelity tests).
    saturation : callable, optional
        numpy ``saturation(par, body (..., N, 5), force, torque, nu=None) → bool (..., N)``:
        which logged commands sit on a limit, recomputed from the log's body columns, F, τ and
        the law's ν (so a loaded run reports the same).

    Examples
    --------
    >>> import formationlab as fl
    >>> unicycle = fl.get_model("unicycle")
    >>> unicycle.state_columns, unicycle.inputs
    (('x', 'y', 'theta', 'v', 'omega'), ('F [N]', 'τ [N·m]'))
    >>> sc = fl.parse_scenario({"robots": {"count": 2}})
    >>> par = unicycle.pack(sc.robots, sc.model.params(), sc.limits)  # (N, P) for the kernels
    >>> state = np.array([[0.0, 0.0, 0.0, 1.0, 0.0], [2.0, 0.0, 0.0, 0.0, 0.0]])
    >>> unicycle.hand(par, state).tolist()  # hand point and velocity, L = 0.5 m ahead
    [[0.5, 0.0, 1.0, 0.0], [2.5, 0.0, 0.0, 0.0]]
    """

    name: str
    description: str
    params: type[BaseModel]
    state_columns: tuple[str, ...]
    state_noise: tuple[str, ...]
    inputs: tuple[str, str]
    pack: Callable[[Sequence[Any], BaseModel, Any], np.ndarray]
    hand_kernel: Any
    actuate_kernel: Any
    advance_kernel: Any
    view_kernel: Any
    hand: Callable[[np.ndarray, np.ndarray], np.ndarray]
    from_hand: Callable[..., np.ndarray]
    dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    saturation: Callable[..., np.ndarray] | None = None

    @property
    def state_size(self) -> int:
        return len(self.state_columns)

    def noise_vector(self, noise: Any) -> np.ndarray:
        """Per state column, the standard deviation from the scenario's ``noise`` section."""
        out = np.zeros(MAX_STATE)
        for k, kind in enumerate(self.state_noise):
            out[k] = 0.0 if kind == "none" else float(getattr(noise, kind))
        return out


def _compiled_with(kernel: Any, signature: Any) -> bool:
    return any(sig == signature.args for sig in getattr(kernel, "signatures", []))


def register_model(model: RobotModel) -> RobotModel:
    """Add a model to :data:`MODELS` (its kernels must be compiled with the fixed signatures).

    Examples
    --------
    The unicycle under a second name, registered for the duration of a ``with`` block only:

    >>> import dataclasses
    >>> import formationlab as fl
    >>> twin = dataclasses.replace(fl.get_model("unicycle"), name="unicycle-twin")
    >>> with fl.MODELS.temporarily():
    ...     _ = fl.register_model(twin)
    ...     fl.simulate({"model": {"name": "unicycle-twin"}, "integration": {"duration": 0.1}},
    ...                 ).scenario["model"]["name"]
    'unicycle-twin'
    >>> "unicycle-twin" in fl.model_names()
    False
    """
    for attr, sig in (
        ("hand_kernel", HAND_SIGNATURE),
        ("actuate_kernel", ACTUATE_SIGNATURE),
        ("advance_kernel", ADVANCE_SIGNATURE),
        ("view_kernel", VIEW_SIGNATURE),
    ):
        if not _compiled_with(getattr(model, attr), sig):
            raise TypeError(f"robot model {model.name!r}: {attr} must be compiled with {sig}")
    if not 1 <= model.state_size <= MAX_STATE:
        raise ValueError(f"robot model {model.name!r}: 1 to {MAX_STATE} state columns")
    if len(model.state_noise) != model.state_size or not set(model.state_noise) <= set(NOISE_KINDS):
        raise ValueError(f"robot model {model.name!r}: one noise kind per state column")
    return MODELS.register(model.name, model)


def get_model(name: str) -> RobotModel:
    """The registered robot model called ``name`` (UnknownNameError with did-you-mean).

    Examples
    --------
    >>> import formationlab as fl
    >>> fl.get_model("diff_drive").inputs
    ('τ_r [N·m]', 'τ_l [N·m]')
    >>> try:
    ...     fl.get_model("unicycel")
    ... except fl.UnknownNameError as err:
    ...     print(err.hint)
    did you mean 'unicycle'?
    """
    return MODELS.get(name)


def model_names() -> list[str]:
    """The names of the registered robot models, in registration order.

    Examples
    --------
    >>> import formationlab as fl
    >>> fl.model_names()
    ['unicycle', 'diff_drive', 'double_integrator']
    """
    return MODELS.names()
