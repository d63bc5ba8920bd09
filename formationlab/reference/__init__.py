"""Motion of the formation frame: paths, smooth speed profiles and the sampled frame table.

The formation frame has a pose ``(p(t), ψ(t))``. The compiled engine places robot ``i``'s
desired hand point at ``p + R(ψ) d_i`` and only needs the frame sampled on the physics time
grid, as a float64 table with the columns :data:`FRAME_COLUMNS`::

    px, py, vx, vy, ax, ay, psi, psi_dot, psi_ddot

Every column is computed analytically, never by finite differences: in closed form, except
the position along a :class:`Waypoints` corner, which is a 16-point Gauss–Legendre quadrature
of the unit tangent (error below ``1e-15`` times the corner length).

Modules
-------
profiles
    :func:`smoothstep5` and the rest-to-rest :class:`SpeedProfile`.
geometry
    Path pieces (lines, arcs, curvature ramps) and :func:`smooth_corner`.
phases
    What a primitive becomes once placed: :func:`travel`, :class:`Pivot`, :class:`Rest`,
    within the path's :class:`Limits`.
base
    :class:`Primitive`, :func:`parameter`, the registry :data:`PRIMITIVES`,
    :func:`register_primitive`, :func:`make_primitive`.
primitives
    The built-ins :class:`Forward`, :class:`Backward`, :class:`TurnLeft`, :class:`TurnRight`,
    :class:`Waypoints`, :class:`Wait`.
schema
    The typed schema of ``motion.path`` (:data:`PathItem`, :func:`path_errors`).
motions
    The :class:`Motion` protocol, :class:`Stationary`, :class:`ConstantVelocity`,
    :class:`PathMotion` and :func:`frame_table`.

Motions
-------
:class:`Stationary`, :class:`ConstantVelocity` and :class:`PathMotion`, all following the
:class:`Motion` protocol. A :class:`PathMotion` chains primitives: :class:`Forward`,
:class:`Backward`, :class:`TurnLeft`, :class:`TurnRight`, :class:`Waypoints` and :class:`Wait`,
or any primitive added with :func:`register_primitive`.

Speed profile
-------------
Each primitive of length ``L`` is traversed with its own rest-to-rest profile
(:class:`SpeedProfile`). With the quintic smoothstep ``σ(u) = 10u³ − 15u⁴ + 6u⁵`` and its
integral ``Σ(u) = u⁴(5/2 − 3u + u²)`` (both clipped: ``σ = 0, Σ = 0`` for ``u ≤ 0`` and
``σ = 1, Σ = u − 1/2`` for ``u ≥ 1``)::

    ṡ(t) = V_p [σ(t/T) − σ((t − t₁)/T)]
    s(t) = V_p T [Σ(t/T) − Σ((t − t₁)/T)]
    s̈(t) = (V_p/T) [σ'(t/T) − σ'((t − t₁)/T)]

with ``T = 15 V_p / (8 a_max)`` (so the peak ``|s̈| = (V_p/T)·15/8`` is exactly ``a_max``),
``t₁ = L / V_p`` and duration ``t₁ + T``. The peak speed is ``V_p = V`` (the cruise speed) when
the two ramps fit, i.e. ``L ≥ 15 V² / (8 a_max)``; otherwise there is no cruise phase and
``V_p = sqrt(8 a_max L / 15)``, which makes ``t₁ = T``. The profile is C² in time, so the
curvature jump between a straight and an arc happens at rest and ``p̈`` stays continuous.

Kinematics along the path ``(t̂, n̂ = t̂ rotated by +90°, curvature κ(s))``::

    ṗ = ṡ t̂,   p̈ = s̈ t̂ + ṡ² κ n̂,   ψ̇ = κ ṡ,   ψ̈ = κ'(s) ṡ² + κ s̈

for the tangent-following primitives; :class:`Backward` and :class:`Wait` keep ``ψ`` fixed.

Limits worth knowing
--------------------
* ``max_accel`` limits ``|s̈|`` only. :class:`Waypoints` corners are not stopped at, so the
  lateral acceleration ``ṡ² κ`` peaks at ``V_p² |Δ| / ℓ`` at the apex of a corner turning by
  ``Δ`` with ramps of length ``ℓ`` (``V_p²/r`` on an arc of radius ``r``); see
  ``PathMotion.lateral_accel_bound``. It is reported, never clamped.
* A :class:`Waypoints` corner turning by ``Δ`` has length ``2ℓ`` (``ℓ = corner_length``) and
  curvature ``κ = (Δ/ℓ) σ(u)`` for ``u = s/ℓ ∈ [0, 1]``, ``(Δ/ℓ) σ(2 − u)`` for ``u ∈ [1, 2]``:
  ``κ``, ``κ'`` and ``κ''`` all vanish at the corner's ends and ``κ'`` vanishes at its apex, so
  every column, ``ψ̈`` included, is continuous (``PathMotion.heading_accel_jump_bound`` is 0).
  ``|κ'|`` peaks at ``(15/8)|Δ|/ℓ²``, so ``|ψ̈|`` reaches about ``(15/8) V_p² |Δ|/ℓ²`` in a
  corner: a slot at distance ``|d|`` from the reference point sees ``|d|`` times that in its
  desired acceleration. Longer ``corner_length`` or a lower cruise speed shrinks it
  quadratically.
* :class:`Waypoints` starts along its first segment. If that is not the current heading, the
  frame first pivots in place (at rest, ``ψ`` following the same smooth profile with
  ``pivot_rate`` and ``pivot_accel``), so ``ψ`` never jumps.

Examples
--------
>>> motion = PathMotion([Forward(4.0), TurnLeft(2.0), Wait(1.0)])
>>> [round(v, 6) + 0.0 for v in motion.final_pose()]
[6.0, 2.0, 1.570796]
>>> table = frame_table(motion, dt=0.01, n_steps=100)
>>> table.shape, table.flags.c_contiguous
((101, 9), True)
"""

from formationlab.layout import FRAME_COLUMNS
from formationlab.reference.base import (
    PRIMITIVES,
    Parameter,
    Primitive,
    make_primitive,
    parameter,
    primitive_kinds,
    primitive_parameters,
    register_primitive,
)
from formationlab.reference.geometry import Piece, clothoid_corner, smooth_corner
from formationlab.reference.motions import (
    ConstantVelocity,
    Motion,
    PathMotion,
    Stationary,
    frame_table,
)
from formationlab.reference.phases import Limits, Phase, Pivot, Pose, Rest, travel
from formationlab.reference.primitives import (
    Backward,
    Forward,
    TurnLeft,
    TurnRight,
    Wait,
    Waypoints,
)
from formationlab.reference.profiles import SpeedProfile, smoothstep5
from formationlab.reference.schema import PathItem, path_errors, path_union, primitive_model

__all__ = [
    "FRAME_COLUMNS",
    "PRIMITIVES",
    "Backward",
    "ConstantVelocity",
    "Forward",
    "Limits",
    "Motion",
    "Parameter",
    "PathItem",
    "PathMotion",
    "Phase",
    "Piece",
    "Pivot",
    "Pose",
    "Primitive",
    "Rest",
    "SpeedProfile",
    "Stationary",
    "TurnLeft",
    "TurnRight",
    "Wait",
    "Waypoints",
    "clothoid_corner",
    "frame_table",
    "make_primitive",
    "parameter",
    "path_errors",
    "path_union",
    "primitive_kinds",
    "primitive_model",
    "primitive_parameters",
    "register_primitive",
    "smooth_corner",
    "smoothstep5",
    "travel",
]
