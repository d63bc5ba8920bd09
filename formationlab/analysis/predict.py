"""Predict — and explain — whether a setting converges, oscillates or diverges, before running it.

The engine's controller is linear near the formation (every law has a small-error
:class:`~formationlab.laws.base.LinearLaw`), and the hand point obeys ḧ = ν exactly at the
control ticks. So the whole team, with its real control period (zero-order hold), its own and
neighbour latency (rounded to dt like the engine), its update order (synchronous or sequential)
and its topology, is a linear discrete-time system at the tick rate:

    X_{k+1} = M X_k,   X = [z_k, z_{k−1}, …, z_{k−Q}, ν_{k−1}, …, ν_{k−Q}, x̂_k]

with ``z = (e, ė)`` each robot's error and velocity error. Its spectral radius ρ(M) decides:
ρ < 1 converges (at the rate −ln ρ / T), ρ > 1 diverges; the dominant eigenvalue's angle gives
the oscillation frequency. :meth:`Prediction.explain` re-solves without each suspect (latency,
slow sampling, sequential order, K_F) to say which one is responsible.

A team whose robots all have the same number of neighbours on an undirected graph (a ring, a
complete graph) in synchronous order splits into one small model per eigenvector of the
adjacency (:func:`adjacency_modes`): 200 robots with 0.2 s of latency are 101 models of 63
states instead of one of 8 800 — the same dominant eigenvalue, in a fraction of a second.

The operating point is the reference's cruise: a team at rest is a double integrator per
axis; a team of hand-point robots cruising straight at v has, across the motion, the heading's
dynamics and the engine's inversion at the delayed measurement (:func:`_lateral_plant`).

An inversion that assumes the wrong m, J or L (``model.assumed_*``) scales the input of each
axis (:func:`inversion_scales`).

Feed-forward off (the paper's own form) changes only the equilibrium of a cruising team (it
settles lagging its slots, ``D_G v / K_G`` for the coupled law), not the error's dynamics
about it: the same model.

Not modelled: packet loss (see :mod:`~formationlab.analysis.loss` for its mean-square
stability), actuator limits (see :mod:`~formationlab.analysis.saturation` for where they
bind), sensor noise, saturation beyond the small-error slope, speed changes along a path,
and, on an arc without feed-forward, the team's offset from its slots' radii.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> p = predict(parse_scenario({"comms": {"latency_own": 0.5, "latency_neighbour": 0.5}}))
>>> p.verdict
'diverges'
>>> predict(parse_scenario({})).verdict
'converges'
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from formationlab.errors import ConfigError
from formationlab.laws.base import filter_matrices
from formationlab.scenario import Scenario

__all__ = ["Lifted", "Prediction", "lift", "lifted_size", "predict", "transition_matrix"]

#: Largest lifted model solved densely; larger ones by ARPACK for the few eigenvalues of largest
#: modulus (a 5-robot team on an arc with 0.25 s latency, 515 states: 0.25 s dense, 30 ms)
_DENSE_LIMIT = 300
#: Ticks a latency may span in the sampling suspect of :meth:`Prediction.explain`.
_FAST_TICKS = 20


@dataclass(frozen=True)
class _Setting:
    """The parts of a scenario the linear model depends on."""

    n: int
    ptr: np.ndarray
    idx: np.ndarray
    own_p: np.ndarray
    own_d: np.ndarray
    nbr_p: np.ndarray
    nbr_d: np.ndarray
    filter_A: np.ndarray | None
    filter_out: np.ndarray | None
    dt: float
    steps: int  # physics steps per control tick
    lat_own: int  # steps
    lat_nbr: int
    sequential: bool
    ring: bool = False  # the scenario's topology is the ring (its modes in closed form)
    speed: float = 0.0  # the operating point: the reference's cruise speed [m/s] ...
    hand: float = 0.0  # ... and the hand point's distance L (0: no heading dynamics) [m]
    lateral: bool = False  # this model is of the axis across the motion (see _lateral_plant)
    speeds: tuple[float, ...] | None = None  # per robot, on an arc (each at its own radius)
    straight: bool = True  # the reference cruises straight somewhere (not only on arcs) ...
    arcs: tuple[tuple[float, ...], ...] = ()  # ... and each robot's speed on each of its arcs
    degree: float | None = None  # a mode's model: every robot's degree ...
    weight: float | None = None  # ... and the weight of its one (self) edge, an eigenvalue of A
    inversion: tuple[tuple[float, float], ...] | None = None  # per robot (α, β), see below
    heading: float = 0.0  # the reference's heading at the operating point [rad]
    axis: int = 0  # a one-axis model's axis: 0 along the heading, 1 across it


def _setting(scenario: Scenario, gains: dict | None = None) -> _Setting:
    """The linear model's inputs; ``gains`` (validated) replace the scenario's law gains."""
    cs = scenario.compile()
    law = cs.law
    if law.linear is None:
        raise ConfigError("law.name", law.name, "a law with a linear model (LinearLaw)")
    lin = law.linear(dict(cs.gains) if gains is None else gains)
    topo = cs.topology
    g = cs.timing
    return _Setting(
        n=cs.n_robots,
        ptr=topo.ptr,
        idx=topo.idx,
        own_p=lin.own_p,
        own_d=lin.own_d,
        nbr_p=lin.nbr_p,
        nbr_d=lin.nbr_d,
        filter_A=lin.filter_A,
        filter_out=lin.filter_out,
        dt=g.dt,
        steps=g.steps_per_tick,
        lat_own=g.latency_own_steps,
        lat_nbr=g.latency_neighbour_steps,
        sequential=scenario.comms.order == "sequential",
        ring=scenario.topology == "ring",
        speed=cruise_speed(scenario),
        straight=_cruises_straight(scenario),
        arcs=tuple(speeds for _, _, speeds in arcs(scenario)),
        hand=_hand_distance(scenario),
        inversion=inversion_scales(scenario),
        heading=float(scenario.motion.start[2]),
    )


def inversion_scales(scenario: Scenario) -> tuple[tuple[float, float], ...] | None:
    """Per robot ``(α, β)``: how much of ν the hand gets along and across its heading when the
    inversion assumes m̂, Ĵ, L̂ (``model.assumed_*``) for a robot of m, J, L whose hand is
    measured at L. From ḧ = (F/m − Lω²) e_θ + (vω + Lτ/J) e_θ⊥ with Eq. 2's F and τ:
    ``α = m̂/m``, ``β = L Ĵ / (L̂ J)`` (the rest is of second order about the operating
    point, or a constant offset on an arc). None when the inversion is exact.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> inversion_scales(parse_scenario({"model": {"assumed_m": 12.0, "assumed_J": 0.5}}))[0]
    (1.2, 0.5)
    """
    from formationlab.models.unicycle import AssumedParams, assumed

    params = scenario.model.params()
    if not isinstance(params, AssumedParams) or _hand_distance(scenario) == 0.0:
        return None
    robots = scenario.robots
    believed = assumed(robots, params)
    true = np.array([[r.m, r.J, r.L] for r in robots], dtype=float)
    along = believed[:, 0] / true[:, 0]
    across = true[:, 2] * believed[:, 1] / (believed[:, 2] * true[:, 1])
    if np.allclose(along, 1.0, rtol=0, atol=1e-12) and np.allclose(across, 1.0, rtol=0, atol=1e-12):
        return None
    return tuple((float(a), float(b)) for a, b in zip(along, across, strict=True))


def cruise_speed(scenario: Scenario) -> float:
    """The speed the reference moves at, straight (the operating point the model is
    linearized about): 0 at rest, the velocity's norm, or a path's cruise speed."""
    mo = scenario.motion
    if mo.kind == "constant_velocity":
        return float(math.hypot(*mo.velocity))
    if mo.kind == "path":
        return float(mo.cruise_speed)
    return 0.0


def _turns(scenario: Scenario) -> list[tuple[float, float]]:
    """The path's arcs as (radius, +1 for a left turn or −1 for a right one)."""
    mo = scenario.motion
    if mo.kind != "path":
        return []
    return [
        (float(p["radius"]), 1.0 if p["kind"] == "turn_left" else -1.0)
        for p in mo.path  # validated primitives, as dicts
        if p["kind"] in ("turn_left", "turn_right")
    ]


def _cruises_straight(scenario: Scenario) -> bool:
    """Whether the reference moves straight anywhere (a path not made of arcs only)."""
    mo = scenario.motion
    return mo.kind != "path" or len(_turns(scenario)) < len(mo.path)


def arcs(scenario: Scenario) -> list[tuple[float, float, tuple[float, ...]]]:
    """Each distinct arc of the path as (radius, side: +1 left, every robot's speed on it).
    A robot's slot turns about the arc's centre (at ``(0, ±R)`` in the formation frame) at
    the formation's rate v/R, so a robot at distance ρ_i from the centre moves at
    ``v ρ_i / R`` (on a 5 m arc the outer robot of a 6 m wide line is four times as fast as
    the inner one)."""
    turns = sorted(set(_turns(scenario)))
    if not turns:
        return []
    v = cruise_speed(scenario)
    slots = np.asarray(scenario.shapes()[0], dtype=float)
    return [
        (radius, side,
         tuple(float(x) for x in v * np.hypot(slots[:, 0], radius - side * slots[:, 1]) / radius))
        for radius, side in turns
    ]  # fmt: skip


def _hand_distance(scenario: Scenario) -> float:
    """L of a robot steered at its hand point (its heading has dynamics of its own); 0 for a
    robot that is a point (the double integrator)."""
    if scenario.model.name == "double_integrator":
        return 0.0
    hands = {getattr(robot, "L", None) for robot in scenario.robots}
    if len(hands) != 1 or None in hands:
        return 0.0  # robots that differ are outside the model (it assumes them alike)
    return float(hands.pop())


def _lateral_plant(
    v: float, L: float, gain: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand point across the motion of a unicycle cruising at ``v``, linearized.

    State (e, ė, δθ): lateral error, its rate, heading deviation. The hand moves sideways at
    ``ė = v δθ + L δω``, so ``δω = (ė − v δθ)/L``. The engine inverts the dynamics at the
    robot's *measured* state: its ``τ`` cancels ``v'ω'`` of the measurement (latency_own old,
    held over the period), while the robot turns with ``vω`` now, so
    ``ë = ν + v δω(t) − v δω'``: the plant gets ``v/L (ė − v δθ)`` and the held input
    ``−v/L (ė' − v δθ')`` (returned as the row W on the measured state: the applied input
    is ``u = ν + W z'``, entering through B). An inversion with wrong J or L (``gain`` = β
    of :func:`inversion_scales`) scales its whole τ, so B: ``ë = v δω + β (ν − v δω')``.
    """
    a = np.array([[0.0, 1.0, 0.0], [0.0, v / L, -v * v / L], [0.0, 1.0 / L, -v / L]])
    b = np.array([[0.0], [gain], [0.0]])
    w = -(v / L) * np.array([[0.0, 1.0, -v]])
    return a, b, w


def _input_matrices(s: _Setting, d: int) -> list[np.ndarray]:
    """Per robot, the hand's acceleration per unit ν on this model's axes (d × d): I for an
    exact inversion; on one axis, α along the heading or β across it; on both, the
    reference heading's rotation of diag(α, β)."""
    if s.inversion is None:
        return [np.eye(d)] * s.n
    if d == 1:
        k = 1 if s.lateral else s.axis
        return [np.array([[scales[k]]]) for scales in s.inversion]
    c, sn = math.cos(s.heading), math.sin(s.heading)
    rot = np.array([[c, -sn], [sn, c]])
    return [rot @ np.diag(scales) @ rot.T for scales in s.inversion]


def _decoupled(s: _Setting) -> bool:
    """All gains are multiples of I: the x and y axes can be analysed separately (and alike)."""
    mats = [s.own_p, s.own_d, s.nbr_p, s.nbr_d]
    if s.filter_A is not None:
        mats += [s.filter_A, s.filter_out]
    return all(np.allclose(m, m[0, 0] * np.eye(2)) for m in mats)


@functools.lru_cache(maxsize=4096)
def _held(plant: tuple[bytes, bytes, int, int], tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The plant ``(A, B)`` over ``tau`` seconds with its input held: ``(e^{Aτ}, ∫ e^{As}B)``
    (exact, from one matrix exponential; cached: a search asks for the same few again)."""
    import scipy.linalg

    a_bytes, b_bytes, zdim, d = plant
    aug = np.zeros((zdim + d, zdim + d))
    aug[:zdim, :zdim] = np.frombuffer(a_bytes).reshape(zdim, zdim)
    aug[:zdim, zdim:] = np.frombuffer(b_bytes).reshape(zdim, d)
    e = scipy.linalg.expm(aug * tau)
    phi, gamma = e[:zdim, :zdim], e[:zdim, zdim:]
    phi.setflags(write=False)
    gamma.setflags(write=False)
    return phi, gamma


@dataclass(frozen=True)
class Lifted:
    """The lifted model of one setting in pieces: ``M = base + inputs @ U`` with this tick's
    applied inputs ``u = U X``. In synchronous order (no input depends on another of the
    same tick) ``U = own + Σ_e gains_e @ messages_e``: each directed edge e (robot i hears
    robot j) carries j's (position, velocity) error as sampled this tick, ``messages_e X``
    (2d rows), weighted into i's input by ``gains_e`` (d × 2d) — what a lost message
    replaces by the last one received (:mod:`~formationlab.analysis.loss`).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1}})
    >>> s = _setting(sc)
    >>> m = lift(s)
    >>> m.base.shape, m.d, len(m.edges)  # one axis (decoupled gains), a ring's 6 directed edges
    ((6, 6), 1, 6)
    >>> bool(np.allclose(m.base + m.inputs @ m.U, transition_matrix(s)[0]))
    True
    """

    base: np.ndarray  # dim × dim
    inputs: np.ndarray  # dim × n·d
    own: np.ndarray  # n·d × dim: the inputs without the neighbours' messages
    edges: tuple[tuple[int, int], ...]  # (i, j) per directed edge, in CSR order
    messages: np.ndarray  # E × 2d × dim
    gains: np.ndarray  # E × d × 2d
    U: np.ndarray  # n·d × dim: the inputs with every message received
    W: np.ndarray  # n·d × dim: of those, what the inversion adds from the measured state
    d: int
    period: float

    @property
    def matrix(self) -> np.ndarray:
        return self.base + self.inputs @ self.U


def lifted_size(s: _Setting) -> int:
    """The number of states of :func:`lift`'s model, without building it.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1}})
    >>> s = _setting(sc)
    >>> lifted_size(s)
    6
    >>> lifted_size(_setting(sc.with_overrides({"comms.latency_own": 0.2})))  # 2 ticks held
    24
    """
    d = 1 if _decoupled(s) else 2
    zdim = 3 if s.lateral else 2 * d
    q_max = max(math.ceil(max(s.lat_own, s.lat_nbr) / s.steps), 0)
    filtered = s.n * d if s.filter_A is not None else 0
    return s.n * zdim * (q_max + 1) + s.n * d * q_max + filtered


def transition_matrix(s: _Setting) -> tuple[np.ndarray, float]:
    """The tick-to-tick matrix M of the lifted linear model, and the tick period T.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1}})
    >>> s = _setting(sc)
    >>> M, T = transition_matrix(s)
    >>> M.shape, T, round(float(np.abs(np.linalg.eigvals(M)).max()), 6)
    ((6, 6), 0.1, 0.92)
    """
    lifted = lift(s)
    return lifted.matrix, lifted.period


def lift(s: _Setting) -> Lifted:
    """The lifted linear model of ``s`` (see the module docstring and :class:`Lifted`).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1}})
    >>> s = _setting(sc)
    >>> m = lift(s)
    >>> m.U.shape, m.messages.shape  # inputs from the states; each edge's message rows
    ((3, 6), (6, 2, 6))
    """
    d = 1 if _decoupled(s) else 2
    gains = [m[:d, :d] for m in (s.own_p, s.own_d, s.nbr_p, s.nbr_d)]
    kp, kd, fp, fd = gains
    n, P, dt = s.n, s.steps, s.dt
    T = P * dt
    speeds = s.speeds if s.speeds is not None else (s.speed,) * n
    inputs = _input_matrices(s, d)
    if s.lateral:  # d = 1 (see _moving_axes); on an arc each robot at its own speed
        lateral = [
            _lateral_plant(v, s.hand, float(b[0, 0])) for v, b in zip(speeds, inputs, strict=True)
        ]
        plants = [(a.tobytes(), b.tobytes(), len(a), d) for a, b, _ in lateral]
        w_rows = [w for _, _, w in lateral]
    else:  # the double integrator ḧ = ν per axis (ḧ = B_i ν with a wrong inversion)
        plant_a = np.kron(np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(d))
        plants = [
            (plant_a.tobytes(), np.vstack([np.zeros((d, d)), b]).tobytes(), len(plant_a), d)
            for b in inputs
        ]
        w_rows = [None] * n
    zdim = plants[0][2]
    q_max = max(math.ceil(max(s.lat_own, s.lat_nbr) / P), 0)
    n_z = n * zdim * (q_max + 1)
    n_u = n * d * q_max
    n_x = n * d if s.filter_A is not None else 0
    dim = n_z + n_u + n_x

    def a_of(robot: int, steps: int) -> np.ndarray:
        return _held(plants[robot], steps * dt)[0]

    def b_of(robot: int, steps: int) -> np.ndarray:
        return _held(plants[robot], steps * dt)[1]

    def z_col(robot: int, q: int) -> int:
        return q * n * zdim + robot * zdim

    def u_col(robot: int, q: int) -> int:  # q ≥ 1
        return n_z + (q - 1) * n * d + robot * d

    def sample(robot: int, back: int) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients (on X, on this tick's ν) of robot's z measured ``back`` steps before
        tick k (negative: after it, for a robot that already moved this period)."""
        cx = np.zeros((zdim, dim))
        cu = np.zeros((zdim, n * d))
        if back <= 0:
            s_ = -back
            cx[:, z_col(robot, 0) : z_col(robot, 0) + zdim] = a_of(robot, s_)
            cu[:, robot * d : robot * d + d] = b_of(robot, s_)
            return cx, cu
        q = math.ceil(back / P)
        s_ = q * P - back
        cx[:, z_col(robot, q) : z_col(robot, q) + zdim] = a_of(robot, s_)
        if s_ > 0:
            cx[:, u_col(robot, q) : u_col(robot, q) + d] += b_of(robot, s_)
        return cx, cu

    G = np.zeros((n * d, dim))
    H = np.zeros((n * d, n * d))
    E_own = np.zeros((n * d, dim))
    W = np.zeros((n * d, dim))  # the input the inversion adds from the measured own state
    pos, vel = slice(0, d), slice(d, 2 * d)
    edges, messages, edge_gains = [], [], []
    for i in range(n):
        rows = slice(i * d, i * d + d)
        ox, _ = sample(i, s.lat_own)
        E_own[rows] = ox[pos]
        if w_rows[i] is not None:
            W[rows] = w_rows[i] @ ox
        deg = s.ptr[i + 1] - s.ptr[i] if s.degree is None else s.degree
        w = 1.0 if s.weight is None else s.weight
        G[rows] -= (kp + deg * fp) @ ox[pos] + (kd + deg * fd) @ ox[vel]
        if n_x:
            G[rows, n_z + n_u + i * d : n_z + n_u + i * d + d] -= s.filter_out[:d, :d]
        for e in range(s.ptr[i], s.ptr[i + 1]):
            j = int(s.idx[e])
            moved = s.sequential and j < i
            jx, ju = sample(j, s.lat_nbr - (P if moved else 0))
            edges.append((i, j))
            messages.append(np.vstack([jx[pos], jx[vel]]))
            edge_gains.append(w * np.hstack([fp, fd]))
            H[rows] += w * (fp @ ju[pos] + fd @ ju[vel])
    own = G + W
    for (i, _), msg, k in zip(edges, messages, edge_gains, strict=True):
        G[i * d : i * d + d] += k @ msg
    # ν_k = G X_k + H u_k (a moved neighbour's applied input u = ν + W X): u_k = U X_k
    U = np.linalg.solve(np.eye(n * d) - H, G + H @ W) + W

    base = np.zeros((dim, dim))
    into = np.zeros((dim, n * d))  # how this tick's applied inputs enter X_{k+1}
    for i in range(n):
        zi = slice(z_col(i, 0), z_col(i, 0) + zdim)
        base[zi, zi] += a_of(i, P)
        into[zi, i * d : i * d + d] = b_of(i, P)
    for q in range(1, q_max + 1):
        base[q * n * zdim : (q + 1) * n * zdim, (q - 1) * n * zdim : q * n * zdim] = np.eye(
            n * zdim
        )
    if q_max:
        into[n_z : n_z + n * d] = np.eye(n * d)
        for q in range(2, q_max + 1):
            dst = slice(n_z + (q - 1) * n * d, n_z + q * n * d)
            src = slice(n_z + (q - 2) * n * d, n_z + (q - 1) * n * d)
            base[dst, src] = np.eye(n * d)
    if n_x:
        phi, gamma = filter_matrices(s.filter_A[:d, :d], T)
        xs = n_z + n_u
        for i in range(n):
            r = slice(xs + i * d, xs + i * d + d)
            base[r, r] = phi
            base[r] += gamma @ E_own[i * d : i * d + d]
    empty = np.zeros((0, 2 * d, dim))
    return Lifted(
        base=base, inputs=into, own=own, edges=tuple(edges),
        messages=np.array(messages) if messages else empty,
        gains=np.array(edge_gains) if edge_gains else np.zeros((0, d, 2 * d)),
        U=U, W=W, d=d, period=T,
    )  # fmt: skip


def _spectrum(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of M; for a large M only the few of largest modulus (deterministic start)."""
    if len(M) <= _DENSE_LIMIT:
        return np.linalg.eigvals(M)
    import scipy.sparse
    import scipy.sparse.linalg

    try:
        return scipy.sparse.linalg.eigs(
            scipy.sparse.csr_matrix(M), k=6, which="LM", tol=1e-10, ncv=60, maxiter=50_000,
            v0=np.ones(len(M)),
        )[0]  # fmt: skip
    except scipy.sparse.linalg.ArpackNoConvergence:
        return np.linalg.eigvals(M)


@dataclass(frozen=True)
class Prediction:
    """The linear model's verdict for one scenario.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> p = predict(parse_scenario({"robots": {"count": 3},
    ...                             "integration": {"control_period": 0.1}}))
    >>> p.verdict, round(p.spectral_radius, 6), round(p.rate, 4)
    ('converges', 0.92, -0.8338)
    >>> p.summary()
    'converges: ρ = 0.92 per 0.1 s tick, decays ×1/e every 1.2 s'
    """

    scenario: Scenario
    spectral_radius: float
    dominant: complex
    period: float  # the tick period T [s]

    @property
    def verdict(self) -> str:
        """``converges``, ``oscillates`` (converges but poorly damped), ``marginal`` or
        ``diverges``."""
        rho = self.spectral_radius
        if rho > 1.0 + 1e-9:
            return "diverges"
        if rho > 1.0 - 1e-9:
            return "marginal"
        if self.oscillation_hz > 0 and self.damping_ratio < 0.2:
            return "oscillates"
        return "converges"

    @property
    def rate(self) -> float:
        """Growth (> 0) or decay (< 0) rate of the dominant mode [1/s]."""
        return math.log(max(self.spectral_radius, 1e-300)) / self.period

    @property
    def oscillation_hz(self) -> float:
        return abs(np.angle(self.dominant)) / (2 * math.pi * self.period)

    @property
    def damping_ratio(self) -> float:
        """Of the equivalent continuous pole ``s = ln(λ)/T``."""
        s = np.log(self.dominant + 0j) / self.period
        return float(-s.real / abs(s)) if abs(s) > 0 else 1.0

    def summary(self) -> str:
        osc = f", oscillating at {self.oscillation_hz:.3g} Hz" if self.oscillation_hz > 1e-6 else ""
        if self.rate > 0:
            speed = f"grows ×e every {1 / self.rate:.3g} s"
        else:
            speed = f"decays ×1/e every {-1 / self.rate:.3g} s" if self.rate < 0 else "stalls"
        rho = f"ρ = {self.spectral_radius:.6g} per {self.period:g} s tick"
        return f"{self.verdict}: {rho}, {speed}{osc}"

    def suspects(self) -> list[tuple[str, Prediction]]:
        """What the verdict becomes without each suspect factor: latency, a slow controller,
        the sequential order, the inversion's wrong m, J, L, K_F — (what, prediction
        without it)."""
        sc = self.scenario
        found = []
        if sc.comms.latency_own or sc.comms.latency_neighbour:
            found.append(
                ("without the latency", {"comms.latency_own": 0.0, "comms.latency_neighbour": 0.0})
            )
        if sc.integration.steps_per_tick > 1:
            g = sc.integration
            # the fastest controller whose lifted model stays small: a latency spans at most
            # _FAST_TICKS ticks of it (the model grows with the ticks a delay spans)
            latency = max(sc.comms.latency_own, sc.comms.latency_neighbour)
            steps = max(1, math.ceil(latency / _FAST_TICKS / g.dt - 1e-9))
            period = steps * g.dt
            if steps < g.steps_per_tick:
                name = f"dt = {period:g} s" if steps == 1 else f"{period:g} s"
                found.append(
                    (f"with control_period = {name}", {"integration.control_period": period})
                )
        if sc.comms.order == "sequential":
            found.append(("in synchronous order", {"comms.order": "synchronous"}))
        if inversion_scales(sc) is not None:
            exact = {f"model.assumed_{k}": None for k in ("m", "J", "L")}
            found.append(("without the m, J, L mismatch", exact))
        law = sc.law.resolved()
        if "kf" in law:
            found.append(("with K_F = 0", {"law.kf": 0.0}))
        return [(what, predict(sc.with_overrides(override))) for what, override in found]

    def responsible(self, suspects: list[tuple[str, Prediction]] | None = None) -> str | None:
        """The factor whose removal helps most, when the setting does not converge well
        (diverges, is marginal or oscillates); None otherwise."""
        if self.verdict == "converges":
            return None
        suspects = self.suspects() if suspects is None else suspects
        best = min(suspects, key=lambda item: item[1].spectral_radius, default=None)
        if best is None or best[1].spectral_radius >= self.spectral_radius - 1e-12:
            return None
        return best[0].removeprefix("without the ").removeprefix("with ").removeprefix("in ")

    def explain(self, suspects: list[tuple[str, Prediction]] | None = None) -> str:
        """The verdict, then what changes when each suspect is removed (``suspects``: from
        :meth:`suspects`, when already computed)."""
        lines = [self.summary()]
        sc = self.scenario
        for what, other in self.suspects() if suspects is None else suspects:
            lines.append(f"{what}: {other.summary()}")
        if sc.comms.loss:
            lines.append("not modelled here: packet loss (see its mean-square stability)")
        if sc.limits.force or sc.limits.torque:
            lines.append("not modelled here: actuator limits (simulate to see them)")
        return "\n".join(lines)


#: Largest team whose adjacency eigenvalues are found numerically (a ring's are in closed form).
_MODES_LIMIT = 2000


def adjacency_modes(s: _Setting) -> np.ndarray | None:
    """The distinct eigenvalues μ of the adjacency A when the lifted model splits into one
    model per eigenvector of A, else None.

    Each robot's input is ``−(K_G + deg·K_F) z_i(t − τ_own) + K_F Σ_j A_ij z_j(t − τ_nbr)`` (and
    the same with the D gains). When every robot has the same degree and A is symmetric
    (undirected), both terms are functions of A, so A's eigenvectors decouple the team: mode μ
    is one robot whose single neighbour is itself with weight μ. The sequential order breaks
    this (who moved first depends on the robot's number).
    """
    deg = np.diff(s.ptr)
    if s.sequential or s.degree is not None or not np.all(deg == deg[0]):
        return None
    if s.speeds is not None and len(set(s.speeds)) > 1:  # robots on an arc differ
        return None
    if s.inversion is not None and len(set(s.inversion)) > 1:  # their inversions differ
        return None
    if s.ring and s.n >= 2:
        mu = 2.0 * np.cos(2.0 * np.pi * np.arange(s.n) / s.n)  # the ring's Fourier modes
    elif s.n <= _MODES_LIMIT:
        adj = np.zeros((s.n, s.n))
        np.add.at(adj, (np.repeat(np.arange(s.n), deg), s.idx), 1.0)
        if not np.array_equal(adj, adj.T):
            return None
        mu = np.linalg.eigvalsh(adj)
    else:
        return None
    return np.unique(np.round(mu, 12))


def mode_setting(s: _Setting, mu: float) -> _Setting:
    """The one-robot linear model of adjacency mode ``mu`` (see :func:`adjacency_modes`)."""
    return dataclasses.replace(
        s, n=1, ptr=np.array([0, 1]), idx=np.array([0]), ring=False,
        degree=float(np.diff(s.ptr)[0]), weight=float(mu),
        speeds=None if s.speeds is None else s.speeds[:1],  # the robots are alike here
        inversion=None if s.inversion is None else s.inversion[:1],
    )  # fmt: skip


def mode_family(s: _Setting) -> Callable[[float], np.ndarray]:
    """The tick-to-tick matrix of each adjacency mode of ``s``, as a function of the mode μ.

    In a mode's one-robot model no input depends on another input of the same tick (the
    modes decouple only for synchronous updates: ``H = 0`` in :func:`transition_matrix`),
    so its matrix is affine in the weight μ, ``M(μ) = M(0) + μ (M(1) − M(0))``: two builds
    serve every mode (a 200-robot ring has 101), equal to building each up to rounding.
    """
    m0 = transition_matrix(mode_setting(s, 0.0))[0]
    m1 = transition_matrix(mode_setting(s, 1.0))[0] - m0
    return lambda mu: m0 + mu * m1


def top_eigenvalue(M: np.ndarray, small: bool = False) -> complex:
    """The eigenvalue of largest modulus of ``M`` (``small``: a mode's model, solved dense)."""
    eig = np.linalg.eigvals(M) if small else _spectrum(M)
    return complex(eig[int(np.argmax(np.abs(eig)))])


def _dominant(s: _Setting, modal: bool = True) -> tuple[complex, float]:
    """The eigenvalue of largest modulus of the lifted model, and the tick period: mode by
    mode when the team decouples (a few dozen states each instead of thousands)."""
    best, T = 0j, s.steps * s.dt
    for axis in _moving_axes(s):
        modes = adjacency_modes(axis) if modal else None
        if modes is None:
            candidates = [top_eigenvalue(transition_matrix(axis)[0])]
        else:
            matrix = mode_family(axis)
            candidates = [top_eigenvalue(matrix(mu), small=True) for mu in modes]
        top = max(candidates, key=abs)
        if abs(top) > abs(best):
            best = top
    return best, T


def _moving_axes(s: _Setting) -> list[_Setting]:
    """The models to solve: one for a team at rest; for a team that moves, with scalar gains,
    the axis along the motion (a double integrator) and the one across it (with the
    heading's dynamics, :func:`_lateral_plant`) where it cruises straight, and across it on
    each arc of its path, every robot at its own speed (:func:`arcs`); at rest, the axes
    along and across the heading when the inversion treats them differently
    (:func:`inversion_scales`). The worst decides: an operating point held long enough
    shows its instability."""
    if s.lateral or not _decoupled(s):
        return [s]
    if s.speed == 0.0 or s.hand <= 0.0:  # at rest the axes differ only by the inversion
        alike = s.inversion is None or all(a == b for a, b in s.inversion)
        return [s] if alike else [s, dataclasses.replace(s, axis=1)]
    across = [dataclasses.replace(s, lateral=True, axis=1)] if s.straight else []
    across += [dataclasses.replace(s, lateral=True, axis=1, speeds=v) for v in s.arcs]
    return [s, *across]


def predict(scenario: Scenario, gains: dict | None = None) -> Prediction:
    """Linear prediction of a scenario's stability (see the module docstring).

    ``gains`` (validated by the law, e.g. ``law.parse_gains({...})``) replace the scenario's.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "integration": {"control_period": 0.1},
    ...                      "comms": {"latency_own": 0.4, "latency_neighbour": 0.4}})
    >>> p = predict(sc)
    >>> p.verdict, p.responsible()
    ('diverges', 'latency')
    >>> softer = sc.compile().law.parse_gains({"kg": 0.3, "dg": 1.0, "kf": 0.1, "df": 0.1})
    >>> predict(sc, gains=softer).verdict  # softer gains stand the latency
    'converges'
    """
    dominant, T = _dominant(_setting(scenario, gains))
    return Prediction(scenario, float(abs(dominant)), dominant, T)
