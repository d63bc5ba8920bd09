"""What a control law is, and the registry laws plug into.

A law is data (its gains, declared as :class:`GainSpec`) plus one compiled per-robot function
with the fixed signature :data:`LAW_SIGNATURE`. The engine kernel receives that function as a
first-class function value, so the kernel is compiled and cached once for every law, and a new
law plugs in by calling :func:`register_law` — the engine is not touched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import types

from formationlab.errors import ConfigError, UnknownNameError
from formationlab.registry import Registry

__all__ = [
    "LAWS",
    "LAW_SIGNATURE",
    "GainSpec",
    "Law",
    "LinearLaw",
    "filter_matrices",
    "get_law",
    "law_names",
    "register_law",
]

_f8_1d = types.float64[::1]
_f8_2d = types.float64[:, ::1]
_i8_1d = types.int64[::1]

#: ``law(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1)`` — robots ``i0 ≤ i < i1`` of a
#: team at one control tick. ``eh, ev`` (N, 2): each robot's own position/velocity error as it
#: measured them; robot i's neighbours are ``idx[ptr[i]:ptr[i+1]]`` and ``nh[e], nv[e]`` (E, 2)
#: are the errors that reached it over edge e; ``state`` (N, S): per-robot law state, advanced
#: in place to the next tick; ``nu`` (N, 2): output, rows i0…i1−1 written by the law.
#: The engine calls it once for the whole team (synchronous order) or once per robot
#: (sequential order), so a law must only touch rows i0…i1−1.
LAW_SIGNATURE = types.void(
    _f8_1d,
    _f8_2d,
    _f8_2d,
    _i8_1d,
    _i8_1d,
    _f8_2d,
    _f8_2d,
    _f8_2d,
    _f8_2d,
    types.int64,
    types.int64,
)

LAWS: Registry[Law] = Registry("law", "law.name")


@dataclass(frozen=True)
class GainSpec:
    """One gain of a law.

    Parameters
    ----------
    name : str
        The symbol used in scenario files (the law's equation in docs/laws.md), e.g. ``"kg"``.
    default : float or list
        Default value (a scalar, or a 2×2 nested list).
    matrix : bool
        Whether a 2×2 matrix is accepted (a scalar ``s`` then means ``s·I``).
    require : str
        ``"pd"`` positive definite, ``"psd"`` positive semidefinite, ``"hurwitz"``
        (all eigenvalues in the open left half plane), ``"positive"`` scalar > 0,
        ``"nonnegative"`` scalar ≥ 0.
    doc : str
        One line for the documentation.
    tunable : bool
        Whether gain tuning searches it by default (structural parameters, such as a filter
        matrix or a saturation slope, are not).

    Examples
    --------
    >>> import formationlab as fl
    >>> kg = fl.get_law("coupled").gains[0]
    >>> kg.name, kg.default, kg.matrix, kg.require, kg.tunable
    ('kg', 1.0, True, 'pd', True)
    >>> fl.get_law("coupled").parse_gains({"kg": [[2.0, 0.0], [0.0, 1.0]]})["kg"].tolist()
    [[2.0, 0.0], [0.0, 1.0]]
    """

    name: str
    default: Any
    matrix: bool
    require: str
    doc: str
    tunable: bool = True


@dataclass(frozen=True)
class LinearLaw:
    """A law's small-error linearization, used by :mod:`formationlab.analysis.predict`.

    ``ν_i = −own_p e_i − own_d ė_i − Σ_j [nbr_p (e_i − e_j) + nbr_d (ė_i − ė_j)] − filter_out x̂_i``
    with an optional filter ``x̂̇_i = filter_A x̂_i + e_i`` (all 2×2).

    Examples
    --------
    The saturated law linearizes to the coupled law without velocity coupling
    (``tanh(k x) ≈ k x``):

    >>> import formationlab as fl
    >>> law = fl.get_law("saturated")
    >>> lin = law.linear(law.parse_gains({}))
    >>> lin.own_p.tolist(), lin.own_d.tolist(), lin.nbr_d.tolist(), lin.filter_A
    ([[1.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [0.0, 2.0]], [[0.0, 0.0], [0.0, 0.0]], None)
    """

    own_p: np.ndarray
    own_d: np.ndarray
    nbr_p: np.ndarray
    nbr_d: np.ndarray
    filter_A: np.ndarray | None = None
    filter_out: np.ndarray | None = None


@dataclass(frozen=True)
class Law:
    """A registered control law.

    ``pack(gains, control_period)`` turns validated gains into the kernel's flat parameter
    vector; ``initial_state(gains, position_error)`` gives the per-robot law state at t = 0
    from the initial position errors ``(N, 2)``; ``resolve(gains)`` returns the gains as plain
    data for ``scenario.yaml`` (with anything derived, e.g. the passivity ``P``);
    ``nu_bound(gains, max_degree)`` is a per-axis bound on the law's output without
    feed-forward, or None when the law is unbounded; ``linear(gains)`` its small-error
    :class:`LinearLaw` (None: the law cannot be analysed in closed form).

    Examples
    --------
    >>> import formationlab as fl
    >>> law = fl.get_law("coupled")
    >>> law.equation, law.gain_names(), law.defaults()["dg"]
    ('paper Eq. 3', ['kg', 'dg', 'kf', 'df'], 2.0)
    >>> gains = law.parse_gains({"kg": 2})  # validated, the defaults filled in
    >>> law.resolved(gains)
    {'kg': 2.0, 'dg': 2.0, 'kf': 0.5, 'df': 0.5}
    >>> law.pack(gains, 0.01)[:4].tolist()  # the kernel's parameters: K_G as a row-major 2×2
    [2.0, 0.0, 0.0, 2.0]
    """

    name: str
    description: str
    equation: str
    gains: tuple[GainSpec, ...]
    kernel: Any
    state_size: int
    pack: Callable[[dict, float], np.ndarray]
    initial_state: Callable[[dict, np.ndarray], np.ndarray] | None = None
    check: Callable[[dict, str], dict | None] | None = None
    resolve: Callable[[dict], dict] | None = None
    nu_bound: Callable[[dict, int], float] | None = None
    linear: Callable[[dict], LinearLaw] | None = None
    derived: tuple[str, ...] = field(default=())

    def gain_names(self) -> list[str]:
        return [g.name for g in self.gains]

    def tunable_gains(self) -> list[str]:
        """The gains tuning searches by default (declared ``tunable``)."""
        return [g.name for g in self.gains if g.tunable]

    def defaults(self) -> dict[str, Any]:
        """The default gains as plain data."""
        return {g.name: g.default for g in self.gains}

    def parse_gains(self, given: Mapping[str, Any], prefix: str = "law") -> dict[str, Any]:
        """Validate user gains, fill defaults, return floats / 2×2 arrays.

        Unknown names are an error (with "did you mean"); keys listed in ``derived`` (e.g. the
        solved ``P`` found in a resolved scenario) are accepted and recomputed.
        """
        specs = {g.name: g for g in self.gains}
        for key in given:
            if key not in specs and key not in self.derived:
                raise UnknownNameError(f"{prefix}.{key}", key, [*specs, "name", "feedforward"])
        out: dict[str, Any] = {}
        for spec in self.gains:
            value = given.get(spec.name, spec.default)
            out[spec.name] = _parse_gain(spec, value, f"{prefix}.{spec.name}")
        if self.check is not None:
            # a check may derive values (the passivity P): computed once, kept with the gains
            out.update(self.check(out, prefix) or {})
        return out

    def resolved(self, gains: dict[str, Any]) -> dict[str, Any]:
        """Gains as plain YAML-able data (scalars stay scalars, matrices become lists)."""
        plain = {k: _plain(v) for k, v in gains.items()}
        if self.resolve is not None:
            plain.update({k: _plain(v) for k, v in self.resolve(gains).items()})
        return plain


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [[float(a) for a in row] for row in value]
    return float(value)


def _numeric(value: Any) -> bool:
    """A number, or nested lists of numbers — never a string or a boolean (strict schema)."""
    if isinstance(value, list | tuple):
        return all(_numeric(v) for v in value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _parse_gain(spec: GainSpec, value: Any, path: str) -> Any:
    what = "a number" + (" or a 2×2 matrix" if spec.matrix else "")
    finite = "a finite number" + (" or a finite 2×2 matrix" if spec.matrix else "")
    if not _numeric(value):
        raise ConfigError(path, value, what)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(path, value, what) from None
    if arr.ndim == 0:
        scalar = float(arr)
        if not math.isfinite(scalar):
            raise ConfigError(path, value, finite)
        _check_scalar(spec, scalar, path, value)
        return scalar
    if not spec.matrix or arr.shape != (2, 2):
        raise ConfigError(path, value, what)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(path, value, finite)
    _check_matrix(spec, arr, path, value)
    return arr


_SCALAR_RULES = {
    "pd": (lambda s: s > 0, "a gain > 0"),
    "positive": (lambda s: s > 0, "a gain > 0"),
    "psd": (lambda s: s >= 0, "a gain ≥ 0"),
    "nonnegative": (lambda s: s >= 0, "a gain ≥ 0"),
    "hurwitz": (lambda s: s < 0, "a number < 0 (a Hurwitz A = a·I)"),
}


def _check_scalar(spec: GainSpec, scalar: float, path: str, value: Any) -> None:
    ok, expected = _SCALAR_RULES[spec.require]
    if not ok(scalar):
        raise ConfigError(path, value, expected)


def _check_matrix(spec: GainSpec, arr: np.ndarray, path: str, value: Any) -> None:
    if spec.require == "hurwitz":
        eig = np.linalg.eigvals(arr)
        if not np.all(eig.real < 0):
            raise ConfigError(
                path, value, "a Hurwitz matrix (every eigenvalue with negative real part)"
            )
        return
    if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(arr).max()))):
        raise ConfigError(path, value, "a symmetric matrix")
    eig = np.linalg.eigvalsh(arr)
    if spec.require in ("pd", "positive") and not np.all(eig > 0):
        raise ConfigError(path, value, "a positive definite matrix")
    if spec.require in ("psd", "nonnegative") and not np.all(eig >= 0):
        raise ConfigError(path, value, "a positive semidefinite matrix")


def as_matrix(gain: Any) -> np.ndarray:
    """A validated gain as a 2×2 array (``s`` → ``s·I``)."""
    if isinstance(gain, np.ndarray):
        return gain
    return float(gain) * np.eye(2)


def filter_matrices(A: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x̂̇ = A x̂ + e``: ``Φ = e^{AT}``,
    ``Γ = A⁻¹(Φ − I)`` (for the engine's law parameters and the linear predictor alike).

    Examples
    --------
    >>> phi, gamma = filter_matrices(-np.eye(1), 1.0)
    >>> round(float(phi[0, 0]), 6), round(float(gamma[0, 0]), 6)
    (0.367879, 0.632121)
    """
    A = as_matrix(A)
    import scipy.linalg  # lazy: keeps start-up short

    phi = scipy.linalg.expm(A * period)
    gamma = np.linalg.solve(A, phi - np.eye(len(A)))
    return phi, gamma


def register_law(law: Law) -> Law:
    """Add a law to :data:`LAWS` (its kernel must have been compiled with LAW_SIGNATURE).

    Examples
    --------
    A law with the coupled law's kernel under another name, registered for the duration of a
    ``with`` block only:

    >>> import dataclasses
    >>> import formationlab as fl
    >>> twin = dataclasses.replace(fl.get_law("coupled"), name="coupled-twin")
    >>> with fl.LAWS.temporarily():
    ...     _ = fl.register_law(twin)
    ...     fl.law_names()
    ['coupled', 'passivity', 'saturated', 'coupled-twin']
    >>> "coupled-twin" in fl.LAWS
    False
    """
    if not any(sig == LAW_SIGNATURE.args for sig in getattr(law.kernel, "signatures", [])):
        raise TypeError(f"law {law.name!r}: kernel must be compiled with LAW_SIGNATURE")
    return LAWS.register(law.name, law)


def get_law(name: str) -> Law:
    """The registered law called ``name`` (UnknownNameError with did-you-mean otherwise).

    Examples
    --------
    >>> import formationlab as fl
    >>> fl.get_law("saturated").equation
    'paper Eq. 5'
    >>> try:
    ...     fl.get_law("coupld")
    ... except UnknownNameError as err:
    ...     print(err)
    law.name: got 'coupld', expected one of coupled, passivity, saturated (did you mean 'coupled'?)
    """
    return LAWS.get(name)


def law_names() -> list[str]:
    """The names of the registered laws, in registration order.

    Examples
    --------
    >>> import formationlab as fl
    >>> fl.law_names()
    ['coupled', 'passivity', 'saturated']
    """
    return LAWS.names()
