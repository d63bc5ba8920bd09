"""Sweeps and Monte Carlo: many runs of one scenario, in shards, to a Parquet dataset.

A sweep is a base scenario, axes (grid or list values; uniform, log-uniform random values
drawn plainly, by Latin hypercube or by Sobol), a number of seeds, and an output folder:

    formationlab sweep line-forward --grid law.kf=0.1:2:5 --grid comms.latency_own=0,0.1 \\
        --seeds 3 --out kf-latency

Every combination of the grid axes is run with every random sample and every seed. The runs
are grouped into shards of teams that share a kernel call (same law, robot count and time
grid) and run as one batch; each shard is written as ``DIR/runs/part-<hash>.parquet`` (one
row per run: its index, every varied value, the seed, every DESIGN §6 team metric, and the
predictor's verdict — on request its critical values too — for its setting), named by the
hash of what it runs — so rerunning the same sweep skips the shards already written, and a
killed sweep loses at most the shard in flight. ``DIR/sweep.yaml`` is the resolved sweep,
``DIR/summary.html`` its pictures (:mod:`formationlab.viz.sweep_summary`). The table does
not depend on the shard size: each run is the same whoever it is batched with.

Examples
--------
>>> parse_axis("law.kf=0.1:0.3:3", "--grid").values
(0.1, 0.2, 0.3)
>>> parse_axis("comms.order=synchronous,sequential", "--grid").values
('synchronous', 'sequential')
>>> parse_axis("law.kg=log:0.1:10", "--random").kind
'log_uniform'
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formationlab.errors import ConfigError
from formationlab.scenario import Scenario
from formationlab.yamlio import YAMLSyntaxError, key_path, load_text

__all__ = [
    "PREDICTIONS",
    "SAMPLINGS",
    "Axis",
    "Run",
    "SweepResult",
    "is_sweep_file",
    "parse_axis",
    "plan_runs",
    "read_sweep_file",
    "read_table",
    "sweep",
]

#: How the random axes are sampled.
SAMPLINGS = ("random", "latin", "sobol")
#: What the predictor adds to each row: nothing; its verdict and growth rate (a few
#: milliseconds per setting); or also its T* and τ* (a search: up to seconds per setting
#: with long latencies, where short periods make the lifted model large).
PREDICTIONS = ("none", "verdict", "bounds")
#: Runs per shard, at most (a shard is one kernel call and one Parquet file).
SHARD_SIZE = 256
#: Bump when a row's meaning changes: finished shards of an older layout are not reused.
LAYOUT = 2

#: ``progress(done, total)``: runs finished so far out of all of them.
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Axis:
    """One varied field: listed ``values``, or a ``uniform``/``log_uniform`` range."""

    key: str
    kind: str  # "values" | "uniform" | "log_uniform"
    values: tuple[Any, ...] = ()
    low: float = 0.0
    high: float = 0.0

    @property
    def random(self) -> bool:
        return self.kind != "values"

    def draw(self, unit: np.ndarray) -> np.ndarray:
        """Values for points of [0, 1)."""
        if self.kind == "uniform":
            return self.low + (self.high - self.low) * unit
        return np.exp(math.log(self.low) + (math.log(self.high) - math.log(self.low)) * unit)

    def as_dict(self) -> dict[str, Any]:
        if self.kind == "values":
            return {"key": self.key, "values": list(self.values)}
        return {"key": self.key, self.kind: [self.low, self.high]}


def _number(text: str, field_name: str, item: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(
            field_name, item, "numbers: key=a:b:n, key=lo:hi or key=log:lo:hi"
        ) from None
    if not math.isfinite(value):
        raise ConfigError(field_name, item, "finite numbers")
    return value


def parse_axis(item: str, option: str) -> Axis:
    """``key=a:b:n`` (n values from a to b), ``key=v1,v2,…`` (YAML values) for ``--grid``;
    ``key=lo:hi`` (uniform) or ``key=log:lo:hi`` (log-uniform) for ``--random``."""
    key, sep, text = item.partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key or not text:
        form = "key=a:b:n or key=v1,v2,…" if option == "--grid" else "key=lo:hi or key=log:lo:hi"
        raise ConfigError(option, item, form)
    key = key_path(key, field=option)
    where = f"{option} {key}"
    if option == "--random":
        parts = text.split(":")
        log = parts[0] == "log"
        parts = parts[1:] if log else parts
        if len(parts) != 2:
            raise ConfigError(where, text, "lo:hi or log:lo:hi")
        low, high = (_number(p, where, text) for p in parts)
        if not low < high or (log and low <= 0):
            raise ConfigError(where, text, "lo < hi" + (", both > 0" if log else ""))
        return Axis(key, "log_uniform" if log else "uniform", low=low, high=high)
    if ":" in text and "," not in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ConfigError(where, text, "a:b:n")
        a, b = _number(parts[0], where, text), _number(parts[1], where, text)
        try:
            n = int(parts[2])
        except ValueError:
            raise ConfigError(where, text, "a:b:n with n a whole number ≥ 2") from None
        if n < 2:
            raise ConfigError(where, text, "a:b:n with n ≥ 2")
        return Axis(key, "values", tuple(float(v) for v in np.linspace(a, b, n)))
    values = []
    for part in text.split(","):
        try:
            values.append(load_text(part, source=where))
        except YAMLSyntaxError:
            raise ConfigError(where, part, "a YAML value") from None
    return Axis(key, "values", _one_type(values))


def _one_type(values: Sequence[Any]) -> tuple[Any, ...]:
    """The values, with ints made floats when floats are among them (one column type: 0 and
    0.2 are both floats)."""
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    if numbers and any(isinstance(v, float) for v in values):
        return tuple(float(v) for v in values)
    return tuple(values)


#: The keys of a sweep file (``formationlab sweep sweep.yaml``); ``runs`` is what a resolved
#: file records and is not read back.
FILE_KEYS = ("base", "set", "axes", "seeds", "samples", "sampling", "predict", "shard_size", "runs")
_AXIS_KINDS = ("values", "grid", "uniform", "log_uniform")


@dataclass(frozen=True)
class SweepFile:
    """A sweep file, read: its base scenario (``set`` applied), axes and settings."""

    base: Scenario
    axes: tuple[Axis, ...]
    settings: dict[str, Any]  # seeds, samples, sampling, predict, shard_size — as given


def is_sweep_file(data: Any) -> bool:
    """Plain data that is a sweep file (a mapping with ``base`` and ``axes``), not a scenario."""
    return isinstance(data, dict) and "axes" in data and "base" in data


def read_sweep_file(data: dict[str, Any], source: str = "sweep file") -> SweepFile:
    """The sweep a file describes::

        base: line-forward            # a built-in name, a scenario file, or a scenario mapping
        set: {integration.duration: 60}
        axes:
          - {key: law.kf, grid: [0.1, 3, 10]}          # from, to, count
          - {key: comms.order, values: [synchronous, sequential]}
          - {key: law.kg, log_uniform: [0.3, 3]}       # or uniform: [lo, hi]
        samples: 16
        sampling: latin
        seeds: 3

    (``DIR/sweep.yaml`` of a sweep is such a file: rerun it to resume or repeat the sweep.)
    Errors name the field (``axes[2].grid``) as the scenario's do.
    """
    from formationlab.errors import UnknownNameError
    from formationlab.simulation import to_scenario

    unknown = [k for k in data if k not in FILE_KEYS]
    if unknown:
        raise UnknownNameError(f"{source}: {unknown[0]}", unknown[0], list(FILE_KEYS[:-1]))
    base_spec = data["base"]
    if not isinstance(base_spec, str | dict):
        raise ConfigError("base", base_spec, "a scenario name, a scenario file or a mapping")
    base = to_scenario(base_spec)
    sets = data.get("set") or {}
    if not isinstance(sets, dict):
        raise ConfigError("set", sets, "a mapping of field paths to values")
    if sets:
        base = base.with_overrides(sets)
    axes_data = data["axes"]
    if not isinstance(axes_data, list) or not axes_data:
        raise ConfigError("axes", axes_data, "a list of axes, each {key: …, grid|values|uniform|"
                          "log_uniform: …}")  # fmt: skip
    axes = tuple(_file_axis(a, f"axes[{k + 1}]") for k, a in enumerate(axes_data))
    settings = {k: data[k] for k in ("seeds", "samples", "sampling", "predict", "shard_size")
                if k in data}  # fmt: skip
    for key in ("seeds", "samples", "shard_size"):
        value = settings.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ConfigError(key, value, "a whole number")
    return SweepFile(base, axes, settings)


def _file_axis(item: Any, where: str) -> Axis:
    if not isinstance(item, dict) or not isinstance(item.get("key"), str):
        raise ConfigError(where, item, "{key: field.path, grid|values|uniform|log_uniform: …}")
    kinds = [k for k in item if k != "key"]
    if len(kinds) != 1 or kinds[0] not in _AXIS_KINDS:
        raise ConfigError(where, item, "a key and one of grid, values, uniform, log_uniform")
    kind, spec = kinds[0], item[kinds[0]]
    key = key_path(item["key"], field=f"{where}.key")
    field_name = f"{where}.{kind}"
    if kind == "values":
        if not isinstance(spec, list) or not spec:
            raise ConfigError(field_name, spec, "a non-empty list of values")
        return Axis(key, "values", _one_type(spec))
    numbers = isinstance(spec, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in spec
    )
    if kind == "grid":
        if not numbers or len(spec) != 3:
            raise ConfigError(field_name, spec, "[from, to, count]")
        return _parsed(f"{key}={spec[0]}:{spec[1]}:{spec[2]}", "--grid", field_name)
    if not numbers or len(spec) != 2:
        raise ConfigError(field_name, spec, "[lo, hi]")
    prefix = "log:" if kind == "log_uniform" else ""
    return _parsed(f"{key}={prefix}{spec[0]}:{spec[1]}", "--random", field_name)


def _parsed(text: str, option: str, field_name: str) -> Axis:
    """:func:`parse_axis`, its errors naming the file's field."""
    try:
        return parse_axis(text, option)
    except ConfigError as exc:
        raise ConfigError(field_name, exc.value, exc.expected) from None


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its index in the table, its varied values and its seed."""

    index: int
    values: dict[str, Any]
    seed: int


def plan_runs(
    base: Scenario,
    axes: Sequence[Axis],
    seeds: int = 1,
    samples: int = 0,
    sampling: str = "random",
) -> list[Run]:
    """Every grid combination × every random sample × every seed (the seed fastest), checked
    against the scenario before anything runs (a bad key or value: one ConfigError).

    The random axes take ``samples`` points, drawn from the base scenario's seed (plain
    uniform, a Latin hypercube or a scrambled Sobol sequence); seeds are ``base.seed``,
    ``base.seed + 1``, …
    """
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ConfigError("axes", keys, "each key varied once")
    if seeds < 1:
        raise ConfigError("--seeds", seeds, "at least 1")
    if sampling not in SAMPLINGS:
        from formationlab.errors import UnknownNameError

        raise UnknownNameError("--sampling", sampling, list(SAMPLINGS))
    grid = [a for a in axes if not a.random]
    rand = [a for a in axes if a.random]
    if rand and samples < 1:
        raise ConfigError("--samples", samples, "at least 1 for random axes")
    points = _unit_points(len(rand), samples, sampling, base.seed) if rand else np.zeros((1, 0))
    random_values = [
        {a.key: float(v) for a, v in zip(rand, (a.draw(p[k]) for k, a in enumerate(rand)),
                                          strict=True)}
        for p in points
    ]  # fmt: skip
    runs = []
    for combo in itertools.product(*(a.values for a in grid)):
        fixed = dict(zip((a.key for a in grid), combo, strict=True))
        for drawn in random_values:
            for s in range(seeds):
                runs.append(Run(len(runs), {**fixed, **drawn}, int(base.seed) + s))
    checked: set[str] = set()
    for run in runs:  # every distinct setting once: the run is refused before any runs
        text = json.dumps(run.values, sort_keys=True, default=str)
        if text not in checked:
            checked.add(text)
            base.with_overrides(run.values)
    return runs


def _unit_points(dims: int, samples: int, sampling: str, seed: int) -> np.ndarray:
    if sampling == "random":
        return np.random.default_rng(seed).random((samples, dims))
    from scipy.stats import qmc

    engine = (
        qmc.LatinHypercube(d=dims, seed=np.random.default_rng(seed))
        if sampling == "latin"
        else qmc.Sobol(d=dims, scramble=True, seed=np.random.default_rng(seed))
    )
    return engine.random(samples)


def _scenario(base: Scenario, run: Run) -> Scenario:
    return base.with_overrides({**run.values, "seed": run.seed})


@dataclass
class _Shard:
    runs: list[Run]
    key: str = ""


def _shards(base: Scenario, runs: Sequence[Run], size: int, predict: str) -> list[_Shard]:
    """Runs grouped by what lets them share a kernel call, in chunks of ``size``, each named
    by the hash of the base scenario, its runs and the row layout."""
    groups: dict[tuple, list[Run]] = {}
    keys: dict[str, tuple] = {}  # per setting: the seed does not change the kernel call
    for run in runs:
        setting = json.dumps(run.values, sort_keys=True, default=str)
        if setting not in keys:
            keys[setting] = base.with_overrides(run.values).compile().batch_key()
        groups.setdefault(keys[setting], []).append(run)
    base_text = json.dumps(base.resolved(), sort_keys=True, default=str)
    out = []
    for members in groups.values():
        for start in range(0, len(members), size):
            chunk = members[start : start + size]
            content = json.dumps(
                [LAYOUT, predict, base_text, [(r.index, r.values, r.seed) for r in chunk]],
                sort_keys=True, default=str,
            )  # fmt: skip
            out.append(_Shard(chunk, hashlib.sha256(content.encode()).hexdigest()[:20]))
    return out


def _prediction_columns(scenario: Scenario, what: str) -> dict[str, Any]:
    """The predictor's verdict (and with ``what = "bounds"`` its critical values) for a run's
    setting (its seed aside)."""
    from formationlab.analysis import critical_values, predict

    columns: dict[str, Any] = {"predicted_verdict": None, "predicted_rate_per_s": None}
    if what == "bounds":
        columns.update(predicted_T_star_s=None, predicted_tau_star_s=None)
    try:
        p = predict(scenario)
    except ConfigError:  # a law without a linear model
        return columns
    columns.update(predicted_verdict=p.verdict, predicted_rate_per_s=float(p.rate))
    if what == "bounds":
        b = critical_values(scenario)
        columns.update(predicted_T_star_s=b.control_period, predicted_tau_star_s=b.latency)
    return columns


def run_shard(
    base: Scenario, runs: Sequence[Run], predict: str = "verdict"
) -> list[dict[str, Any]]:
    """Simulate one shard (one batched call) and return its rows (``predict``: see
    :data:`PREDICTIONS`)."""
    from formationlab.metrics import formation_error
    from formationlab.simulation import simulate_batch

    scenarios = [_scenario(base, r) for r in runs]
    results = simulate_batch(scenarios)
    predicted: dict[str, dict[str, Any]] = {}
    rows = []
    for run, scenario, result in zip(runs, scenarios, results, strict=True):
        team = result.metrics()["team"]
        row: dict[str, Any] = {"run": run.index, **run.values, "seed": run.seed}
        row.update(team)
        row["collided"] = bool(team["collisions"] or team.get("world_collisions"))
        # the criterion of formationlab.analysis.validate: diverged, or ended above the start
        error = formation_error(result.log)
        row["initial_error_m"] = float(error[0])
        row["grew"] = bool(result.diverged or not np.isfinite(error[-1]) or error[-1] > error[0])
        if predict != "none":
            setting = json.dumps(run.values, sort_keys=True, default=str)
            if setting not in predicted:
                predicted[setting] = _prediction_columns(scenario, predict)
            row.update(predicted[setting])
        rows.append(row)
    return rows


def _write_parquet(rows: list[dict[str, Any]], path: Path) -> None:
    """The rows as one Parquet file, written whole or not at all (temporary, then renamed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


@dataclass
class SweepResult:
    """What a sweep did: its folder, its runs, the shards run now and before, and failures."""

    directory: Path
    runs: int
    shards_run: int
    shards_reused: int
    failed: dict[str, str] = field(default_factory=dict)  # shard → error

    def table(self) -> Any:
        return read_table(self.directory)


def read_table(directory: str | os.PathLike[str]) -> Any:
    """The sweep's rows (a pyarrow Table), sorted by run index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted((Path(directory) / "runs").glob("part-*.parquet"))
    if not parts:
        raise ConfigError("sweep folder", str(directory), "a folder with runs/part-*.parquet")
    # a column that is null throughout one shard (no run settled) takes the others' type
    tables = [pq.read_table(p) for p in parts]
    return pa.concat_tables(tables, promote_options="permissive").sort_by("run")


def sweep(
    base: Scenario,
    axes: Sequence[Axis],
    out: str | os.PathLike[str],
    seeds: int = 1,
    samples: int = 0,
    sampling: str = "random",
    shard_size: int = SHARD_SIZE,
    predict: str = "verdict",
    progress: Progress | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
) -> SweepResult:
    """Run the sweep into ``out`` (see the module docstring); shards already written there are
    not run again. A shard that raises is retried once, then recorded in
    ``DIR/failed/<shard>.txt`` while the sweep goes on.

    ``scheduler`` (``tcp://host:8786``) runs the shards as tasks on that dask.distributed
    cluster, ``workers`` on a LocalCluster of that many single-threaded worker processes
    started here; the rows come back to this process, which writes them (no shared file
    system needed). The table is the same either way."""

    from formationlab.rundir import check_path

    if shard_size < 1:
        raise ConfigError("--shard-size", shard_size, "at least 1")
    if predict not in PREDICTIONS:
        from formationlab.errors import UnknownNameError

        raise UnknownNameError("--predict", predict, list(PREDICTIONS))
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers", workers, "either --scheduler or --workers, not both")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "at least 1")
    runs = plan_runs(base, axes, seeds, samples, sampling)
    directory = check_path(out, "--out")
    # the cluster first: a scheduler that cannot be reached is refused before a file is written
    client, cluster = _client(scheduler, workers) if scheduler or workers else (None, None)
    try:
        return _sweep(base, axes, runs, directory, seeds, samples, sampling, shard_size,
                      predict, progress, client)  # fmt: skip
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _sweep(base, axes, runs, directory, seeds, samples, sampling, shard_size, predict,
           progress, client) -> SweepResult:  # fmt: skip
    import yaml

    shards = _shards(base, runs, shard_size, predict)
    parts = directory / "runs"
    parts.mkdir(parents=True, exist_ok=True)
    for stale in parts.glob(".part-*.tmp"):  # what a killed sweep was writing
        stale.unlink(missing_ok=True)
    resolved = {
        "base": base.resolved(),
        "axes": [a.as_dict() for a in axes],
        "seeds": seeds, "samples": samples, "sampling": sampling, "predict": predict,
        "shard_size": shard_size, "runs": len(runs),
    }  # fmt: skip
    text = yaml.safe_dump(resolved, sort_keys=False, allow_unicode=True)
    (directory / "sweep.yaml").write_text(text, encoding="utf-8")
    todo = [s for s in shards if not (parts / f"part-{s.key}.parquet").exists()]
    reused = len(shards) - len(todo)
    done = len(runs) - sum(len(s.runs) for s in todo)
    if progress is not None:
        progress(done, len(runs))
    ran, failed = 0, {}
    for shard, rows, error in _execute(base, todo, predict, client):
        if error is None:
            try:
                _write_parquet(rows, parts / f"part-{shard.key}.parquet")
            except OSError as exc:
                error = f"{type(exc).__name__}: {exc}"
        if error is None:
            ran += 1
            (directory / "failed" / f"{shard.key}.txt").unlink(missing_ok=True)
        else:
            failed[shard.key] = error
            (directory / "failed").mkdir(exist_ok=True)
            (directory / "failed" / f"{shard.key}.txt").write_text(error + "\n", encoding="utf-8")
        done += len(shard.runs)
        if progress is not None:
            progress(done, len(runs))
    if ran or not (directory / "summary.html").exists():
        from formationlab.viz.sweep_summary import write_summary

        write_summary(directory)
    return SweepResult(directory, len(runs), ran, reused, failed)


def _execute(base, shards, predict, client):
    """(shard, rows, error) for each shard as it finishes: here, one after the other, or as
    dask.distributed tasks; each tried twice before its error is given (and the sweep goes
    on)."""
    if not shards:
        return
    if client is None:
        for shard in shards:
            error = None
            for _ in range(2):  # once more after a failure
                try:
                    rows = run_shard(base, shard.runs, predict)
                except Exception as exc:
                    error = f"{type(exc).__name__}: {exc}"
                    continue
                yield shard, rows, None
                break
            else:
                yield shard, None, error
        return
    from distributed import as_completed

    shared = client.scatter(base, broadcast=True)
    futures = {
        client.submit(run_shard, shared, shard.runs, predict, key=f"shard-{shard.key}",
                      retries=1, pure=False): shard
        for shard in shards
    }  # fmt: skip
    for future in as_completed(futures):
        shard = futures[future]
        try:
            rows = future.result()
        except Exception as exc:
            yield shard, None, f"{type(exc).__name__}: {exc}"
            continue
        yield shard, rows, None


def _client(scheduler: str | None, workers: int | None):
    """A dask.distributed client: of the scheduler at ``scheduler``, or of a LocalCluster."""
    import logging

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--scheduler" if scheduler else "--workers", scheduler or workers,
            "dask.distributed installed (pip install 'formationlab[cluster]')",
        ) from None  # fmt: skip
    if scheduler is not None:
        try:
            return Client(scheduler, timeout=10), None
        except (OSError, TimeoutError) as exc:
            raise ConfigError("--scheduler", scheduler, "the address of a running scheduler",
                              str(exc)) from None  # fmt: skip
    if workers is None or workers < 1:
        raise ConfigError("--workers", workers, "at least 1")
    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=logging.ERROR,
    )  # fmt: skip
    return Client(cluster), cluster
