"""Tests of formationlab.formations: shape rules, invariances, guarantees and error messages."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formationlab.errors import ConfigError, DuplicateNameError, UnknownNameError
from formationlab.formations import (
    SHAPES,
    min_robots,
    min_slot_separation,
    neighbour_distances,
    shape_names,
    shape_offsets,
)

BUILT_IN = [name for name in shape_names() if name != "custom"]
ARMED = ["wedge", "vee", "echelon_left", "echelon_right", "j"]
PREFIX_STABLE = ["line", "column", "wedge", "vee", "echelon_left", "echelon_right"]
SQRT2 = math.sqrt(2.0)

spacings = st.floats(min_value=0.05, max_value=50.0, allow_nan=False)
half_angles = st.floats(min_value=1.0, max_value=89.0)
team_sizes = st.integers(min_value=2, max_value=40)


def guaranteed_separation(name: str, n: int, d: float, half_angle_deg: float = 45.0) -> float:
    """The minimum slot separation each shape documents."""
    if name in ("wedge", "vee", "j"):
        return min(d, 2.0 * d * math.sin(math.radians(half_angle_deg))) if n >= 3 else d
    if name == "diamond" and n == 5:
        return d / SQRT2
    return d


def arm_rows(slots: np.ndarray, side: int) -> np.ndarray:
    """Rows of the arm on ``side`` (+1 left, −1 right), leader first, ordered from the apex."""
    rows = [0] + [i for i in range(1, len(slots)) if np.sign(slots[i, 1]) == side]
    return slots[sorted(rows, key=lambda i: abs(slots[i, 0]))]


def step_lengths(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(points, axis=0), axis=1)


# ------------------------------------------------------------------------------------------
# explicit rules
# ------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(ARMED), n=team_sizes, d=spacings, alpha=half_angles)
def test_neighbour_distance_along_each_arm_is_the_spacing(name, n, d, alpha):
    if n < min_robots(name):
        n = min_robots(name)
    slots = shape_offsets(name, n, d, half_angle_deg=alpha)
    for side in (1, -1):
        arm = arm_rows(slots, side)
        np.testing.assert_allclose(step_lengths(arm), d, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [2, 5, 8, 13])
@pytest.mark.parametrize("d", [0.5, 2.0, 3.7])
def test_wedge_slots_follow_the_arm_formula(n, d):
    alpha = math.radians(30.0)
    slots = shape_offsets("wedge", n, d, half_angle_deg=30.0)
    for robot in range(2, n + 1):
        k, side = robot // 2, (1 if robot % 2 == 0 else -1)
        expected = (-k * d * math.cos(alpha), side * k * d * math.sin(alpha))
        np.testing.assert_allclose(slots[robot - 1], expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("d", [1.0, 2.0, 2.5])
def test_vee_is_the_mirror_of_wedge(d):
    wedge, vee = shape_offsets("wedge", 9, d), shape_offsets("vee", 9, d)
    np.testing.assert_array_equal(vee[:, 0], -wedge[:, 0])
    np.testing.assert_array_equal(vee[:, 1], wedge[:, 1])
    assert np.all(vee[1:, 0] > 0)  # open end forward, apex (robot 1) at the back


@pytest.mark.parametrize("side, name", [(1, "echelon_left"), (-1, "echelon_right")])
def test_echelon_is_one_diagonal_line(side, name):
    d, alpha = 1.5, math.radians(45.0)
    slots = shape_offsets(name, 7, d)
    ranks = np.arange(7)
    np.testing.assert_allclose(slots[:, 0], -ranks * d * math.cos(alpha), rtol=1e-12)
    np.testing.assert_allclose(slots[:, 1], side * ranks * d * math.sin(alpha), rtol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 6, 11])
@pytest.mark.parametrize("d", [0.5, 2.0])
def test_line_is_abreast_and_alternates_outwards(n, d):
    slots = shape_offsets("line", n, d)
    assert np.all(slots[:, 0] == 0.0)
    expected_y = [0.0] + [(i // 2) * d * (1 if i % 2 == 0 else -1) for i in range(2, n + 1)]
    np.testing.assert_allclose(slots[:, 1], expected_y, rtol=1e-12)
    np.testing.assert_allclose(step_lengths(np.sort(slots[:, 1])[:, None]), d, rtol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 10])
@pytest.mark.parametrize("d", [0.5, 2.0])
def test_column_is_single_file_behind_the_leader(n, d):
    slots = shape_offsets("column", n, d)
    assert np.all(slots[:, 1] == 0.0)
    np.testing.assert_allclose(slots[:, 0], -np.arange(n) * d, rtol=1e-12)
    np.testing.assert_allclose(step_lengths(slots), d, rtol=1e-12)


@pytest.mark.parametrize("d", [1.0, 2.0, 3.0])
def test_diamond_five_matches_the_paper(d):
    s = d / SQRT2
    expected = [(0, 0), (-s, s), (-s, -s), (-SQRT2 * d, 0), (-s, 0)]
    np.testing.assert_allclose(shape_offsets("diamond", 5, d), expected, rtol=1e-12, atol=1e-12)


def test_diamond_four_drops_the_centre():
    np.testing.assert_allclose(shape_offsets("diamond", 4), shape_offsets("diamond", 5)[:4])


@pytest.mark.parametrize("n", [4, *range(6, 41)])
def test_diamond_fills_a_rhombic_lattice_with_side_d(n):
    d = 2.0
    slots = shape_offsets("diamond", n, d)
    # Undo the 45° rotation: lattice coordinates must be non-negative integers.
    lattice = np.column_stack([-slots[:, 0] + slots[:, 1], -slots[:, 0] - slots[:, 1]]) / (
        SQRT2 * d
    )
    np.testing.assert_allclose(lattice, np.round(lattice), atol=1e-9)
    assert np.all(np.round(lattice) >= 0)
    np.testing.assert_allclose(neighbour_distances(slots), d, rtol=1e-12)


@pytest.mark.parametrize("m", [2, 3, 4, 6])
def test_diamond_square_counts_make_a_full_rhombus(m):
    slots = shape_offsets("diamond", m * m, 1.0)
    rear_tip = np.array([-(2 * (m - 1)) / SQRT2, 0.0])
    np.testing.assert_allclose(slots[-1], rear_tip, atol=1e-12)
    np.testing.assert_allclose(slots[:, 1].sum(), 0.0, atol=1e-9)  # symmetric left/right


def test_wedge_rear_tips_are_robots_4_and_5():
    slots = shape_offsets("wedge", 5)
    rear = set(np.flatnonzero(slots[:, 0] == slots[:, 0].min()) + 1)
    assert rear == {4, 5}
    assert slots[3, 1] > 0 > slots[4, 1]  # robot 4 left, robot 5 right


@pytest.mark.parametrize(
    "n, short, long",
    [(3, 1, 1), (4, 1, 2), (5, 1, 3), (6, 2, 3), (7, 2, 4), (10, 3, 6), (31, 10, 20)],
)
def test_j_long_arm_is_about_twice_the_short(n, short, long):
    slots = shape_offsets("j", n)
    assert np.count_nonzero(slots[:, 1] > 0) == short
    assert np.count_nonzero(slots[:, 1] < 0) == long
    followers = n - 1
    # The split is the integer one closest to 2:1.
    assert all(abs(long - 2 * short) <= abs(followers - 3 * s) for s in range(1, followers))


def test_j_starts_like_a_wedge_then_continues_on_the_right():
    j, wedge = shape_offsets("j", 10), shape_offsets("wedge", 10)
    np.testing.assert_array_equal(j[:7], wedge[:7])  # robots 1..7 alternate (short arm 3)
    assert np.all(j[7:, 1] < 0)


# ------------------------------------------------------------------------------------------
# invariances
# ------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(PREFIX_STABLE), n=team_sizes, d=spacings, alpha=half_angles)
def test_adding_a_robot_keeps_the_other_slots(name, n, d, alpha):
    small = shape_offsets(name, n, d, half_angle_deg=alpha)
    large = shape_offsets(name, n + 1, d, half_angle_deg=alpha)
    np.testing.assert_array_equal(large[:n], small)


@pytest.mark.parametrize("name", BUILT_IN)
@pytest.mark.parametrize("d", [0.1, 0.75, 3.0, 10.0])
def test_offsets_scale_with_the_spacing(name, d):
    for n in (min_robots(name), 5, 12):
        for centre in ("leader", "centroid"):
            scaled = shape_offsets(name, n, d, centre=centre)
            reference = d / 2.0 * shape_offsets(name, n, 2.0, centre=centre)
            np.testing.assert_allclose(scaled, reference, rtol=1e-12, atol=1e-12 * d)


def test_custom_offsets_are_not_scaled_by_the_spacing():
    offsets = [[0.0, 0.0], [-1.0, 2.0], [-1.0, -2.0]]
    for d in (0.5, 2.0, 7.0):
        np.testing.assert_array_equal(shape_offsets("custom", 3, d, offsets=offsets), offsets)


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_shape_every_size_is_valid(name):
    d = 2.0
    for n in range(min_robots(name), 41):
        slots = shape_offsets(name, n, d)
        assert slots.shape == (n, 2)
        assert slots.dtype == np.float64
        assert np.isfinite(slots).all()
        np.testing.assert_array_equal(slots[0], [0.0, 0.0])
        assert np.all(slots[:, 0] <= 0.0) or name == "vee"  # nobody ahead of the leader
        separation = min_slot_separation(slots)
        assert separation >= d * 0.5 - 1e-9
        assert separation >= guaranteed_separation(name, n, d) * (1 - 1e-12)
        centred = shape_offsets(name, n, d, centre="centroid")
        np.testing.assert_allclose(centred.mean(axis=0), 0.0, atol=1e-12 * n * d)
        np.testing.assert_allclose(centred - centred[0], slots, atol=1e-12 * n * d)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(["wedge", "vee", "j"]), n=team_sizes, alpha=half_angles)
def test_narrow_arms_separation_is_min_of_d_and_chord(name, n, alpha):
    n = max(n, min_robots(name))
    slots = shape_offsets(name, n, 2.0, half_angle_deg=alpha)
    expected = guaranteed_separation(name, n, 2.0, alpha)
    assert min_slot_separation(slots) == pytest.approx(expected, rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    points=st.lists(
        st.tuples(st.integers(-50, 50), st.integers(-50, 50)), min_size=2, max_size=30, unique=True
    ),
    centre=st.sampled_from(["leader", "centroid"]),
)
def test_custom_offsets_are_translated_by_the_centre_rule(points, centre):
    offsets = np.array(points, dtype=float) * 0.5
    slots = shape_offsets("custom", len(points), offsets=offsets, centre=centre)
    assert slots.shape == offsets.shape
    np.testing.assert_allclose(slots - slots[0], offsets - offsets[0], atol=1e-12)
    if centre == "leader":
        np.testing.assert_array_equal(slots[0], [0.0, 0.0])
    else:
        np.testing.assert_allclose(slots.mean(axis=0), 0.0, atol=1e-12)


def test_returned_array_is_a_new_array():
    offsets = np.array([[0.0, 0.0], [1.0, 0.0]])
    slots = shape_offsets("custom", 2, offsets=offsets)
    slots[1] = 99.0
    assert offsets[1, 0] == 1.0
    shape_offsets("wedge", 5)[0] = 5.0
    np.testing.assert_array_equal(shape_offsets("wedge", 5)[0], [0.0, 0.0])


# ------------------------------------------------------------------------------------------
# distances helpers
# ------------------------------------------------------------------------------------------


def test_neighbour_distances_and_min_separation():
    slots = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [10.0, 10.0]])
    np.testing.assert_allclose(neighbour_distances(slots), [3.0, 3.0, 4.0, math.hypot(7, 6)])
    assert min_slot_separation(slots) == 3.0
    assert min_slot_separation([[1.0, 1.0]]) == math.inf
    np.testing.assert_array_equal(neighbour_distances([[1.0, 1.0]]), [math.inf])
    assert min_slot_separation([[1.0, 1.0], [1.0, 1.0]]) == 0.0


def test_neighbour_distances_rejects_bad_arrays():
    with pytest.raises(ConfigError, match=r"^offsets: got .*expected a finite \(N, 2\) array"):
        neighbour_distances(np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="offsets: got"):
        neighbour_distances([[0.0, 0.0], [math.nan, 1.0]])


def test_large_team_is_fast_and_spaced():
    slots = shape_offsets("diamond", 100_000, 1.0)
    assert len(np.unique(slots.round(6), axis=0)) == 100_000
    assert min_slot_separation(slots) == pytest.approx(1.0, rel=1e-9)


# ------------------------------------------------------------------------------------------
# errors
# ------------------------------------------------------------------------------------------


def test_unknown_shape_suggests_the_closest_name():
    with pytest.raises(UnknownNameError) as info:
        shape_offsets("wegde", 5)
    message = str(info.value)
    assert message.startswith("formation.shape: got 'wegde', expected one of ")
    assert "did you mean 'wedge'" in message
    assert info.value.field == "formation.shape"
    with pytest.raises(UnknownNameError, match=r"formation\.shape: got 'hexagon'"):
        min_robots("hexagon")


@pytest.mark.parametrize("name", shape_names())
def test_too_few_robots(name):
    n = min_robots(name) - 1
    with pytest.raises(ConfigError) as info:
        shape_offsets(name, n)
    assert str(info.value).startswith(f"robots: got {n}, expected an integer ≥ {min_robots(name)}")
    assert repr(name) in str(info.value)


@pytest.mark.parametrize("n", [2.5, "5", True, None])
def test_robot_count_must_be_an_integer(n):
    with pytest.raises(ConfigError, match=rf"^robots: got {n!r}, expected an integer"):
        shape_offsets("line", n)


def test_numpy_integer_count_is_accepted():
    assert shape_offsets("line", np.int64(3)).shape == (3, 2)


@pytest.mark.parametrize("spacing, shown", [(0, "0"), (0.0, "0.0"), (-1, "-1"), (math.nan, "nan")])
def test_bad_spacing(spacing, shown):
    with pytest.raises(ConfigError) as info:
        shape_offsets("wedge", 5, spacing)
    assert str(info.value) == f"formation.spacing: got {shown}, expected a finite spacing > 0 m"


@pytest.mark.parametrize("spacing", [math.inf, "two", None])
def test_spacing_must_be_a_finite_number(spacing):
    with pytest.raises(ConfigError, match=rf"^formation.spacing: got {spacing!r}"):
        shape_offsets("line", 3, spacing)


@pytest.mark.parametrize("angle", [0, 90, 120, -10, math.nan])
def test_bad_half_angle(angle):
    with pytest.raises(ConfigError) as info:
        shape_offsets("wedge", 5, half_angle_deg=angle)
    assert str(info.value) == (
        f"formation.half_angle_deg: got {angle!r}, "
        "expected a half-angle strictly between 0 and 90 degrees"
    )


def test_bad_centre_rule():
    with pytest.raises(UnknownNameError, match=r"formation.centre: got 'centriod'.*'centroid'"):
        shape_offsets("line", 3, centre="centriod")


@pytest.mark.parametrize(
    "offsets, hint",
    [
        ([[0.0, 0.0], [1.0, 1.0]], "its shape is (2, 2)"),
        ([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]], "its shape is (3, 3)"),
        ([0.0, 1.0, 2.0], "its shape is (3,)"),
        ([[0.0, 0.0], [1.0, math.inf], [2.0, 0.0]], "robot 2's slot is not finite"),
        ([[0.0, 0.0], [1.0, 1.0], [0.0, 1e-12]], "robots 1 and 3 are 1e-12 m apart"),
    ],
)
def test_bad_custom_offsets(offsets, hint):
    with pytest.raises(ConfigError) as info:
        shape_offsets("custom", 3, offsets=offsets)
    message = str(info.value)
    assert message.startswith(f"formation.offsets: got {str(np.asarray(offsets).tolist())[:20]}")
    assert hint in message
    assert "\n" not in message


def test_custom_needs_offsets_and_others_refuse_them():
    with pytest.raises(ConfigError, match=r"^formation.offsets: got None.*'custom' needs"):
        shape_offsets("custom", 3)
    with pytest.raises(ConfigError, match=r"^formation.offsets: got \[\[0.0, 0.0\].*'wedge'"):
        shape_offsets("wedge", 2, offsets=[[0.0, 0.0], [-1.0, 1.0]])
    with pytest.raises(ConfigError, match=r"^formation\.offsets: got None"):
        SHAPES.get("custom").builder(3, 2.0, 0.5)


# ------------------------------------------------------------------------------------------
# registry
# ------------------------------------------------------------------------------------------


def _documented_shapes() -> dict[str, tuple[int, str]]:
    """``{shape: (min N, rule)}`` of the table in docs/formations.md."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "formations.md").read_text("utf-8")
    return {
        m[1]: (int(m[2]), m[3])
        for m in re.finditer(r"^\| `(\w+)` \| (\d+) \| (.+?) \|", text, re.M)
    }


def test_every_registered_shape_is_documented_and_builds_from_its_min_n():
    documented = _documented_shapes()
    assert list(documented) == shape_names(), "run: python scripts/make_formation_docs.py"
    for name, (min_n, rule) in documented.items():
        spec = SHAPES.get(name)
        assert (spec.name, spec.min_n, spec.description) == (name, min_n, rule)
        offsets = np.column_stack([np.arange(min_n + 1.0), np.zeros(min_n + 1)])
        for n in (min_n, min_n + 1):
            slots = shape_offsets(name, n, 2.0, offsets=offsets[:n] if name == "custom" else None)
            assert slots.shape == (n, 2) and min_slot_separation(slots) > 0, (name, n)
        if min_n > 1:
            with pytest.raises(ConfigError, match=f"expected an integer ≥ {min_n}"):
                shape_offsets(name, min_n - 1, 2.0, offsets=offsets[: min_n - 1])


def test_registering_a_name_twice_raises():
    spec = SHAPES.get("wedge")
    with pytest.raises(DuplicateNameError, match="'wedge' is already registered"):
        SHAPES.register("wedge", spec)
    assert SHAPES.get("wedge") is spec


def test_shape_spec_is_frozen():
    with pytest.raises(AttributeError):
        SHAPES.get("line").min_n = 1
