"""Golden trajectories: the current engine must reproduce the stored numbers.

Every case of ``tests/golden/manifest.json`` is re-simulated from its stored, fully resolved
scenario and compared with its ``.npz``: the 19 log columns and the 9 frame columns (matched by
name), the log times, radii, edges, the switch fire times and the divergence flag and time.

The tolerance (:data:`RTOL`, :data:`ATOL`) absorbs a reordering of floating-point operations and
nothing else. A failure here after a refactor means the refactor changed the physics; the
goldens are regenerated (``scripts/make_golden.py``) only when that is intended.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formationlab.laws import get_law, law_names
from formationlab.layout import FRAME_COLUMNS, LOG_COLUMNS
from formationlab.result import SimulationResult
from formationlab.simulation import simulate

GOLDEN = Path(__file__).parent / "golden"
MANIFEST: dict[str, Any] = json.loads((GOLDEN / "manifest.json").read_text(encoding="utf-8"))
CASES: dict[str, dict[str, Any]] = MANIFEST["cases"]

RTOL = 1e-9
ATOL = 1e-9  # metres, seconds, radians, newtons: every stored quantity is O(1)–O(100)


def stored(name: str) -> dict[str, Any]:
    """A case's arrays from its ``.npz`` plus its scalars from the manifest."""
    case = CASES[name]
    with np.load(GOLDEN / case["file"], allow_pickle=False) as data:
        out: dict[str, Any] = {key: data[key] for key in data.files}
    out.update({key: case[key] for key in ("switch_times", "diverged", "diverged_at")})
    return out


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return abs(a - b) <= ATOL + RTOL * abs(b)


def _worst(actual: np.ndarray, expected: np.ndarray, what: str) -> str | None:
    """None if ``actual`` matches ``expected``, else where and by how much it differs most."""
    if actual.shape != expected.shape:
        return f"{what}: shape {actual.shape}, golden {expected.shape}"
    bad = ~np.isclose(actual, expected, rtol=RTOL, atol=ATOL, equal_nan=True)
    if not bad.any():
        return None
    gap = np.nan_to_num(np.abs(actual - expected) - RTOL * np.abs(expected), nan=np.inf)
    at = np.unravel_index(np.argmax(np.where(bad, gap, -np.inf)), gap.shape)
    return (
        f"{what}: {int(bad.sum())} values differ, worst at index {tuple(int(i) for i in at)}: "
        f"{actual[at]!r} vs golden {expected[at]!r}"
    )


def differences(result: SimulationResult, golden: dict[str, Any]) -> list[str]:
    """Every way ``result`` departs from ``golden`` (an empty list when it matches)."""
    found: list[str] = []
    if result.diverged != golden["diverged"] or not _close(
        result.diverged_at, golden["diverged_at"]
    ):
        found.append(
            f"diverged {result.diverged} at {result.diverged_at}, "
            f"golden {golden['diverged']} at {golden['diverged_at']}"
        )
    if len(result.switch_times) != len(golden["switch_times"]) or not all(
        _close(a, b) for a, b in zip(result.switch_times, golden["switch_times"], strict=True)
    ):
        found.append(f"switch times {result.switch_times}, golden {golden['switch_times']}")
    if result.log.shape != golden["log"].shape:
        found.append(f"log shape {result.log.shape}, golden {golden['log'].shape}")
        return found
    checks = [("t", result.t, golden["t"]), ("radius", result.radius, golden["radius"])]
    for k, name in enumerate(MANIFEST["log_columns"]):
        checks.append(
            (f"log {name}", result.log[..., LOG_COLUMNS.index(name)], golden["log"][..., k])
        )
    for k, name in enumerate(MANIFEST["frame_columns"]):
        checks.append(
            (f"frame {name}", result.frame[:, FRAME_COLUMNS.index(name)], golden["frame"][:, k])
        )
    found += [msg for what, a, b in checks if (msg := _worst(a, b, what)) is not None]
    if not np.array_equal(result.edges, golden["edges"]):
        found.append(f"edges {result.edges.tolist()}, golden {golden['edges'].tolist()}")
    return found


@pytest.mark.parametrize("name", list(CASES))
def test_engine_reproduces_golden_trajectory(name):
    result = simulate(CASES[name]["scenario"])
    problems = differences(result, stored(name))
    assert not problems, f"{name} departs from its golden:\n" + "\n".join(problems)


def test_every_registered_law_has_a_moving_and_a_stress_golden():
    covered = {(case["law"], case["kind"]) for case in CASES.values()}
    missing = [
        f"{law}-{kind}"
        for law in law_names()
        for kind in ("moving", "stress")
        if (law, kind) not in covered
    ]
    assert not missing, f"no golden for {missing}: add them to scripts/make_golden.py"


def test_goldens_exercise_switches_delays_losses_noise_and_divergence():
    """Each path the goldens are meant to pin is really taken in at least one stored run."""
    for name, case in CASES.items():
        sc = case["scenario"]
        if case["kind"] == "moving":
            assert len(case["switch_times"]) >= 2 and None not in case["switch_times"], name
        if case["kind"] == "stress":
            comms, noise = sc["comms"], sc["noise"]
            assert comms["order"] == "sequential", name
            assert min(comms["latency_own"], comms["latency_neighbour"], comms["loss"]) > 0, name
            assert min(noise.values()) > 0, name
            # the actuator limits bind somewhere, so the clipping is pinned too
            force = np.abs(stored(name)["log"][..., LOG_COLUMNS.index("F")])
            assert np.isclose(force.max(), sc["limits"]["force"], rtol=1e-12), name
    assert any(case["diverged"] for case in CASES.values())


@pytest.mark.parametrize("name", [n for n, c in CASES.items() if c["kind"] == "moving"])
def test_golden_check_catches_a_gain_changed_by_one_part_per_million(name):
    scenario = json.loads(json.dumps(CASES[name]["scenario"]))
    law = get_law(scenario["law"]["name"])
    first = law.gain_names()[0]
    scenario["law"][first] = (np.asarray(scenario["law"][first]) * (1 + 1e-6)).tolist()
    problems = differences(simulate(scenario), stored(name))
    assert any(p.startswith("log x:") for p in problems), problems


def test_golden_check_tolerates_rounding_but_not_ten_nanometres():
    golden = stored("coupled-door")
    result = SimulationResult(
        t=golden["t"],
        log=golden["log"] * (1 + 1e-13),
        frame=golden["frame"],
        radius=golden["radius"],
        edges=golden["edges"],
        diverged=golden["diverged"],
        diverged_at=golden["diverged_at"],
        switch_times=golden["switch_times"],
        scenario={},
    )
    assert differences(result, golden) == []
    y = LOG_COLUMNS.index("y")
    result.log[5, 2, y] += 1e-8
    assert differences(result, golden) == [
        f"log y: 1 values differ, worst at index (5, 2): {result.log[5, 2, y]!r} "
        f"vs golden {golden['log'][5, 2, y]!r}"
    ]
