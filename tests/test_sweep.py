"""Sweeps (formationlab.sweep, ``formationlab sweep``): the runs planned, the Parquet table
and the kept trajectories written by shards, their independence of the sharding, resuming,
failures, bad input; compare and reproduce on the same shard runner."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

import formationlab.sweep as sweep_module
from formationlab.analysis import predict
from formationlab.catalogue import get_scenario
from formationlab.cli import app
from formationlab.errors import ConfigError
from formationlab.result import TRAJECTORY_COLUMNS
from formationlab.simulation import simulate, simulate_batch
from formationlab.sweep import (
    Keep,
    kept_rates,
    parse_axis,
    parse_keep,
    plan_runs,
    read_table,
    read_trajectories,
    run_scenario,
    simulate_in_shards,
    sweep,
)

BASE = get_scenario("line-forward").with_overrides({"integration.duration": 4.0})
GRID = [parse_axis("law.kf=0.1:2:3", "--grid"), parse_axis("comms.latency_own=0,0.2", "--grid")]


def _rows(table) -> list[dict]:
    return table.to_pylist()


def _same(a: list[dict], b: list[dict]) -> bool:
    """Equal row by row, NaN equal to NaN."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x.keys() != y.keys():
            return False
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v):
                continue
            if u != v:
                return False
    return True


def test_axis_specs():
    assert parse_axis("law.kf=0:1:3", "--grid").values == (0.0, 0.5, 1.0)
    assert parse_axis("comms.order=synchronous,sequential", "--grid").values == (
        "synchronous", "sequential")  # fmt: skip
    # 0 and 0.2 are one column type
    assert parse_axis("comms.latency_own=0,0.2", "--grid").values == (0.0, 0.2)
    assert parse_axis("robots.count=3,5", "--grid").values == (3, 5)
    r = parse_axis("law.kg=log:0.1:10", "--random")
    assert (r.kind, r.low, r.high) == ("log_uniform", 0.1, 10.0)
    assert parse_axis("law.kg=0.5:2", "--random").kind == "uniform"


def test_the_runs_are_every_combination_times_every_sample_times_every_seed():
    axes = [*GRID, parse_axis("law.kg=log:0.5:2", "--random")]
    runs = plan_runs(BASE, axes, seeds=2, samples=4, sampling="latin")
    assert len(runs) == 3 * 2 * 4 * 2
    assert [r.index for r in runs] == list(range(len(runs)))
    assert [r.seed for r in runs[:4]] == [BASE.seed, BASE.seed + 1] * 2  # the seed fastest
    kg = np.array([r.values["law.kg"] for r in runs])
    assert np.all((kg >= 0.5) & (kg <= 2.0)) and len(set(kg)) == 4
    # a Latin hypercube: one sample in each quarter of the (log) range
    quarters = np.floor(4 * np.log(np.unique(kg) / 0.5) / np.log(4.0))
    assert sorted(quarters) == [0, 1, 2, 3]
    assert plan_runs(BASE, axes, 2, 4, "latin") == runs  # the same draw from the same seed
    sobol = plan_runs(BASE, axes, 1, 4, "sobol")
    assert {r.values["law.kg"] for r in sobol} != set(kg)


def test_the_table_is_the_runs_metrics_and_the_predictors_verdict(tmp_path):
    result = sweep(BASE, GRID, tmp_path / "s", seeds=2)
    rows = _rows(result.table())
    runs = plan_runs(BASE, GRID, seeds=2)
    assert [r["run"] for r in rows] == [r.index for r in runs]
    for row, run in zip(rows, runs, strict=True):
        assert row["law.kf"] == run.values["law.kf"] and row["seed"] == run.seed
    # a row is the run's own metrics, as simulate gives them
    probe = runs[7]
    scenario = BASE.with_overrides({**probe.values, "seed": probe.seed})
    team = simulate(scenario).metrics()["team"]
    for key in ("final_error_m", "max_error_m", "control_effort", "diverged", "collisions"):
        assert rows[7][key] == team[key], key
    assert rows[7]["predicted_verdict"] == predict(scenario).verdict
    assert "predicted_T_star_s" not in rows[7]  # the bounds only on request (a search each)
    bounds = sweep(BASE, GRID[:1], tmp_path / "b", predict="bounds").table().to_pylist()
    from formationlab.analysis import critical_values

    b = critical_values(BASE.with_overrides({"law.kf": 2.0}))
    assert (bounds[-1]["predicted_T_star_s"], bounds[-1]["predicted_tau_star_s"]) == (
        b.control_period, b.latency)  # fmt: skip
    assert (Path(result.directory) / "sweep.yaml").exists()


@pytest.mark.parametrize("keep", ["none", "every=3"])
def test_the_table_does_not_depend_on_the_shard_size_and_a_rerun_reuses_every_shard(tmp_path, keep):
    whole = sweep(BASE, GRID, tmp_path / "whole", seeds=2, keep=keep)
    small = sweep(BASE, GRID, tmp_path / "small", seeds=2, shard_size=5, keep=keep)
    assert (whole.shards_run, small.shards_run) == (1, 3)
    assert _same(_rows(whole.table()), _rows(small.table()))
    if keep != "none":  # and the trajectories, bit for bit
        assert whole.trajectories().equals(small.trajectories())
    again = sweep(BASE, GRID, tmp_path / "small", seeds=2, shard_size=5, keep=keep)
    assert (again.shards_run, again.shards_reused) == (0, 3)
    # a lost shard is the only one run again
    parts = sorted((tmp_path / "small" / "runs").glob("part-*.parquet"))
    parts[1].unlink()
    mtimes = {p: p.stat().st_mtime_ns for p in (parts[0], parts[2])}
    resumed = sweep(BASE, GRID, tmp_path / "small", seeds=2, shard_size=5, keep=keep)
    assert (resumed.shards_run, resumed.shards_reused) == (1, 2)
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    assert _same(_rows(whole.table()), _rows(read_table(tmp_path / "small")))
    if keep != "none":
        assert whole.trajectories().equals(read_trajectories(tmp_path / "small"))


def test_a_failing_shard_is_retried_once_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    real = sweep_module.run_shard
    calls = []

    def flaky(base, runs, *args):
        calls.append(runs[0].index)
        if runs[0].index == 5:
            raise RuntimeError("a worker lost its disk")
        return real(base, runs, *args)

    monkeypatch.setattr(sweep_module, "run_shard", flaky)
    result = sweep(BASE, GRID, tmp_path / "s", seeds=2, shard_size=5, predict="none")
    assert calls.count(5) == 2  # tried twice
    assert len(result.failed) == 1 and "lost its disk" in next(iter(result.failed.values()))
    assert (tmp_path / "s" / "failed" / f"{next(iter(result.failed))}.txt").exists()
    assert sorted(r["run"] for r in _rows(result.table())) == [*range(5), *range(10, 12)]
    monkeypatch.setattr(sweep_module, "run_shard", real)
    healed = sweep(BASE, GRID, tmp_path / "s", seeds=2, shard_size=5, predict="none")
    assert healed.failed == {} and healed.shards_run == 1
    assert not list((tmp_path / "s" / "failed").glob("*.txt"))
    assert [r["run"] for r in _rows(healed.table())] == list(range(12))


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--grid", "law.kf=1:2"], "--grid law.kf"),
        (["--grid", "law.kff=1,2"], "law.kff"),
        (["--random", "law.kf=2:1", "--samples", "3"], "--random law.kf"),
        (["--random", "law.kf=1:2"], "--samples"),
        (["--grid", "law.kf=1,2", "--sampling", "sobl"], "--sampling"),
        (["--grid", "law.kf=1,2", "--seeds", "0"], "--seeds"),
        (["--grid", "law.kf=1,2", "--predict", "bound"], "--predict"),
        (["--grid", "law.kf=1,2", "--keep", "every=0"],
         "--keep: got 'every=0', expected none, summary or every=K (K a whole number ≥ 1)"),
        (["--grid", "law.kf=1,2", "--keep", "all"], "--keep: got 'all', expected none,"),
        (["--grid", "law.kf=1,2", "--keep", "every=1.5"], "--keep: got 'every=1.5'"),
        ([], "--grid: got None, expected at least one --grid or --random axis, or --seeds ≥ 2"),
    ],
)  # fmt: skip
def test_bad_sweep_specs_are_one_line_exit_2_and_write_nothing(tmp_path, args, field):
    out = tmp_path / "s"
    res = CliRunner().invoke(app, ["sweep", "line-forward", *args, "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and field in lines[0], res.output
    assert not out.exists()


def test_the_cli_writes_the_table_and_reports(tmp_path):
    out = tmp_path / "s"
    res = CliRunner().invoke(app, ["sweep", "line-forward", "--grid", "law.kf=0.1,1",
                                   "--seeds", "2", "--set", "integration.duration=3",
                                   "--keep", "none", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "4 runs (1 shards run, 0 reused); 0 diverged" in res.output
    assert read_table(out).num_rows == 4
    # --keep none: the table alone
    assert "summary:" not in res.output and not (out / "summary.html").exists()
    assert not (out / "trajectories").exists()
    res = CliRunner().invoke(app, ["sweep", "line-forward", "--grid", "law.kf=0.1,1",
                                   "--seeds", "2", "--set", "integration.duration=3",
                                   "--keep", "every=2", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "4 runs (1 shards run, 0 reused)" in res.output  # run again for its trajectories
    assert "summary: " in res.output and (out / "summary.html").exists()
    assert "trajectories: " in res.output and (out / "trajectories" / "every=2").is_dir()
    assert sorted(set(read_trajectories(out).column("run").to_pylist())) == [0, 1, 2, 3]


def test_a_monte_carlo_over_seeds_needs_no_axis_and_draws_the_distributions(tmp_path):
    out = tmp_path / "mc"
    res = CliRunner().invoke(app, ["sweep", "line-forward", "--seeds", "30", "--set",
                                   "integration.duration=3", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "30 runs (1 shards run, 0 reused); 0 diverged" in res.output
    rows = _rows(read_table(out))
    assert [r["seed"] for r in rows] == list(range(rows[0]["seed"], rows[0]["seed"] + 30))
    # the seeds perturb the start: the runs differ, each is its own scenario's run
    assert len({r["max_error_m"] for r in rows}) == 30
    probe = simulate(get_scenario("line-forward").with_overrides(
        {"integration.duration": 3.0, "seed": rows[4]["seed"]}))  # fmt: skip
    assert rows[4]["max_error_m"] == probe.team_metrics()["max_error_m"]
    page = (out / "summary.html").read_text()
    assert "axes: none (seeds only)" in page and (out / "summary_runs.png").exists()


@pytest.mark.slow
def test_a_killed_sweep_resumes_where_it_stopped(tmp_path):
    """A sweep in a subprocess, killed once some shards are written, rerun: the finished
    shards are not run again and the table is the uninterrupted sweep's."""
    out = tmp_path / "killed"
    # 20 shards of 3 one-minute runs: long enough to be killed midway, short enough to rerun
    cmd = [sys.executable, "-m", "formationlab", "sweep", "line-forward", "--grid",
           "law.kf=0.1:2:20", "--seeds", "3", "--shard-size", "3", "--predict", "none",
           "--set", "integration.duration=60", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts = out / "runs"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(parts.glob("part-*.parquet"))) < 2:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    written = {p: p.stat().st_mtime_ns for p in parts.glob("part-*.parquet")}
    assert 2 <= len(written) < 20, "the sweep was to be killed midway"
    res = CliRunner().invoke(app, cmd[3:])
    assert res.exit_code == 0, res.output
    assert f"({20 - len(written)} shards run, {len(written)} reused)" in res.output
    assert all(p.stat().st_mtime_ns == t for p, t in written.items())
    assert not list(parts.glob(".*.tmp"))  # what the killed one was writing is gone
    clean = sweep(get_scenario("line-forward").with_overrides({"integration.duration": 60.0}),
                  [parse_axis("law.kf=0.1:2:20", "--grid")], tmp_path / "clean", seeds=3,
                  shard_size=3, predict="none")  # fmt: skip
    assert _same(_rows(read_table(out)), _rows(clean.table()))


# --------------------------------------------------------------------------- on Dask


def test_the_table_and_trajectories_are_the_same_on_a_local_dask_cluster(tmp_path):
    here = sweep(BASE, GRID, tmp_path / "here", seeds=2, shard_size=5, keep="every=3")
    there = sweep(BASE, GRID, tmp_path / "there", seeds=2, shard_size=5, workers=2,
                  keep="every=3")  # fmt: skip
    assert there.shards_run == 3 and there.failed == {}
    assert _same(_rows(here.table()), _rows(there.table()))
    assert here.trajectories().equals(there.trajectories())


def test_local_cluster_workers_allocate_and_thread_as_in_process():
    """Dask's default ``MALLOC_TRIM_THRESHOLD_`` freezes glibc's mmap threshold at 128 kB (a
    shard then ran 1.9× slower on a worker, page-faulting its temporaries); the workers that
    ``--workers`` starts get glibc's own ceilings and one numba thread each."""
    before = os.environ.get("NUMBA_NUM_THREADS")
    client, cluster = sweep_module._client(None, 1)
    # this process's numba threads may be running: its environment must not change them
    assert os.environ.get("NUMBA_NUM_THREADS") == before
    try:
        env = next(iter(client.run(lambda: dict(os.environ)).values()))
        threads = next(iter(client.run(lambda: __import__("numba").get_num_threads()).values()))
    finally:
        client.close()
        cluster.close()
    for key, value in sweep_module.WORKER_ENVIRONMENT.items():
        assert env.get(key) == value, key
    assert threads == 1


def test_a_base_from_another_process_lends_its_compiled_pieces():
    """A worker receives the base without its compiled form; the runs must still share its
    frame table and plan instead of rebuilding them one by one (2.4× slower otherwise)."""
    import pickle

    travelled = pickle.loads(pickle.dumps(get_scenario("door-crossing")))
    assert travelled._compiled is None
    runs = plan_runs(travelled, [], seeds=2)
    results = sweep_module.simulate_runs(travelled, runs)
    assert travelled._compiled is not None
    frame = travelled.compile().frame
    assert all(sweep_module.run_scenario(travelled, r).compile().frame is frame for r in runs)
    assert len(results) == 2


@pytest.fixture
def dask_cluster(tmp_path):
    """A real ``dask scheduler`` and ``dask worker`` pair on loopback, as a user starts them."""
    dask = Path(sys.executable).with_name("dask")
    file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--scheduler-file", str(file), *common],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    procs = [scheduler]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        import json

        address = json.loads(file.read_text())["address"]
        procs.append(subprocess.Popen(
            [str(dask), "worker", "--scheduler-file", str(file), "--nworkers", "2",
             "--nthreads", "1", *common],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ))  # fmt: skip
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


@pytest.mark.slow
def test_the_table_is_the_same_on_a_real_scheduler_and_workers(tmp_path, dask_cluster):
    assert dask_cluster.startswith("tcp://127.0.0.1:")
    here = sweep(BASE, GRID, tmp_path / "here", seeds=2, shard_size=4, keep="every=3")
    res = CliRunner().invoke(app, ["sweep", "line-forward", "--grid", "law.kf=0.1:2:3",
                                   "--grid", "comms.latency_own=0,0.2", "--seeds", "2",
                                   "--shard-size", "4", "--set", "integration.duration=4",
                                   "--scheduler", dask_cluster, "--keep", "every=3",
                                   "--out", str(tmp_path / "there")])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "12 runs (3 shards run, 0 reused)" in res.output
    assert _same(_rows(here.table()), _rows(read_table(tmp_path / "there")))
    assert here.trajectories().equals(read_trajectories(tmp_path / "there"))


@pytest.mark.parametrize(
    ("args", "field"),
    [(["--workers", "0"], "--workers"),
     (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler"),
     (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "--workers")],
)  # fmt: skip
def test_a_bad_cluster_is_one_line_exit_2_and_writes_nothing(tmp_path, args, field):
    out = tmp_path / "s"
    res = CliRunner().invoke(
        app, ["sweep", "line-forward", "--grid", "law.kf=1,2", *args, "--out", str(out)]
    )
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}"), res.output
    assert not out.exists()


# --------------------------------------------------------------------------- summary.html


def test_the_maps_predicted_boundary_is_the_closed_form_and_the_simulation_agrees(tmp_path):
    """A coupled k_p × T grid (k_g varied; D_G = D_F = 0.5 so that 2 k_d / k_p binds): the
    predictor's verdict turns to "diverges" exactly past the closed-form ZOH bound T*(k_g) of
    the worst ring mode, and the simulated runs grow or not alike away from it."""
    from formationlab.analysis.stability import sampling_bound
    from formationlab.scenario import parse_scenario
    from formationlab.viz.sweep_summary import grid_summary

    base = parse_scenario({"law": {"name": "coupled", "kg": 1.0, "dg": 0.5, "kf": 0.5,
                                   "df": 0.5},
                           "initial": {"position_noise": 0.01},
                           "integration": {"duration": 60.0}})  # fmt: skip
    axes = [parse_axis("law.kg=0.5:3:6", "--grid"),
            parse_axis("integration.control_period=0.05:0.6:12", "--grid")]  # fmt: skip
    result = sweep(base, axes, tmp_path / "map", keep="summary")
    rows = _rows(result.table())
    g = grid_summary(rows, "law.kg", "integration.control_period")
    checked = 0
    for j, kg in enumerate(g["x"]):
        bound = sampling_bound(kg, 0.5, 0.5, 0.5, 5)
        for i, period in enumerate(g["y"]):
            if abs(period - bound) <= 0.002:
                continue  # on the engine's dt grid the bound is exact to a step
            assert g["predicted_diverges"][i, j] == (period > bound), (kg, period, bound)
            if abs(period - bound) > 0.3 * bound:  # near it a mode grows slowly
                assert g["grew"][i, j] == (period > bound), (kg, period, bound)
                checked += 1
    assert checked > 40
    html = (tmp_path / "map" / "summary.html").read_text(encoding="utf-8")
    assert 'id="fig-summary_map"' in html and "data:image/png;base64," in html
    assert html.count("<tr>") == 6 * 12 + 1  # a row per setting, and the header


def test_a_one_axis_sweep_draws_curves_with_the_seeds_band(tmp_path):
    result = sweep(BASE, [parse_axis("law.kf=0.1:2:3", "--grid")], tmp_path / "c", seeds=2,
                   keep="summary")  # fmt: skip
    html = (result.directory / "summary.html").read_text(encoding="utf-8")
    assert 'id="fig-summary_curves"' in html
    assert (result.directory / "summary_curves.png").stat().st_size > 10_000


# --------------------------------------------------------------------------- sweep files


SWEEP_FILE = """\
base: line-forward
set: {integration.duration: 3.0}
axes:
  - {key: law.kf, grid: [0.1, 2, 3]}
  - {key: comms.order, values: [synchronous, sequential]}
  - {key: law.kg, log_uniform: [0.5, 2]}
samples: 2
sampling: latin
seeds: 2
keep: every=4
"""


def test_a_sweep_file_is_the_same_sweep_as_the_options_and_its_resolved_file_resumes(tmp_path):
    spec = tmp_path / "sweep.yaml"
    spec.write_text(SWEEP_FILE, encoding="utf-8")
    runner = CliRunner()
    by_file = runner.invoke(app, ["sweep", str(spec), "--out", str(tmp_path / "a")])
    assert by_file.exit_code == 0, by_file.output
    assert "24 runs" in by_file.output  # 3 × 2 × 2 samples × 2 seeds
    by_options = runner.invoke(app, [
        "sweep", "line-forward", "--set", "integration.duration=3", "--grid", "law.kf=0.1:2:3",
        "--grid", "comms.order=synchronous,sequential", "--random", "law.kg=log:0.5:2",
        "--samples", "2", "--sampling", "latin", "--seeds", "2", "--keep", "every=4",
        "--out", str(tmp_path / "b"),
    ])  # fmt: skip
    assert by_options.exit_code == 0, by_options.output
    assert _same(_rows(read_table(tmp_path / "a")), _rows(read_table(tmp_path / "b")))
    assert read_trajectories(tmp_path / "a").equals(read_trajectories(tmp_path / "b"))
    # DIR/sweep.yaml is a sweep file, keep included: run again from it, every shard is reused
    resolved = yaml.safe_load((tmp_path / "a" / "sweep.yaml").read_text(encoding="utf-8"))
    assert resolved["keep"] == "every=4"
    again = runner.invoke(app, ["sweep", str(tmp_path / "a" / "sweep.yaml"),
                                "--out", str(tmp_path / "a")])  # fmt: skip
    assert again.exit_code == 0, again.output
    assert "(0 shards run," in again.output


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (("grid: [0.1, 2, 3]", "grid: [0.1, 2]"), "axes[1].grid"),
        (("log_uniform: [0.5, 2]", "log_uniform: [0, 2]"), "axes[3].log_uniform"),
        (("values: [synchronous, sequential]", "vals: [1]"), "axes[2]"),
        (("seeds: 2", "seeds: two"), "seeds"),
        (("sampling: latin", "sampling: latin\nsample: 3"), "sample"),
        (("key: law.kf", "key: law.kff"), "law.kff"),
        (("keep: every=4", "keep: every=x"), "keep: got 'every=x', expected none, summary or"),
        (("keep: every=4", "keep: 3"), "keep: got 3, expected none, summary or every=K"),
    ],
)
def test_a_bad_sweep_file_is_one_line_exit_2(tmp_path, change, field):
    spec = tmp_path / "sweep.yaml"
    spec.write_text(SWEEP_FILE.replace(*change), encoding="utf-8")
    out = tmp_path / "s"
    res = CliRunner().invoke(app, ["sweep", str(spec), "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and field in lines[0], res.output
    assert not out.exists()


# --------------------------------------------------------------------------- --keep


def test_keep_values():
    assert parse_keep("none") == Keep() and parse_keep(" summary ") == Keep(summary=True)
    assert parse_keep("every=7") == Keep(summary=True, every=7)  # the summary kept too
    assert [parse_keep(v).text for v in ("none", "summary", "every=1")] == [
        "none", "summary", "every=1"]  # fmt: skip
    for bad in ("every=0", "every=-2", "every=", "every", "every=2.5", "all", "", 3, None):
        with pytest.raises(ConfigError, match=r"^keep: got .*, expected none, summary or every"):
            parse_keep(bad, "keep")


def _door() -> tuple:
    base = get_scenario("door-crossing").with_overrides({"integration.duration": 2.0})
    return base, [parse_axis("law.kg=1,2", "--grid")]


@pytest.mark.parametrize("case", ["line", "door"])
def test_kept_trajectories_are_each_runs_trajectory_parquet_one_logged_row_in_k(tmp_path, case):
    """Each run's kept rows are its own trajectory.parquet (the file `run` writes) at logged
    rows 0, K, 2K, …, under its index in the runs table; a run in a world keeps its
    clearance column."""
    base, axes = (BASE, GRID[:1]) if case == "line" else _door()
    result = sweep(base, axes, tmp_path / "s", seeds=2, shard_size=5, predict="none",
                   keep="every=3")  # fmt: skip
    kept = result.trajectories()
    world = ["clearance"] if case == "door" else []
    assert kept.column_names == ["run", *TRAJECTORY_COLUMNS, *world]
    runs = plan_runs(base, axes, seeds=2)
    assert sorted(set(kept.column("run").to_pylist())) == [r["run"] for r in _rows(result.table())]
    # one part per shard, named as the shard's runs part
    folder = tmp_path / "s" / "trajectories" / "every=3"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        p.name for p in (tmp_path / "s" / "runs").iterdir())  # fmt: skip
    for probe in (runs[1], runs[-1]):
        single = simulate(run_scenario(base, probe))
        single.save(tmp_path / f"one-{probe.index}")
        whole = pq.read_table(tmp_path / f"one-{probe.index}" / "trajectory.parquet")
        times = pa.array(np.unique(whole.column("t").to_numpy())[::3])
        expected = whole.filter(pc.is_in(whole.column("t"), value_set=times))
        mine = kept.filter(pc.equal(kept.column("run"), probe.index)).drop_columns(["run"])
        assert mine.num_rows == len(times) * single.n_robots
        assert mine.to_pydict() == expected.to_pydict()


def test_keep_is_not_in_the_shards_hash_a_rerun_writes_only_what_it_lacks(tmp_path):
    """The rows do not depend on what is kept, so the runs parts keep their names: a rerun
    with another keep simulates the shards again for their trajectories alone (runs parts
    untouched), each rate in its own partition; none writes no summary.html."""
    out = tmp_path / "s"
    first = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="none")
    assert first.shards_run == 3
    assert not (out / "summary.html").exists() and not (out / "trajectories").exists()
    parts = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("part-*.parquet")}
    table = _rows(read_table(out))

    def untouched() -> bool:
        now = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("part-*.parquet")}
        return now == parts and _same(_rows(read_table(out)), table)

    kept = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="every=2")
    assert (kept.shards_run, kept.shards_reused) == (3, 0) and untouched()
    assert (out / "summary.html").exists()
    pieces = sorted((out / "trajectories" / "every=2").glob("part-*.parquet"))
    assert [p.name for p in pieces] == sorted(p.name for p in parts)
    again = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="every=2")
    assert (again.shards_run, again.shards_reused) == (0, 3)
    pieces[0].unlink()  # a lost trajectories part: its shard alone is run again
    healed = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="every=2")
    assert (healed.shards_run, healed.shards_reused) == (1, 2) and untouched()
    other = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="every=4")
    assert (other.shards_run, other.shards_reused) == (3, 0) and untouched()
    assert kept_rates(out) == [2, 4]
    with pytest.raises(ConfigError, match=r"^every: got None, expected one of 2, 4"):
        read_trajectories(out)
    every2, every4 = read_trajectories(out, 2), read_trajectories(out, 4)
    assert every2.equals(kept.trajectories())
    t2 = np.unique(every2.column("t").to_numpy())
    assert np.array_equal(np.unique(every4.column("t").to_numpy()), t2[::2])
    back = sweep(BASE, GRID, out, seeds=2, shard_size=5, keep="none")
    assert (back.shards_run, back.shards_reused) == (0, 3) and kept_rates(out) == [2, 4]


# --------------------------------------------------------------------------- one shard runner


def test_the_shard_runner_keeps_the_order_reports_progress_and_changes_no_number():
    scenarios = [BASE.with_overrides({"integration.duration": d, "law.kg": 0.5 + 0.25 * k})
                 for k, d in enumerate([1.0, 2.0] * 5)]  # fmt: skip
    calls: list[tuple[int, int]] = []
    sharded = simulate_in_shards(scenarios, size=3, progress=lambda d, t: calls.append((d, t)))
    assert list(sharded) == list(simulate_batch(scenarios))  # two time grids, four shards
    assert calls[0] == (0, 10) and calls[-1] == (10, 10) and len(calls) > 4
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    finals = simulate_in_shards(scenarios, lambda r: r.t[-1], size=4)
    assert finals == [1.0, 2.0] * 5


def test_compare_runs_its_grid_as_the_sweep_does(tmp_path):
    """compare plans with the sweep's axes (`a:b:n` too) and simulates with its shard runner:
    its rows are the sweep table's, and --set (fixed) reaches every run, its seed too."""
    from formationlab.compare import compare, parse_vary

    grid = parse_vary(["law.kf=0.1:2:3", "comms.latency_own=0,0.2"])
    assert [a.values for a in grid] == [a.values for a in GRID]
    cmp = compare(BASE, grid)
    table = _rows(sweep(BASE, GRID, tmp_path / "s", predict="none").table())
    keys = [a.key for a in GRID]
    assert cmp.overrides == [{k: row[k] for k in keys} for row in table]
    mine = cmp.rows()
    assert _same(mine, [{k: row[k] for k in mine[0]} for row in table])
    assert [r.seed for r in plan_runs(BASE, GRID[:1], seeds=2, fixed={"seed": 5})] == [5, 6] * 3
    with pytest.raises(ConfigError, match=r"--vary: got \['law.kf', 'law.kf'\]"):
        parse_vary(["law.kf=1,2", "law.kf=3"])


def test_reproduce_runs_each_case_as_it_runs_alone():
    """reproduce's cases go through the shard runner, grouped by kernel call: each run's
    metrics and late measures are those of its case simulated on its own, in case order."""
    from formationlab.reproduce import CONDITIONS, _cases, late_measures, reproduce

    conditions = {"ideal": CONDITIONS["ideal"]}
    rep = reproduce(conditions=conditions, seeds=2, forms=("ours",), duration_scale=0.2)
    cases = dict(_cases(conditions, ("ours",), 2, 0.2))
    assert [r.key for r in rep.runs] == list(cases)
    late = [r for r in rep.runs if r.late["late_max_error_m"] is not None]
    assert late, "no run long enough for the late measures"
    for run in (rep.runs[0], late[0], late[-1], rep.runs[-1]):
        alone = simulate(cases[run.key])
        assert _same([run.team], [alone.metrics()["team"]])
        assert run.late == late_measures(alone)
