"""Behaviour of formationlab.result: views, metrics, files and batches."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from formationlab import result as R
from formationlab.errors import ConfigError, UnknownNameError
from formationlab.metrics import LOG_COLUMNS

EXPECTED_COLUMNS = [
    "t", "robot", "x", "y", "theta", "v", "omega", "F", "tau", "nu_x", "nu_y", "hx", "hy",
    "hvx", "hvy", "hx_d", "hy_d", "hvx_d", "hvy_d", "hax_d", "hay_d",
]  # fmt: skip
FILES = {"trajectory.parquet", "metrics.json", "scenario.yaml", "world.json"}


def make_result(
    rows: int = 21,
    n: int = 4,
    seed: int = 0,
    world: bool = True,
    diverged: bool = False,
    clearance: bool = False,
) -> R.SimulationResult:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 0.01 * (rows - 1), rows)
    log = rng.normal(size=(rows, n, len(LOG_COLUMNS)))
    log[:, :, 0] += 5.0 * np.arange(n)
    frame = rng.normal(size=(rows, 9))
    if diverged:
        log[-3:, 1, :] = np.nan
        log[-2:, 0, 5] = np.inf
        log[-1, 2, 6] = -np.inf
    scenario = {
        "robots": [{"m": 10.0, "J": 1.0, "L": 0.5, "radius": 0.3} for _ in range(n)],
        "law": {"name": "coupled", "feedforward": True, "kg": 1.0, "dg": [[2.0, 0.0], [0, 2.0]]},
        "topology": "ring",
        "integration": {"dt": 0.001, "control_period": 0.01, "duration": 0.2, "log_every": 1},
        "seed": seed,
        "zeta": "kept in insertion order",
        "alpha": None,
    }
    world_data = (
        {"type": "FeatureCollection", "features": [], "radius": 0.3, "plan": [{"fired": 0.1}]}
        if world
        else None
    )
    return R.SimulationResult(
        t=t,
        log=log,
        frame=frame,
        radius=rng.uniform(0.2, 0.4, n),
        edges=np.array([[i, (i + 1) % n] for i in range(n)]),
        diverged=diverged,
        diverged_at=float(t[-1]) if diverged else None,
        switch_times=[0.05, None],
        scenario=scenario,
        world=world_data,
        clearance=rng.normal(size=(rows, n)) if clearance else None,
    )


def strict_json(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")

    return json.loads(text, parse_constant=refuse)


# --------------------------------------------------------------------------- object


def test_properties_and_column_views():
    r = make_result(rows=7, n=3)
    assert (r.n_robots, r.n_rows) == (3, 7)
    assert r.duration == pytest.approx(0.06)
    theta = r.column("theta")
    assert theta.shape == (7, 3)
    assert np.shares_memory(theta, r.log)
    np.testing.assert_array_equal(theta, r.log[:, :, 2])
    np.testing.assert_array_equal(r.column("hay_d"), r.log[:, :, 18])
    assert tuple(EXPECTED_COLUMNS[2:]) == R.LOG_COLUMNS
    assert tuple(EXPECTED_COLUMNS) == R.TRAJECTORY_COLUMNS


def test_unknown_column_suggests_a_name():
    r = make_result()
    with pytest.raises(UnknownNameError, match=r"column: got 'theat', expected one of .*"
                       r"did you mean 'theta'"):  # fmt: skip
        r.column("theat")


def test_constructor_validates_shapes():
    good = make_result()
    fields = {
        "t": good.t,
        "log": good.log,
        "frame": good.frame,
        "radius": good.radius,
        "edges": good.edges,
        "diverged": False,
        "diverged_at": None,
        "switch_times": [],
        "scenario": {},
    }
    bad = {
        "t": good.t[:-1],
        "log": good.log[:, :, :5],
        "frame": good.frame[:, :4],
        "radius": good.radius[:2],
        "edges": np.array([[0, 9]]),
        "scenario": [1, 2],
    }
    for key, value in bad.items():
        with pytest.raises(ConfigError, match=key):
            R.SimulationResult(**{**fields, key: value})
    with pytest.raises(ConfigError, match="clearance"):
        R.SimulationResult(**fields, clearance=np.zeros((2, 2)))
    empty = R.SimulationResult(**{**fields, "edges": []})
    assert empty.edges.shape == (0, 2) and empty.edges.dtype == np.int64


def test_metrics_have_team_and_robots():
    r = make_result(clearance=True)
    m = r.metrics()
    assert set(m) == {"team", "robots"}
    assert m["team"]["n_robots"] == 4
    assert [row["robot"] for row in m["robots"]] == [1, 2, 3, 4]
    assert m["team"]["min_clearance_m"] == pytest.approx(r.clearance.min())
    assert r.metrics(band=10.0)["team"]["settling_time_s"] is not None


def test_equality_is_exact_and_nan_aware():
    a, b = make_result(), make_result()
    assert a == b
    b.log[0, 0, 0] = np.nextafter(b.log[0, 0, 0], np.inf)
    assert a != b
    c = make_result()
    c.scenario["seed"] = 99
    assert a != c
    # NaN equals NaN whatever its sign or payload; the sign of a zero counts
    d, e = make_result(clearance=True), make_result(clearance=True)
    d.frame[1, 1] = np.nan
    e.frame[1, 1] = -np.nan
    d.clearance[2, 0] = e.clearance[2, 0] = np.nan
    d.scenario["alpha"] = e.scenario["alpha"] = float("nan")
    assert d == e
    e.frame[0, 0] = -0.0
    d.frame[0, 0] = 0.0
    assert d != e
    f = make_result(clearance=True)
    f.clearance = None
    assert f != make_result(clearance=True)


# --------------------------------------------------------------------------- files


def test_save_load_round_trip(tmp_path):
    r = make_result(diverged=True)
    out = r.save(tmp_path / "run")
    assert out == (tmp_path / "run").resolve()
    assert {p.name for p in out.iterdir()} == FILES
    back = R.SimulationResult.load(out)
    assert back == r
    for name in ("t", "log", "frame", "radius"):
        assert getattr(back, name).tobytes() == getattr(r, name).tobytes()
    assert back.edges.dtype == np.int64
    np.testing.assert_array_equal(back.edges, r.edges)
    assert back.switch_times == [0.05, None]
    assert back.diverged is True and back.diverged_at == r.diverged_at
    assert list(back.scenario) == list(r.scenario)  # key order kept
    assert back.world == r.world
    assert back.metrics()["team"]["diverged"] is True


def test_round_trip_keeps_non_finite_metadata(tmp_path):
    r = make_result()
    r.frame[2, 3] = np.inf
    r.frame[4, 0] = -np.inf
    r.frame[5, 1] = np.nan
    r.frame[6, 2] = -0.0
    back = R.SimulationResult.load(r.save(tmp_path))
    assert back == r
    assert math.copysign(1.0, back.frame[6, 2]) == -1.0


def test_saving_twice_is_byte_identical(tmp_path):
    r = make_result(diverged=True)
    first = (r.save(tmp_path / "a") / "trajectory.parquet").read_bytes()
    second = (make_result(diverged=True).save(tmp_path / "b") / "trajectory.parquet").read_bytes()
    again = (r.save(tmp_path / "a") / "trajectory.parquet").read_bytes()
    assert first == second == again
    assert (tmp_path / "a" / "metrics.json").read_bytes() == (
        tmp_path / "b" / "metrics.json"
    ).read_bytes()


def test_parquet_layout(tmp_path):
    rows, n = 6, 3
    r = make_result(rows=rows, n=n)
    table = pq.read_table(r.save(tmp_path) / "trajectory.parquet")
    assert table.column_names == EXPECTED_COLUMNS
    assert table.schema.field("robot").type == pa.int32()
    assert all(table.schema.field(c).type == pa.float64() for c in EXPECTED_COLUMNS if c != "robot")
    assert table.num_rows == rows * n
    robot = table.column("robot").to_numpy()
    t = table.column("t").to_numpy()
    np.testing.assert_array_equal(robot, np.tile([1, 2, 3], rows))
    np.testing.assert_array_equal(t, np.repeat(r.t, n))
    k = 4 * n + 2  # row 4, robot 3
    assert (t[k], robot[k]) == (r.t[4], 3)
    for c, name in enumerate(LOG_COLUMNS):
        assert table.column(name).to_numpy()[k] == r.log[4, 2, c]
    meta = json.loads(table.schema.metadata[R.METADATA_KEY.encode()])
    assert meta["n_robots"] == n and meta["n_rows"] == rows
    assert meta["edges"][0] == [1, 2]  # robots are 1-based in files
    assert meta["switch_times"] == [0.05, None]
    assert (
        pq.ParquetFile(tmp_path / "trajectory.parquet")
        .metadata.row_group(0)
        .column(2)
        .compression.lower()
        == "zstd"
    )


def test_many_row_groups_round_trip(tmp_path, monkeypatch):
    monkeypatch.setattr(R, "_ROW_GROUP", 10)
    r = make_result(rows=13, n=4)
    path = r.save(tmp_path) / "trajectory.parquet"
    assert pq.ParquetFile(path).metadata.num_row_groups == 7  # 2 rows x 4 robots per group
    assert R.SimulationResult.load(tmp_path) == r


def test_metrics_json_is_strict_sorted_and_ends_with_newline(tmp_path):
    r = make_result(diverged=True)
    text = (r.save(tmp_path) / "metrics.json").read_text()
    assert text.endswith("}\n")
    assert "NaN" not in text and "Infinity" not in text
    data = strict_json(text)
    assert list(data) == ["robots", "team"]
    assert list(data["team"]) == sorted(data["team"])
    assert list(data["robots"][0]) == sorted(data["robots"][0])
    assert data["team"]["diverged"] is True
    assert data["team"]["final_error_m"] is None  # NaN became null
    assert data["team"]["peak_force_N"] is None  # inf became null
    expected = r.metrics()
    assert data["team"]["max_error_m"] == expected["team"]["max_error_m"]
    assert text == json.dumps(data, indent=2, sort_keys=True) + "\n"


def test_scenario_yaml_and_world_json(tmp_path):
    r = make_result()
    out = r.save(tmp_path)
    text = (out / "scenario.yaml").read_text()
    assert text == yaml.safe_dump(r.scenario, sort_keys=False)
    assert text.index("zeta") < text.index("alpha")
    assert strict_json((out / "world.json").read_text()) == r.world
    assert (out / "world.json").read_text().endswith("\n")


def test_no_world_writes_no_world_json_and_removes_a_stale_one(tmp_path):
    make_result(world=True).save(tmp_path)
    r = make_result(world=False)
    r.save(tmp_path)
    assert not (tmp_path / "world.json").exists()
    back = R.SimulationResult.load(tmp_path)
    assert back.world is None and back == r


def test_save_creates_nested_directories(tmp_path):
    out = make_result().save(tmp_path / "a" / "b" / "c")
    assert (out / "trajectory.parquet").is_file()


def test_failed_save_leaves_nothing_behind(tmp_path, monkeypatch):
    def broken(metrics, path):
        path.write_text("{half")
        raise OSError("disk full")

    monkeypatch.setattr(R, "_write_metrics", broken)
    with pytest.raises(OSError, match="disk full"):
        make_result().save(tmp_path / "run")
    assert not (tmp_path / "run").exists()
    assert list(tmp_path.iterdir()) == []  # no staging directory left either


def test_failed_save_keeps_the_previous_files(tmp_path, monkeypatch):
    old = make_result(seed=1)
    old.save(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(metrics, path):
        raise RuntimeError("boom")

    monkeypatch.setattr(R, "_write_metrics", broken)
    with pytest.raises(RuntimeError):
        make_result(seed=2).save(tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert not [p for p in tmp_path.parent.iterdir() if p.name.endswith(".tmp")]


def test_save_into_a_file_path_is_refused(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(ConfigError, match="directory"):
        make_result().save(target)


def test_load_missing_directory(tmp_path):
    with pytest.raises(ConfigError, match=r"trajectory\.parquet"):
        R.SimulationResult.load(tmp_path / "nothing")


def test_clearance_is_stored_as_a_last_column_and_restored(tmp_path):
    r = make_result(clearance=True)
    out = r.save(tmp_path)
    saved = strict_json((out / "metrics.json").read_text())
    assert saved["team"]["min_clearance_m"] == pytest.approx(r.clearance.min())
    table = pq.read_table(out / "trajectory.parquet")
    assert table.column_names == [*EXPECTED_COLUMNS, "clearance"]
    assert table.schema.field("clearance").type == pa.float64()
    np.testing.assert_array_equal(table.column("clearance").to_numpy(), r.clearance.reshape(-1))
    back = R.SimulationResult.load(out)
    assert back.clearance.tobytes() == r.clearance.tobytes()
    assert back == r
    assert back.metrics() == r.metrics()


def test_world_is_kept_as_its_json_form():
    r = make_result()
    r2 = R.SimulationResult(
        r.t, r.log, r.frame, r.radius, r.edges, False, None, [], {},
        world={"bbox": (0.0, np.float64(1.5)), "n": np.int64(2), "far": math.inf},
    )  # fmt: skip
    assert r2.world == {"bbox": [0.0, 1.5], "n": 2, "far": None}
    assert type(r2.world["n"]) is int


@settings(max_examples=25, deadline=None)
@given(
    rows=st.integers(1, 12),
    n=st.integers(1, 6),
    seed=st.integers(0, 2**16),
    specials=st.lists(st.sampled_from([np.nan, np.inf, -np.inf, -0.0, 1e308, 5e-324]), max_size=5),
)
def test_round_trip_property(rows, n, seed, specials):
    r = make_result(rows=rows, n=n, seed=seed, world=seed % 2 == 0, clearance=seed % 3 == 0)
    rng = np.random.default_rng(seed)
    for value in specials:
        r.log[tuple(rng.integers(0, s) for s in r.log.shape)] = value
    with tempfile.TemporaryDirectory() as tmp:
        first = r.save(Path(tmp) / "x")
        blob = (first / "trajectory.parquet").read_bytes()
        back = R.SimulationResult.load(first)
        assert back == r
        assert (back.save(Path(tmp) / "y") / "trajectory.parquet").read_bytes() == blob
        strict_json((first / "metrics.json").read_text())


# --------------------------------------------------------------------------- batches


def test_batch_result():
    results = [make_result(seed=0), make_result(seed=1, diverged=True), make_result(seed=2)]
    batch = R.BatchResult(results)
    assert len(batch) == 3
    assert batch[1] is results[1] and batch[-1] is results[2]
    assert list(batch) == results
    assert isinstance(batch[:2], R.BatchResult) and len(batch[:2]) == 2
    assert batch.any_diverged and not batch[::2].any_diverged
    table = batch.metrics_table()
    assert [row["index"] for row in table] == [0, 1, 2]
    assert next(iter(table[0])) == "index"
    assert [row["diverged"] for row in table] == [False, True, False]
    assert table[2]["final_error_m"] == results[2].metrics()["team"]["final_error_m"]
    with pytest.raises(ConfigError):
        R.BatchResult([results[0], "not a result"])


def test_batch_any_diverged_sees_non_finite_data_without_the_flag():
    r = make_result()
    r.log[3, 0, 0] = np.nan
    assert R.BatchResult([r]).any_diverged
