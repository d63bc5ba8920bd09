"""formationlab.bench: the rows of a (tiny) benchmark run, the case table and its rendering."""

from __future__ import annotations

import io
import json
import math

import pytest
from rich.console import Console

from formationlab import bench

KEYS = {"case", "law", "n_robots", "batch", "steps_per_s", "robot_steps_per_s"}
STEP_FIELDS = ("steps_per_s", "robot_steps_per_s", "ns_per_robot_step", "wall_s", "sim_time_s")


@pytest.fixture(scope="module")
def run() -> tuple[list[dict], str]:
    out = io.StringIO()
    console = Console(file=out, width=200, color_system=None)
    rows = bench.run_benchmarks(quick=True, progress=console, scale=0.01, startup_repeats=1)
    return rows, out.getvalue()


def test_rows_have_the_json_keys_and_are_json(run):
    rows, _ = run
    assert rows
    for row in rows:
        assert set(row) >= KEYS, row
    text = json.dumps(rows, allow_nan=False)  # no NaN/inf: strict JSON
    assert json.loads(text) == rows


def test_one_row_per_case_and_law(run):
    rows, _ = run
    engine = [r for r in rows if r["case"] != "startup"]
    pairs = [(r["case"], r["law"]) for r in engine]
    assert len(pairs) == len(set(pairs))
    cases = [c.case for c in bench.case_specs(quick=True, scale=0.01)]
    assert set(pairs) == {(c, law) for c in cases for law in bench.LAWS}
    assert {"single", "single+latency+loss", "batch"} <= set(cases)
    assert sum(c.startswith("large-") for c in cases) == 2
    assert [r["case"] for r in rows].count("startup") == 1


def test_engine_figures_are_consistent(run):
    rows, _ = run
    for row in rows:
        if row["case"] == "startup":
            continue
        for key in STEP_FIELDS:
            assert isinstance(row[key], float) and math.isfinite(row[key]) and row[key] > 0, key
        n, b = row["n_robots"], row["batch"]
        assert isinstance(n, int) and isinstance(b, int) and n >= 5 and b >= 1
        assert row["robot_steps_per_s"] == pytest.approx(row["steps_per_s"] * n * b, rel=1e-9)
        assert row["steps_per_s"] == pytest.approx(row["n_steps"] / row["wall_s"], rel=1e-9)
        assert row["ns_per_robot_step"] == pytest.approx(1e9 / row["robot_steps_per_s"], rel=1e-9)
        assert row["sim_time_s"] == pytest.approx(row["n_steps"] * row["dt_s"])
        assert row["diverged"] == 0
        assert row["repeats"] >= 1


def test_latency_case_and_batch_shape(run):
    rows, _ = run
    by = {(r["case"], r["law"]): r for r in rows}
    lat = by[("single+latency+loss", "coupled")]
    assert "latency_own=0.02" in lat["options"] and "loss=0.2" in lat["options"]
    assert by[("batch", "coupled")]["batch"] >= 2
    assert by[("batch", "coupled")]["log_every"] == 100
    assert by[("single", "coupled")]["log_every"] == 1


def test_startup_row(run):
    rows, _ = run
    (row,) = [r for r in rows if r["case"] == "startup"]
    assert row["steps_per_s"] is None and row["robot_steps_per_s"] is None
    assert 0 < row["import_s"] < row["wall_s"] <= row["process_s"]
    assert row["first_run_s"] > 0


def test_progress_prints_one_line_per_row(run):
    rows, text = run
    lines = text.strip().splitlines()
    assert len(lines) == len(rows)
    for row, line in zip(rows, lines, strict=True):
        assert line.startswith(row["case"])


def test_format_table_renders_every_row(run):
    rows, _ = run
    table = bench.format_table(rows)
    assert table.row_count == len(rows)
    console = Console(record=True, width=160, file=io.StringIO(), color_system=None)
    console.print(table)
    text = console.export_text()
    for row in rows:
        assert row["case"] in text
    assert "robot-" in text and "—" in text  # the startup row has no step figures


def test_full_case_parameters():
    specs = {c.case: c for c in bench.case_specs(quick=False)}
    assert specs["single"].duration == 60.0 and specs["single"].n_robots == 5
    assert specs["single"].log_every == 1
    assert specs["single+latency+loss"].comms == bench.LATENCY_LOSS
    assert specs["batch"].batch == 1000 and specs["batch"].duration == 60.0
    assert specs["batch"].log_every == 100
    assert specs["large-1k"].n_robots == 1000 and specs["large-100k"].n_robots == 100_000
    quick = {c.case: c for c in bench.case_specs(quick=True)}
    assert quick["single"].duration == 10.0 and quick["batch"].batch == 200
    assert quick["large-10k"].n_robots == 10_000


def test_case_selection_is_checked():
    with pytest.raises(ValueError, match="cases"):
        bench.case_specs(cases=["nope"])
    with pytest.raises(ValueError, match="scale"):
        bench.case_specs(scale=0.0)
    assert [c.case for c in bench.case_specs(cases=["single"])] == ["single"]
