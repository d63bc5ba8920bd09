"""Formation shapes: a name and a team size become ``(N, 2)`` slot offsets.

A shape is an ``(N, 2)`` float64 array of slot offsets in the formation frame (x forward, y left,
metres) around the formation reference point. Row ``i`` is robot ``i + 1``'s slot, so row 0 is
robot 1, the leader. Every shape has one spacing parameter ``d`` (``spacing``, default 2 m, the
paper's neighbour distance) and is defined for every team size from its minimum upwards by the
rule given in its :class:`ShapeSpec` description (see ``docs/formations.md`` for pictures).

Centring rule (``centre``)
--------------------------
Builders place robot 1's slot at the origin. :func:`shape_offsets` then translates the slots:

- ``"leader"`` (default): robot 1's slot is at the origin, so the formation reference point is
  the leader's desired hand point. Switching between two shapes then never moves the leader.
- ``"centroid"``: the slots are shifted so that their mean is zero, so the reference point is the
  centre of the team.

``custom`` offsets are translated by the same rule, so a plan that switches between a custom
shape and a built-in one does not jump.

Minimum slot separation guaranteed by each shape (``α`` is the half-angle):
``line``, ``column``, ``echelon_left``, ``echelon_right``: ``d``; ``wedge``, ``vee``, ``j``:
``min(d, 2 d sin α)`` (the first two robots of the arms are the closest pair when the shape is
narrow); ``diamond``: ``d``, except ``d/√2`` for N = 5 (the centre slot); ``custom``: whatever the
offsets give, at least 1e-9 m.

Examples
--------
>>> shape_offsets("column", 3).tolist()
[[0.0, 0.0], [-2.0, 0.0], [-4.0, 0.0]]
>>> shape_offsets("line", 5, spacing=1.0)[:, 1].tolist()
[0.0, 1.0, -1.0, 2.0, -2.0]
>>> "wedge" in shape_names(), min_robots("diamond")
(True, 4)
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formationlab.errors import ConfigError, UnknownNameError
from formationlab.registry import Registry

__all__ = [
    "SHAPES",
    "ShapeSpec",
    "min_robots",
    "min_slot_separation",
    "neighbour_distances",
    "shape_names",
    "shape_offsets",
]


@dataclass(frozen=True)
class ShapeSpec:
    """A registered formation shape.

    Parameters
    ----------
    name : str
        Registry name, e.g. ``"wedge"``.
    min_n : int
        Smallest team size the shape is defined for.
    builder : callable
        ``builder(n, spacing, half_angle_rad) -> ndarray`` of shape ``(n, 2)`` with robot 1 at the
        origin, before centring. Arguments are already validated.
    description : str
        The placement rule, one sentence or two, shown in ``docs/formations.md``.

    Examples
    --------
    >>> spec = SHAPES.get("column")
    >>> spec.min_n, spec.builder(2, 1.0, 0.5).tolist()
    (2, [[0.0, 0.0], [-1.0, 0.0]])
    """

    name: str
    min_n: int
    builder: Callable[[int, float, float], NDArray[np.float64]]
    description: str


SHAPES: Registry[ShapeSpec] = Registry("shape", "formation.shape")


# --------------------------------------------------------------------------------------------
# builders (validated arguments in, leader at the origin out)
# --------------------------------------------------------------------------------------------


def _alternate_sides(count: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Side (+1 left, −1 right) and rank along the side of ``count`` followers.

    Followers alternate left, right, left, … so robot ``i ≥ 2`` is rank ``i // 2`` on the left if
    ``i`` is even, on the right if odd.
    """
    robot = np.arange(2, count + 2)
    return np.where(robot % 2 == 0, 1, -1), robot // 2


def _with_leader(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    slots = np.zeros((len(x) + 1, 2))
    slots[1:, 0] = x
    slots[1:, 1] = y
    return slots


def _arms(
    sides: NDArray[np.int64], ranks: NDArray[np.int64], spacing: float, half_angle: float
) -> NDArray[np.float64]:
    """Leader at the apex, followers on arms going back at ``±half_angle`` from −x."""
    back = ranks * (spacing * math.cos(half_angle))
    out = sides * ranks * (spacing * math.sin(half_angle))
    return _with_leader(-back, out)


def _line(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    sides, ranks = _alternate_sides(n - 1)
    # Not _arms at 90°: cos(π/2) is 6e-17, and a line must be exactly abreast.
    return _with_leader(np.zeros(n - 1), sides * ranks * spacing)


def _column(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    return _with_leader(-np.arange(1, n) * spacing, np.zeros(n - 1))


def _wedge(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    return _arms(*_alternate_sides(n - 1), spacing, half_angle)


def _vee(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    slots = _wedge(n, spacing, half_angle)
    slots[:, 0] *= -1.0
    return slots


def _echelon(side: int) -> Callable[[int, float, float], NDArray[np.float64]]:
    def build(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
        ranks = np.arange(1, n)
        return _arms(np.full(n - 1, side), ranks, spacing, half_angle)

    return build


def _j(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    followers = n - 1
    # The integer nearest followers / 3, so the long arm is as close to twice the short as it gets.
    short = (followers + 1) // 3
    sides, ranks = _alternate_sides(2 * short)
    long_ranks = np.arange(short + 1, followers - short + 1)
    sides = np.concatenate([sides, np.full(len(long_ranks), -1)])
    ranks = np.concatenate([ranks, long_ranks])
    return _arms(sides, ranks, spacing, half_angle)


def _rhombus_rings(n: int) -> NDArray[np.float64]:
    """First ``n`` lattice coordinates ``(i, j)`` of the rhombus, ring by ring.

    Ring ``m`` holds the ``2m + 1`` points with ``max(i, j) = m``; rings ``0 … M−1`` complete an
    ``M × M`` rhombus. Inside a ring, points go front to back alternating left ``(m, k)`` and
    right ``(k, m)``, and the rear tip ``(m, m)`` comes last, so every prefix keeps each slot
    next to an earlier one.
    """
    rings = math.isqrt(n - 1) + 1
    parts = [np.zeros((1, 2))]
    for m in range(1, rings):
        ring = np.empty((2 * m + 1, 2))
        ring[0 : 2 * m : 2] = np.column_stack([np.full(m, m), np.arange(m)])
        ring[1 : 2 * m : 2] = np.column_stack([np.arange(m), np.full(m, m)])
        ring[2 * m] = (m, m)
        parts.append(ring)
    return np.concatenate(parts)[:n]


def _diamond(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    if n == 5:
        # The paper's figure: the unit rhombus (front, left, right, back) plus its centre.
        lattice = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.5]])
    else:
        lattice = _rhombus_rings(n)
    # Lattice axes point to the left-rear and right-rear at 45°, each of length d.
    step = spacing / math.sqrt(2.0)
    i, j = lattice[:, 0], lattice[:, 1]
    return np.column_stack([-(i + j) * step, (i - j) * step])


def _custom(n: int, spacing: float, half_angle: float) -> NDArray[np.float64]:
    raise ConfigError(
        "formation.offsets", None, f"an array of shape ({n}, 2) of slot offsets for shape 'custom'"
    )


def _register_builtins() -> None:
    specs = [
        ShapeSpec(
            "line",
            2,
            _line,
            "Abreast (all x = 0), robot 1 in the middle; robots alternate left/right outwards: "
            "robot i ≥ 2 at y = +(i//2)·d if i is even, −(i//2)·d if odd.",
        ),
        ShapeSpec(
            "column",
            2,
            _column,
            "Single file, robot 1 in front: robot i at x = −(i−1)·d.",
        ),
        ShapeSpec(
            "diamond",
            4,
            _diamond,
            "Rhombic lattice with side d and axes at ±45° to the rear. N = 4: front, left, right, "
            "back; N = 5 adds robot 5 at the centre (d/√2 from the others). Other N take the "
            "first N lattice points ring by ring (ring m = points with max(i, j) = m, front to "
            "back alternating left/right, rear tip last), so N = M² is a full M × M rhombus.",
        ),
        ShapeSpec(
            "wedge",
            2,
            _wedge,
            "The paper's reverse V: robot 1 at the apex in front; arms go back at ±α from −x; "
            "robot i ≥ 2 is at distance (i//2)·d along the left arm if i is even, the right arm "
            "if odd (N = 5: robots 4 and 5 are the rear tips).",
        ),
        ShapeSpec(
            "vee",
            2,
            _vee,
            "Mirror of wedge (x → −x): robot 1 at the apex at the back, open end forward.",
        ),
        ShapeSpec(
            "echelon_left",
            2,
            _echelon(1),
            "One diagonal line to the left rear at α from −x: robot i at "
            "(−(i−1)·d·cos α, +(i−1)·d·sin α).",
        ),
        ShapeSpec(
            "echelon_right",
            2,
            _echelon(-1),
            "One diagonal line to the right rear at α from −x: robot i at "
            "(−(i−1)·d·cos α, −(i−1)·d·sin α).",
        ),
        ShapeSpec(
            "j",
            3,
            _j,
            "A wedge whose right arm is about twice the left: of the N−1 followers the left "
            "arm holds s = N // 3 (the integer nearest (N−1)/3), the right arm the rest. "
            "Robots 2 … 2s+1 alternate left/right as in wedge, robots 2s+2 … N continue down "
            "the right arm.",
        ),
        ShapeSpec(
            "custom",
            2,
            _custom,
            "Slots given explicitly as an (N, 2) array `offsets` (metres, not scaled by d), "
            "then centred by the centre rule; slots must be finite and at least 1e-9 m apart.",
        ),
    ]
    for spec in specs:
        SHAPES.register(spec.name, spec)


_register_builtins()


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def _check_count(n: Any, spec: ShapeSpec) -> int:
    expected = f"an integer ≥ {spec.min_n} (robots needed by shape {spec.name!r})"
    if isinstance(n, bool):
        raise ConfigError("robots", n, expected)
    try:
        count = operator.index(n)
    except TypeError:
        raise ConfigError("robots", n, expected) from None
    if count < spec.min_n:
        raise ConfigError("robots", n, expected)
    return count


def _check_real(field: str, value: Any, expected: str) -> float:
    if isinstance(value, bool):
        raise ConfigError(field, value, expected)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, value, expected) from None
    if not math.isfinite(number):
        raise ConfigError(field, value, expected)
    return number


def _check_spacing(spacing: Any) -> float:
    expected = "a finite spacing > 0 m"
    d = _check_real("formation.spacing", spacing, expected)
    if d <= 0.0:
        raise ConfigError("formation.spacing", spacing, expected)
    return d


def _check_half_angle(half_angle_deg: Any) -> float:
    expected = "a half-angle strictly between 0 and 90 degrees"
    angle = _check_real("formation.half_angle_deg", half_angle_deg, expected)
    if not 0.0 < angle < 90.0:
        raise ConfigError("formation.half_angle_deg", half_angle_deg, expected)
    return math.radians(angle)


def _check_centre(centre: Any) -> str:
    choices = ("leader", "centroid")
    if not isinstance(centre, str) or centre not in choices:
        raise UnknownNameError("formation.centre", centre, choices)
    return centre


def _closest_pair(slots: NDArray[np.float64]) -> tuple[int, int, float]:
    """Row indices of the two closest slots and their distance (``len(slots) ≥ 2``)."""
    from scipy.spatial import cKDTree  # lazy: scipy.spatial adds 0.2 s to start-up

    dist, idx = cKDTree(slots).query(slots, k=2)
    row = int(np.argmin(dist[:, 1]))
    # With duplicates, the query may return a slot as its own second neighbour.
    other = int(idx[row, 1]) if idx[row, 1] != row else int(idx[row, 0])
    return min(row, other), max(row, other), float(dist[row, 1])


def _check_custom(offsets: Any, n: int, min_gap: float = 1e-9) -> NDArray[np.float64]:
    field, expected = "formation.offsets", f"an array of shape ({n}, 2) of finite slot offsets"
    if offsets is None:
        raise ConfigError(field, None, expected, "shape 'custom' needs its offsets")
    try:
        slots = np.array(offsets, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(field, offsets, expected) from None
    value = slots.tolist()  # one line in the message, unlike an ndarray repr
    if slots.shape != (n, 2):
        raise ConfigError(field, value, expected, f"one row per robot; its shape is {slots.shape}")
    bad = np.flatnonzero(~np.isfinite(slots).all(axis=1))
    if bad.size:
        raise ConfigError(field, value, expected, f"robot {bad[0] + 1}'s slot is not finite")
    a, b, gap = _closest_pair(slots)
    if gap < min_gap:
        raise ConfigError(
            field,
            value,
            f"slots at least {min_gap:g} m apart",
            f"robots {a + 1} and {b + 1} are {gap:g} m apart",
        )
    return slots


def _one_line(value: Any) -> Any:
    """``value`` as a list when it is array-like, so an error message stays on one line."""
    try:
        return np.asarray(value, dtype=np.float64).tolist()
    except (TypeError, ValueError):
        return value


def _as_slots(offsets: ArrayLike) -> NDArray[np.float64]:
    slots = np.asarray(offsets, dtype=np.float64)
    if slots.ndim != 2 or slots.shape[1] != 2 or not np.isfinite(slots).all():
        value = slots.tolist() if slots.size <= 8 else f"array of shape {slots.shape}"
        raise ConfigError("offsets", value, "a finite (N, 2) array of slot offsets")
    return slots


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def shape_names() -> list[str]:
    """Names of all registered shapes, in registration order.

    Returns
    -------
    list of str

    Examples
    --------
    >>> shape_names()[:3]
    ['line', 'column', 'diamond']
    """
    return SHAPES.names()


def min_robots(name: str) -> int:
    """Smallest team size shape ``name`` is defined for.

    Parameters
    ----------
    name : str
        A registered shape name.

    Returns
    -------
    int

    Raises
    ------
    UnknownNameError
        If ``name`` is not registered (field ``formation.shape``).

    Examples
    --------
    >>> min_robots("wedge"), min_robots("j"), min_robots("diamond")
    (2, 3, 4)
    """
    return SHAPES.get(name).min_n


def shape_offsets(
    name: str,
    n: int,
    spacing: float = 2.0,
    *,
    half_angle_deg: float = 45.0,
    offsets: ArrayLike | None = None,
    centre: str = "leader",
) -> NDArray[np.float64]:
    """Slot offsets of ``n`` robots in shape ``name``.

    Parameters
    ----------
    name : str
        A registered shape (:func:`shape_names`).
    n : int
        Team size, at least :func:`min_robots` of the shape.
    spacing : float, default 2.0
        Neighbour distance ``d`` in metres, finite and > 0. Not used by ``custom``.
    half_angle_deg : float, default 45.0
        Arm half-angle ``α`` of ``wedge``, ``vee``, ``j`` and the echelons, measured from the −x
        axis, in the open interval (0, 90) degrees. Validated for every shape.
    offsets : array_like, optional
        ``(n, 2)`` slots in metres for ``custom``; must be omitted for any other shape.
    centre : {"leader", "centroid"}, default "leader"
        ``"leader"`` puts robot 1's slot at the origin (the reference point is the leader's
        desired hand point); ``"centroid"`` shifts the slots so their mean is zero.

    Returns
    -------
    ndarray of shape (n, 2), float64
        Row ``i`` is robot ``i + 1``'s slot (x forward, y left), a new array.

    Raises
    ------
    UnknownNameError
        Unknown shape (``formation.shape``) or centre rule (``formation.centre``).
    ConfigError
        ``n`` too small (``robots``), bad spacing (``formation.spacing``), half-angle outside
        (0, 90) (``formation.half_angle_deg``), or offsets missing, given to a built-in shape,
        of the wrong shape, non-finite or with two slots closer than 1e-9 m
        (``formation.offsets``).

    Examples
    --------
    The paper's reverse V of five robots, 2 m apart along each arm:

    >>> shape_offsets("wedge", 5).round(3).tolist()
    [[0.0, 0.0], [-1.414, 1.414], [-1.414, -1.414], [-2.828, 2.828], [-2.828, -2.828]]

    The same with the reference point at the team's centre:

    >>> shape_offsets("wedge", 5, centre="centroid").mean(axis=0).round(12).tolist()
    [0.0, 0.0]

    Custom slots are translated by the centre rule but not scaled:

    >>> shape_offsets("custom", 2, offsets=[[1.0, 0.0], [0.0, 3.0]]).tolist()
    [[0.0, 0.0], [-1.0, 3.0]]

    Unknown names suggest the closest ones:

    >>> try:
    ...     shape_offsets("wegde", 5)
    ... except UnknownNameError as err:
    ...     print(err.hint)
    did you mean 'wedge' or 'vee'?
    """
    spec = SHAPES.get(name)
    count = _check_count(n, spec)
    d = _check_spacing(spacing)
    alpha = _check_half_angle(half_angle_deg)
    rule = _check_centre(centre)
    if spec.name == "custom":
        slots = _check_custom(offsets, count)
    elif offsets is not None:
        raise ConfigError(
            "formation.offsets",
            _one_line(offsets),
            f"no offsets for shape {spec.name!r}",
            "offsets are only read by shape 'custom'",
        )
    else:
        slots = spec.builder(count, d, alpha)
    origin = slots[0] if rule == "leader" else slots.mean(axis=0)
    slots = slots - origin
    if not np.isfinite(slots).all():
        raise ConfigError("formation.spacing", spacing, "a spacing small enough for finite slots")
    return slots


def neighbour_distances(offsets: ArrayLike) -> NDArray[np.float64]:
    """Distance from each slot to its nearest other slot.

    Parameters
    ----------
    offsets : array_like of shape (N, 2)
        Finite slot offsets.

    Returns
    -------
    ndarray of shape (N,)
        ``inf`` for a single slot.

    Examples
    --------
    >>> neighbour_distances(shape_offsets("column", 3, spacing=1.5)).tolist()
    [1.5, 1.5, 1.5]
    """
    slots = _as_slots(offsets)
    if len(slots) < 2:
        return np.full(len(slots), np.inf)
    # A k-d tree keeps this O(N log N): teams go up to 1e5 robots.
    from scipy.spatial import cKDTree  # lazy: scipy.spatial adds 0.2 s to start-up

    dist, _ = cKDTree(slots).query(slots, k=2)
    return np.ascontiguousarray(dist[:, 1])


def min_slot_separation(offsets: ArrayLike) -> float:
    """Smallest distance between two slots (``inf`` for fewer than two).

    The planner compares it with twice the robot radius to check that the robots fit.

    Parameters
    ----------
    offsets : array_like of shape (N, 2)
        Finite slot offsets.

    Returns
    -------
    float

    Examples
    --------
    >>> round(min_slot_separation(shape_offsets("diamond", 5)), 6)  # centre slot: d / √2
    1.414214
    >>> round(min_slot_separation(shape_offsets("wedge", 5, half_angle_deg=10.0)), 6)
    0.694593
    """
    distances = neighbour_distances(offsets)
    return float(distances.min()) if len(distances) else math.inf
