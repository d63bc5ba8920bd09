"""formationlab.bench: the rows of a (tiny) benchmark run, the case table and its rendering."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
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
    engine = [r for r in rows if r["case"] not in ("startup", "recompile")]
    engine = [r for r in engine if not r["case"].startswith("limit-")]
    pairs = [(r["case"], r["law"]) for r in engine]
    assert len(pairs) == len(set(pairs))
    cases = [c.case for c in bench.case_specs(quick=True, scale=0.01)]
    assert set(pairs) == {(c, law) for c in cases for law in bench.registered_laws()}
    assert {"single", "single+latency+loss", "batch"} <= set(cases)
    assert sum(c.startswith("large-") for c in cases) == 2
    assert [r["case"] for r in rows].count("startup") == 1
    assert [r["case"] for r in rows].count("recompile") == 1
    assert sorted(r["case"] for r in rows if r["case"].startswith("limit-")) == [
        "limit-batch",
        "limit-single",
    ]


def test_engine_figures_are_consistent(run):
    rows, _ = run
    for row in rows:
        if row["case"] in ("startup", "recompile"):
            continue
        for key in STEP_FIELDS:
            assert isinstance(row[key], float) and math.isfinite(row[key]) and row[key] > 0, key
        n, b = row["n_robots"], row["batch"]
        assert isinstance(n, int) and isinstance(b, int) and n >= 5 and b >= 1
        assert row["robot_steps_per_s"] == pytest.approx(row["steps_per_s"] * n * b, rel=1e-9)
        assert row["steps_per_s"] == pytest.approx(row["n_steps"] / row["wall_s"], rel=1e-9)
        assert row["ns_per_robot_step"] == pytest.approx(1e9 / row["robot_steps_per_s"], rel=1e-9)
        assert row["sim_time_s"] == pytest.approx(row["n_steps"] * row["dt_s"])
        assert row["repeats"] >= 1
        if not row["case"].startswith("limit-"):
            assert row["diverged"] == 0


def test_each_row_ran_its_case(run):
    """The rows report what was simulated: the case's team, batch, time, logging and comms."""
    rows, _ = run
    specs = {c.case: c for c in bench.case_specs(quick=True, scale=0.01)}
    for row in rows:
        if row["case"] in ("startup", "recompile") or row["case"].startswith("limit-"):
            continue
        case = specs[row["case"]]
        assert (row["n_robots"], row["batch"], row["log_every"]) == (
            case.n_robots,
            case.batch,
            case.log_every,
        ), row["case"]
        assert row["sim_time_s"] == pytest.approx(case.duration), row["case"]
        assert (
            row["log_rows"] == round(case.duration / row["control_period_s"]) // case.log_every + 1
        )
        for key, value in case.comms.items():
            assert f"{key}={value:g}" in row["options"], row["case"]
    assert any(specs[r["case"]].comms for r in rows if r["case"] in specs)


def test_startup_row(run):
    rows, _ = run
    (row,) = [r for r in rows if r["case"] == "startup"]
    assert row["steps_per_s"] is None and row["robot_steps_per_s"] is None
    assert 0 < row["import_s"] < row["wall_s"] <= row["process_s"]
    assert row["first_run_s"] > 0


def test_recompile_row_a_gain_change_costs_less_than_a_fresh_compile(run):
    """The live simulator's path: a gain change reuses every piece but the gains."""
    rows, _ = run
    (row,) = [r for r in rows if r["case"] == "recompile"]
    assert row["steps_per_s"] is None
    assert 0 < row["gain_change_ms"] < row["fresh_compile_ms"]
    assert 0 < row["duration_change_ms"] < row["fresh_compile_ms"]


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
    kernels = {row.get("kernel") for row in rows} - {None}
    assert kernels and all(kernel in text for kernel in kernels)  # which kernel ran each case


def _documented_cases() -> dict[str, tuple[int, int, float, int, str]]:
    """``{case: (teams, robots, simulated s, logged every n ticks, note)}`` of the table in
    docs/benchmarks.md."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md").read_text("utf-8")
    row = re.compile(r"^\| `([\w+-]+)` \| ([\d ]+) × ([\d ]+) \| ([\d.]+) s \| (\d+) ticks? [^|]*\|"
                     r"[^|]*\|(.*)\|$", re.M)  # fmt: skip
    return {
        m[1]: (int(m[2].replace(" ", "")), int(m[3].replace(" ", "")), float(m[4]), int(m[5]), m[6])
        for m in row.finditer(text)
    }


def test_full_cases_are_the_documented_ones():
    documented = _documented_cases()
    specs = bench.case_specs(quick=False)
    assert {c.case for c in specs} | {"startup"} == set(documented)
    for c in specs:
        teams, robots, seconds, log_every, note = documented[c.case]
        assert (c.batch, c.n_robots, c.duration, c.log_every) == (teams, robots, seconds, log_every)
        for key, value in c.comms.items():
            assert f"{key} = {value:g}" in note, (c.case, key)


def test_scale_multiplies_simulated_time_and_sizes():
    full = bench.case_specs(quick=False)
    half = bench.case_specs(quick=False, scale=0.5)
    assert len(half) == len(full)
    for c, ref in zip(half, full, strict=True):
        large = c.case.startswith("large-")
        assert c.duration == pytest.approx(ref.duration / 2), c.case
        assert c.n_robots == (ref.n_robots // 2 if large else ref.n_robots), c.case
        assert c.batch == (ref.batch // 2 if c.case == "batch" else ref.batch), c.case
        assert (c.log_every, c.comms) == (ref.log_every, ref.comms), c.case


def test_quick_cases_are_shorter_and_smaller():
    full = {c.case: c for c in bench.case_specs(quick=False)}
    quick = {c.case: c for c in bench.case_specs(quick=True)}
    for name in ("single", "single+latency+loss", "batch"):
        assert quick[name].duration < full[name].duration
        assert (quick[name].n_robots, quick[name].comms) == (full[name].n_robots, full[name].comms)
    assert quick["batch"].batch < full["batch"].batch
    big = [c.n_robots for c in full.values() if c.case.startswith("large-")]
    small = [c.n_robots for c in quick.values() if c.case.startswith("large-")]
    assert len(big) == len(small) == 2 and max(small) < max(big)


def test_case_selection_is_checked():
    with pytest.raises(ValueError, match="cases"):
        bench.case_specs(cases=["nope"])
    with pytest.raises(ValueError, match="scale"):
        bench.case_specs(scale=0.0)
    assert [c.case for c in bench.case_specs(cases=["single"])] == ["single"]


def test_rows_report_simulated_robot_seconds_per_second_at_a_stated_accuracy(run):
    """``sim_robot_seconds_per_s`` = robot-steps/s × dt; ``max_position_error_m`` the run's
    integration against dt/10 (RK4 at 1 ms: at rounding level)."""
    rows, _ = run
    for row in rows:
        if row["case"] in ("startup", "recompile"):
            assert row["sim_robot_seconds_per_s"] is None and row["max_position_error_m"] is None
            continue
        if row["case"].startswith("limit-"):
            assert row["max_position_error_m"] is None  # the engine row of its case has it
            continue
        assert row["sim_robot_seconds_per_s"] == pytest.approx(
            row["robot_steps_per_s"] * row["dt_s"], rel=1e-9
        )
        assert 0.0 <= row["max_position_error_m"] < 1e-9, row


def test_the_position_error_is_measured_not_assumed(monkeypatch):
    """A less accurate integration is measured as such: the same case by RK4 at dt = 10 ms
    (one step per tick) errs far more than the exact tick."""
    case = bench.case_specs(quick=True, scale=0.05, cases=["single"])[0]
    fine = bench.position_error(case, "coupled")
    original = bench._scenario_data

    def coarse(case, law, seed):
        data = original(case, law, seed)
        data["integration"] = {**data["integration"], "dt": 0.01}
        data["model"] = {"name": "unicycle", "integrator": "rk4"}
        return data

    monkeypatch.setattr(bench, "_scenario_data", coarse)
    rough = bench.position_error(case, "coupled")
    assert rough > 100 * max(fine, 1e-16) and rough > 1e-12


def test_the_position_error_reference_is_rk4_at_a_tenth_of_dt(monkeypatch):
    """The reference is an independent integration (RK4), not the exact tick run again."""
    import formationlab.simulation as simulation

    seen = []
    original = simulation.simulate_batch

    def spy(scenarios):
        seen.extend(scenarios)
        return original(scenarios)

    monkeypatch.setattr(simulation, "simulate_batch", spy)
    case = bench.case_specs(quick=True, scale=0.05, cases=["single"])[0]
    bench.position_error(case, "coupled")
    run, ref = seen
    assert run.model.params().integrator == "exact"
    assert ref.model.params().integrator == "rk4"
    assert ref.integration.dt == pytest.approx(run.integration.dt / 10)


def test_the_limit_kernel_computes_what_the_engine_computes():
    """Same arithmetic: the limit kernel's final states equal the engine's on the benchmark's
    scenario (a batch of differently started teams) to rounding."""
    from formationlab.engine import run_engine
    from formationlab.limit_kernel import LimitRun

    case = bench.Case("batch", 5, 70, 3.0, 100)  # two chunks, the second padded
    inp = bench.engine_inputs(case, "coupled")
    engine = run_engine(inp).state
    limit = LimitRun(inp).run()
    assert limit.shape == engine.shape
    assert np.abs(limit - engine).max() < 1e-9
    assert np.abs(engine[0] - engine[1]).max() > 1e-3  # the teams differ


def test_the_limit_kernel_refuses_what_it_does_not_model():
    from formationlab.limit_kernel import LimitRun

    case = bench.Case("single+latency+loss", 5, 1, 0.1, 1, dict(bench.LATENCY_LOSS))
    with pytest.raises(ValueError, match=r"no latency.*no loss or noise"):
        LimitRun(bench.engine_inputs(case, "coupled"))
    with pytest.raises(ValueError, match="the coupled law"):
        LimitRun(bench.engine_inputs(bench.Case("single", 5, 1, 0.1, 1), "passivity"))


def test_limit_rows_and_ratios(run):
    rows, _ = run
    by_case = {(r["case"], r["law"]): r for r in rows}
    for case in ("single", "batch"):
        limit = by_case[(f"limit-{case}", "coupled")]
        assert limit["sim_robot_seconds_per_s"] > 0
        engine = by_case[(case, "coupled")]
        assert engine["of_limit"] == pytest.approx(
            engine["sim_robot_seconds_per_s"] / limit["sim_robot_seconds_per_s"]
        )
    assert all("of_limit" not in r for r in rows if r["law"] != "coupled")
