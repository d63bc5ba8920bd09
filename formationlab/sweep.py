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
killed sweep loses at most the shard in flight. ``DIR/sweep.yaml`` is the resolved sweep;
``--keep`` says what else is written: nothing (``none``), ``DIR/summary.html``
(``summary``, the default: its pictures, :mod:`formationlab.viz.sweep_summary`), or also every run's
trajectory, one logged row in K (``every=K``), as ``DIR/trajectories/every=K/part-<hash>.parquet``
(the same shards, the columns of ``trajectory.parquet`` after ``run``). The table does not
depend on the shard size: each run is the same whoever it is batched with.

The shard runner is the one path by which a grid of runs meets the simulator:
:func:`simulate_in_shards` groups scenarios that share a kernel call into shards and runs each
as one batched call; :func:`run_shard` (a sweep's shard: rows and kept trajectories),
:func:`formationlab.compare.compare` (through :func:`simulate_runs`) and
:func:`formationlab.reproduce.reproduce` use it.

Examples
--------
>>> parse_axis("law.kf=0.1:0.3:3", "--grid").values
(0.1, 0.2, 0.3)
>>> parse_axis("comms.order=synchronous,sequential", "--grid").values
('synchronous', 'sequential')
>>> parse_axis("law.kg=log:0.1:10", "--random").kind
'log_uniform'
>>> parse_keep("every=10").every, parse_keep("summary").summary
(10, True)
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formationlab.errors import ConfigError
from formationlab.scenario import Scenario, ScenarioError
from formationlab.yamlio import YAMLSyntaxError, key_path, load_text

__all__ = [
    "KEEPS",
    "PREDICTIONS",
    "SAMPLINGS",
    "Axis",
    "Keep",
    "Run",
    "ShardOutput",
    "SweepResult",
    "check_distinct",
    "check_setting",
    "is_sweep_file",
    "parse_axis",
    "parse_keep",
    "plan_runs",
    "read_sweep_file",
    "read_table",
    "read_trajectories",
    "run_scenario",
    "run_scenarios",
    "run_shard",
    "setting_label",
    "shard_indices",
    "simulate_in_shards",
    "simulate_runs",
    "summarize_runs",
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
#: What the worker processes of a LocalCluster are started with. Dask sets
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which also freezes glibc's mmap threshold at 128 kB:
#: every temporary array of a run's metrics is then mapped and unmapped afresh (26× the page
#: faults, a shard 1.9× slower, scripts/sweep_scaling.py). glibc's own ceilings (32 MiB, trim at
#: twice that) restore the in-process behaviour. glibc reads them when a process starts, so
#: they go in Dask's ``pre-spawn-environ`` (which Dask also writes into this process's
#: environment, as it does its own value; this process's allocator is not affected).
WORKER_ALLOCATOR = {
    "MALLOC_MMAP_THRESHOLD_": str(32 << 20),
    "MALLOC_TRIM_THRESHOLD_": str(64 << 20),
}
#: One numba thread per worker: the workers already are one process per core. Set in the
#: worker only (``env``), never in this process, whose numba threads may be running.
WORKER_THREADS = {"NUMBA_NUM_THREADS": "1"}
#: Everything a LocalCluster worker gets.
WORKER_ENVIRONMENT = {**WORKER_ALLOCATOR, **WORKER_THREADS}
#: Bump when a row's meaning or the physics changes: finished shards of an older layout are
#: not reused (3: the unicycle's ticks solved exactly).
LAYOUT = 3
#: What a sweep keeps beside its runs table (``--keep``): nothing else; ``DIR/summary.html``;
#: also every run's trajectory, one logged row in K.
KEEPS = ("none", "summary", "every=K")
#: The folder of the kept trajectories, one hive partition ``every=K`` per rate kept.
TRAJECTORIES = "trajectories"

#: ``progress(done, total)``: runs finished so far out of all of them.
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Axis:
    """One varied field: listed ``values``, or a ``uniform``/``log_uniform`` range.

    Examples
    --------
    >>> axis = Axis("law.kf", "uniform", low=1.0, high=3.0)
    >>> axis.draw(np.array([0.0, 0.5])).tolist(), axis.random, axis.as_dict()
    ([1.0, 2.0], True, {'key': 'law.kf', 'uniform': [1.0, 3.0]})
    """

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
    """``key=a:b:n`` (n values from a to b), ``key=v1,v2,…`` (YAML values) for ``--grid``
    (and ``compare``'s ``--vary``); ``key=lo:hi`` (uniform) or ``key=log:lo:hi``
    (log-uniform) for ``--random``. Errors name ``option``.

    Examples
    --------
    >>> parse_axis("law.kf=0.5:2:4", "--grid").values
    (0.5, 1.0, 1.5, 2.0)
    >>> parse_axis("comms.order=synchronous,sequential", "--grid").values
    ('synchronous', 'sequential')
    >>> parse_axis("law.kg=log:0.3:3", "--random").kind
    'log_uniform'
    """
    key, sep, text = item.partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key or not text:
        form = "key=lo:hi or key=log:lo:hi" if option == "--random" else "key=a:b:n or key=v1,v2,…"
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
FILE_KEYS = ("base", "set", "axes", "seeds", "samples", "sampling", "predict", "shard_size",
             "keep", "runs")  # fmt: skip
#: The settings of a sweep file (beside its base and axes).
_SETTINGS = ("seeds", "samples", "sampling", "predict", "shard_size", "keep")
_AXIS_KINDS = ("values", "grid", "uniform", "log_uniform")


@dataclass(frozen=True)
class SweepFile:
    """A sweep file, read: its base scenario (``set`` applied), axes and settings."""

    base: Scenario
    axes: tuple[Axis, ...]
    settings: dict[str, Any]  # seeds, samples, sampling, predict, shard_size, keep — as given


def is_sweep_file(data: Any) -> bool:
    """Plain data that is a sweep file (a mapping with ``base`` and ``axes``), not a scenario.

    Examples
    --------
    >>> is_sweep_file({"base": "line-forward", "axes": []}), is_sweep_file({"law": {"kf": 1}})
    (True, False)
    """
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
        keep: every=10                 # none, summary (default), or every=K

    (``DIR/sweep.yaml`` of a sweep is such a file: rerun it to resume or repeat the sweep.)
    Errors name the field (``axes[2].grid``) as the scenario's do.

    Examples
    --------
    >>> f = read_sweep_file({"base": "line-forward", "set": {"integration.duration": 2.0},
    ...                      "axes": [{"key": "law.kf", "grid": [0.5, 2, 4]}], "seeds": 2})
    >>> f.base.integration.duration, f.axes[0].values, f.settings
    (2.0, (0.5, 1.0, 1.5, 2.0), {'seeds': 2})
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
    settings = {k: data[k] for k in _SETTINGS if k in data}
    for key in ("seeds", "samples", "shard_size"):
        value = settings.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
            raise ConfigError(key, value, "a whole number")
    if "keep" in settings:
        settings["keep"] = parse_keep(settings["keep"], "keep").text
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
class Keep:
    """What a sweep writes beside its runs table (:data:`KEEPS`): ``summary.html`` when
    ``summary`` is set, and with ``every`` (K) also each run's trajectory, its logged rows 0,
    K, 2K, … (``every=K`` keeps the summary too).

    Examples
    --------
    >>> Keep(summary=True).text, Keep(summary=True, every=10).text, Keep().text
    ('summary', 'every=10', 'none')
    """

    summary: bool = False
    every: int | None = None

    @property
    def text(self) -> str:
        """The ``--keep`` value that says this: ``none``, ``summary`` or ``every=K``."""
        if self.every is not None:
            return f"every={self.every}"
        return "summary" if self.summary else "none"


def parse_keep(value: Any, field: str = "--keep") -> Keep:
    """``none``, ``summary`` or ``every=K`` (K a whole number ≥ 1) as a :class:`Keep`.

    Parameters
    ----------
    value : str or Keep
        The ``--keep`` option, or ``keep:`` of a sweep file (a Keep is returned as it is).
    field : str
        What an error names: ``--keep`` or ``keep``.

    Returns
    -------
    Keep

    Raises
    ------
    ConfigError
        Any other value: ``--keep: got 'every=0', expected none, summary or every=K (…)``.

    Examples
    --------
    >>> parse_keep("none"), parse_keep("every=5").text
    (Keep(summary=False, every=None), 'every=5')
    """
    expected = "none, summary or every=K (K a whole number ≥ 1)"
    if isinstance(value, Keep):
        return value
    if not isinstance(value, str):
        raise ConfigError(field, value, expected)
    text = value.strip()
    if text in ("none", "summary"):
        return Keep(summary=text == "summary")
    name, sep, count = text.partition("=")
    if name.strip() != "every" or not sep or not count.strip().isdigit():
        raise ConfigError(field, value, expected)
    every = int(count)
    if every < 1:
        raise ConfigError(field, value, expected)
    return Keep(summary=True, every=every)


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its index in the table, its varied values and its seed.

    Examples
    --------
    >>> Run(0, {"law.kf": 0.5}, seed=1)
    Run(index=0, values={'law.kf': 0.5}, seed=1)
    """

    index: int
    values: dict[str, Any]
    seed: int


def setting_label(values: Mapping[str, Any]) -> str:
    """A setting as text, ``law.kf=0.5, comms.order=sequential`` (``base`` when empty).

    Examples
    --------
    >>> setting_label({"law.kf": 0.5, "comms.order": "sequential"}), setting_label({})
    ('law.kf=0.5, comms.order=sequential', 'base')
    """
    return ", ".join(f"{k}={v}" for k, v in values.items()) or "base"


def check_distinct(axes: Sequence[Axis], field: str = "axes") -> None:
    """Refuse two axes of one key (a ConfigError naming ``field``).

    Examples
    --------
    >>> check_distinct([parse_axis("law.kf=1,2", "--grid"), parse_axis("law.kf=3,4", "--grid")])
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: axes: got ['law.kf', 'law.kf'], expected each key varied once
    """
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ConfigError(field, keys, "each key varied once")


def check_setting(
    base: Scenario, values: Mapping[str, Any], fixed: Mapping[str, Any] | None = None
) -> Scenario:
    """The scenario of one setting: ``base`` with the ``fixed`` overrides and the setting's
    values in one change (a setting that switches ``law.name`` still takes the fixed gains);
    a bad key or value is the scenario's ConfigError, naming the setting.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> check_setting(base, {"law.kf": 2.0}).law.gains()["kf"]
    2.0
    >>> check_setting(base, {"law.kf": -1.0})
    Traceback (most recent call last):
    ...
    formationlab.errors.ConfigError: law.kf: got -1.0, expected a gain ≥ 0 (in the run law.kf=-1.0)
    """
    try:
        return base.with_overrides({**(fixed or {}), **values})
    except ConfigError as exc:
        where = f"in the run {setting_label(values)}"
        hint = f"{exc.hint}; {where}" if exc.hint else where
        raise ConfigError(exc.field, exc.value, exc.expected, hint) from None


def plan_runs(
    base: Scenario,
    axes: Sequence[Axis],
    seeds: int = 1,
    samples: int = 0,
    sampling: str = "random",
    fixed: Mapping[str, Any] | None = None,
) -> list[Run]:
    """Every grid combination × every random sample × every seed (the seed fastest), checked
    against the scenario before anything runs (a bad key or value: one ConfigError).

    The random axes take ``samples`` points, drawn from the base scenario's seed (plain
    uniform, a Latin hypercube or a scrambled Sobol sequence); seeds are the setting's seed
    (``base.seed`` unless ``fixed`` sets one), +1, … ``fixed`` overrides go into every run
    with its values (see :func:`check_setting`).

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> runs = plan_runs(base, [parse_axis("law.kf=0.5,2", "--grid")], seeds=2)
    >>> [(r.index, r.values["law.kf"], r.seed) for r in runs]
    [(0, 0.5, 1), (1, 0.5, 2), (2, 2.0, 1), (3, 2.0, 2)]
    """
    check_distinct(axes)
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
    first_seed: dict[str, int] = {}  # per setting: every one checked before any runs
    runs = []
    for combo in itertools.product(*(a.values for a in grid)):
        grid_values = dict(zip((a.key for a in grid), combo, strict=True))
        for drawn in random_values:
            values = {**grid_values, **drawn}
            text = _setting_text(values)
            if text not in first_seed:
                first_seed[text] = int(check_setting(base, values, fixed).seed)
            for s in range(seeds):
                runs.append(Run(len(runs), values, first_seed[text] + s))
    return runs


def _setting_text(values: Mapping[str, Any]) -> str:
    """A setting as a key: its values, sorted (the seed aside)."""
    return json.dumps(values, sort_keys=True, default=str)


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


def run_scenario(base: Scenario, run: Run, fixed: Mapping[str, Any] | None = None) -> Scenario:
    """The scenario a run simulates: ``base`` with the ``fixed`` overrides, the run's values
    and its seed, in one change.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> sc = run_scenario(base, Run(1, {"law.kf": 0.5}, seed=2))
    >>> sc.seed, sc.law.gains()["kf"]
    (2, 0.5)
    """
    return base.with_overrides({**(fixed or {}), **run.values, "seed": run.seed})


def run_scenarios(
    base: Scenario, runs: Sequence[Run], fixed: Mapping[str, Any] | None = None
) -> list[Scenario]:
    """:func:`run_scenario` of each run, each setting validated once: its runs differ only by
    their seeds (:meth:`~formationlab.scenario.Scenario.with_seed`). A sweep of 10 000 seeds
    of one setting validates one scenario, not 10 000 (~1 ms each).

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> runs = [Run(0, {"law.kf": 0.5}, seed=2), Run(1, {"law.kf": 0.5}, seed=3)]
    >>> run_scenarios(base, runs) == [run_scenario(base, r) for r in runs]
    True
    """
    settings: dict[str, Scenario] = {}
    out = []
    for run in runs:
        values = {**(fixed or {}), **run.values}
        key = _setting_text(values)
        if key not in settings:
            settings[key] = base.with_overrides(values)
        out.append(settings[key].with_seed(run.seed))
    return out


def shard_indices(keys: Sequence[Hashable], size: int) -> list[list[int]]:
    """Positions grouped by equal key (groups in order of first appearance, positions in
    order), each group cut into chunks of at most ``size``.

    Examples
    --------
    >>> shard_indices(["a", "b", "a", "a", "b"], 2)
    [[0, 2], [3], [1, 4]]

    Examples
    --------
    >>> shard_indices(["a", "a", "b", "a", "b"], 2)  # by key, two at most
    [[0, 1], [3], [2, 4]]
    """
    if size < 1:
        raise ConfigError("shard size", size, "at least 1")
    groups: dict[Hashable, list[int]] = {}
    for k, key in enumerate(keys):
        groups.setdefault(key, []).append(k)
    return [members[i : i + size] for members in groups.values()
            for i in range(0, len(members), size)]  # fmt: skip


def simulate_in_shards(
    scenarios: Sequence[Scenario],
    measure: Callable[[Any], Any] | None = None,
    size: int = SHARD_SIZE,
    progress: Progress | None = None,
    raw: bool = False,
) -> list[Any]:
    """Simulate the scenarios in shards — those that share a kernel call, at most ``size`` a
    shard, each one batched :func:`~formationlab.simulation.simulate_batch` call — and return
    ``measure(result)`` for each, in input order: the one path by which sweeps, ``compare``
    and ``reproduce`` simulate.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The runs, in any mix of laws, team sizes and time grids.
    measure : callable, optional
        ``measure(result)`` → what is kept of a run, taken as its shard finishes (so only one
        shard's logs are in memory at a time); without it the result itself.
    size : int
        Runs per shard, at most (≥ 1).
    progress : callable, optional
        ``progress(done, total)``, from the start (0 done) and after every kernel call.
    raw : bool
        Hand ``measure`` each run's :class:`~formationlab.simulation.TeamRun` (its arrays and
        compiled scenario) instead of a SimulationResult built for it: what a sweep's rows
        need, for less.

    Returns
    -------
    list
        One entry per scenario, in input order. Each run is the same whoever it is batched
        with.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> simulate_in_shards([base, base.with_overrides({"law.kf": 2.0})],
    ...                    measure=lambda result: result.log.shape)
    [(101, 5, 19), (101, 5, 19)]
    """
    from formationlab.simulation import simulate_batch

    scenarios = list(scenarios)
    total = len(scenarios)
    out: list[Any] = [None] * total
    if progress is not None:
        progress(0, total)
    done = 0
    for members in shard_indices([s.compile().batch_key() for s in scenarios], size):
        report = None if progress is None else _offset(progress, done, total)
        results = simulate_batch([scenarios[k] for k in members], progress=report, raw=raw)
        for k, result in zip(members, results, strict=True):
            out[k] = result if measure is None else measure(result)
        done += len(members)
    return out


def _offset(progress: Progress, done: int, total: int) -> Progress:
    """``progress`` for one shard's ``simulate_batch``: its counts after the ``done`` before."""
    return lambda shard_done, _: progress(done + shard_done, total)


def simulate_runs(
    base: Scenario,
    runs: Sequence[Run],
    fixed: Mapping[str, Any] | None = None,
    size: int = SHARD_SIZE,
    progress: Progress | None = None,
    raw: bool = False,
) -> Any:
    """The runs' results, simulated by :func:`simulate_in_shards`.

    Parameters
    ----------
    base : Scenario
        What every run overrides.
    runs : sequence of Run
        From :func:`plan_runs`.
    fixed : mapping, optional
        Overrides every run takes with its values, in one change (:func:`run_scenario`).
    size, progress, raw
        As for :func:`simulate_in_shards`.

    Returns
    -------
    BatchResult or list
        A result per run, in the runs' order (with ``raw`` a list of TeamRun).

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> results = simulate_runs(base, plan_runs(base, [parse_axis("law.kf=0.5,2", "--grid")]))
    >>> len(results), results[0].log.shape
    (2, (101, 5, 19))
    """
    from formationlab.result import BatchResult

    # The base's compiled pieces (frame table, plan, world …) are lent to every run; a base
    # that came from another process (a Dask worker's) arrives without them. A base that does
    # not compile may still be made valid by the runs' own values.
    with contextlib.suppress(ScenarioError):
        base.compile()
    scenarios = run_scenarios(base, runs, fixed)
    results = simulate_in_shards(scenarios, size=size, progress=progress, raw=raw)
    return results if raw else BatchResult(results)


def summarize_runs(
    base: Scenario, runs: Sequence[Run], fixed: Mapping[str, Any] | None = None
) -> list[Any]:
    """The runs' summaries (:func:`formationlab.summaries.summarize_batch`: team metrics
    accumulated while the kernel runs, no log kept), in the runs' order: what a sweep's rows
    read.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> runs = plan_runs(base, [parse_axis("law.kf=0.5,2", "--grid")])
    >>> [s.team_metrics() for s in summarize_runs(base, runs)] == [
    ...     r.team_metrics() for r in simulate_runs(base, runs)]
    True
    """
    from formationlab.summaries import summarize_batch

    with contextlib.suppress(ScenarioError):  # as simulate_runs: the base's pieces are lent
        base.compile()
    return summarize_batch(run_scenarios(base, runs, fixed))


@dataclass
class _Shard:
    runs: list[Run]
    key: str = ""
    rows: bool = True  # its runs part is to be written
    trajectories: bool = False  # its trajectories part is to be written


def _shards(base: Scenario, runs: Sequence[Run], size: int, predict: str) -> list[_Shard]:
    """Runs grouped by what lets them share a kernel call, in chunks of ``size``, each named
    by the hash of the base scenario, its runs and the row layout (not by what is kept beside
    the rows: the rows are the same whatever is kept)."""
    keys: dict[str, tuple] = {}  # per setting: the seed does not change the kernel call
    for run in runs:
        setting = _setting_text(run.values)
        if setting not in keys:
            keys[setting] = base.with_overrides(run.values).compile().batch_key()
    batch = [keys[_setting_text(r.values)] for r in runs]
    base_text = json.dumps(base.resolved(), sort_keys=True, default=str)
    out = []
    for members in shard_indices(batch, size):
        chunk = [runs[k] for k in members]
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


@dataclass(frozen=True)
class ShardOutput:
    """What one shard gives back: a row per run and, when trajectories are kept, their table
    (a pyarrow Table: ``run``, then the columns of ``trajectory.parquet``).

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> out = run_shard(base, [Run(0, {}, seed=1)], predict="none", every=50)
    >>> len(out.rows), out.trajectories.num_rows, out.trajectories.column_names[:3]
    (1, 15, ['run', 't', 'robot'])
    """

    rows: list[dict[str, Any]]
    trajectories: Any = None


def run_row(run: Run, result: Any) -> dict[str, Any]:
    """A run's row of the table: its index, its values, its seed, its team metrics,
    ``collided``, ``initial_error_m`` and ``grew`` (the predictor's columns aside).

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> row = run_row(Run(0, {"law.kf": 2.0}, seed=1), fl.simulate(base, **{"law.kf": 2.0}))
    >>> row["run"], row["law.kf"], row["seed"], row["diverged"], row["collided"]
    (0, 2.0, 1, False, False)
    """
    from formationlab.metrics import formation_error
    from formationlab.summaries import RunSummary

    team = result.team_metrics()  # (not metrics(): the per-robot ones would go unused)
    row: dict[str, Any] = {"run": run.index, **run.values, "seed": run.seed}
    row.update(team)
    row["collided"] = bool(team["collisions"] or team.get("world_collisions"))
    # the criterion of formationlab.analysis.validate: diverged, or ended above the start
    # (the error of the first and the last row only: each row's error is its own)
    if isinstance(result, RunSummary):
        first, last = result.end_errors
    else:
        first, last = formation_error(result.log[[0, -1]])
    row["initial_error_m"] = float(first)
    row["grew"] = bool(result.diverged or not np.isfinite(last) or last > first)
    return row


def run_trajectories(runs: Sequence[Run], results: Sequence[Any], every: int) -> Any:
    """The runs' trajectories, one logged row in ``every``, as one pyarrow Table: ``run``, then
    the columns of ``trajectory.parquet`` (:meth:`~formationlab.result.SimulationResult.\
trajectory_table`), every column nullable (a run without a world has no clearance)."""
    import pyarrow as pa

    tables = []
    for run, result in zip(runs, results, strict=True):
        table = result.trajectory_table(every)
        index = pa.array(np.full(table.num_rows, run.index, dtype=np.int64))
        table = table.add_column(0, "run", index)
        tables.append(table.cast(pa.schema([f.with_nullable(True) for f in table.schema])))
    return pa.concat_tables(tables, promote_options="permissive")


def run_shard(
    base: Scenario, runs: Sequence[Run], predict: str = "verdict", every: int | None = None
) -> ShardOutput:
    """Simulate one shard (one batched call): its rows and, on request, its trajectories.

    Parameters
    ----------
    base : Scenario
        The sweep's base scenario.
    runs : sequence of Run
        The shard's runs (they share a kernel call).
    predict : str
        The predictor's columns per setting (:data:`PREDICTIONS`).
    every : int, optional
        Also the runs' trajectories, one logged row in ``every`` (:func:`run_trajectories`).

    Returns
    -------
    ShardOutput
        A row per run (:func:`run_row` and the predictor's columns), in the runs' order, and
        the trajectories table or None.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> runs = plan_runs(base, [parse_axis("law.kf=0.5,2", "--grid")])
    >>> out = run_shard(base, runs)
    >>> [(r["law.kf"], r["predicted_verdict"]) for r in out.rows], out.trajectories
    ([(0.5, 'converges'), (2.0, 'converges')], None)
    """
    # the rows need no log (summaries, accumulated while the kernel runs); only kept
    # trajectories need results
    if every is None:
        results = summarize_runs(base, runs)
    else:
        results = simulate_runs(base, runs, size=max(1, len(runs)))
    predicted: dict[str, dict[str, Any]] = {}
    rows = []
    for run, result in zip(runs, results, strict=True):
        row = run_row(run, result)
        if predict != "none":
            setting = _setting_text(run.values)
            if setting not in predicted:
                predicted[setting] = _prediction_columns(run_scenario(base, run), predict)
            row.update(predicted[setting])
        rows.append(row)
    kept = None if every is None else run_trajectories(runs, results, every)
    return ShardOutput(rows, kept)


def _write_table(table: Any, path: Path, **options: Any) -> None:
    """A pyarrow Table as one Parquet file, written whole or not at all (temporary, then
    renamed)."""
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp, **options)
    os.replace(tmp, path)


@dataclass
class SweepResult:
    """What a sweep did: its folder, its runs, the shards run now and before, and failures.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     done = sweep(base, [parse_axis("law.kf=0.5,2", "--grid")], folder + "/s", keep="none")
    ...     again = sweep(base, [parse_axis("law.kf=0.5,2", "--grid")], folder + "/s", keep="none")
    ...     rows = done.table().num_rows
    >>> done.runs, done.shards_run, again.shards_run, again.shards_reused, rows
    (2, 1, 0, 1, 2)
    """

    directory: Path
    runs: int
    shards_run: int
    shards_reused: int
    failed: dict[str, str] = field(default_factory=dict)  # shard → error
    keep: Keep = field(default_factory=Keep)

    def table(self) -> Any:
        return read_table(self.directory)

    def trajectories(self) -> Any:
        """The kept trajectories (:func:`read_trajectories` at this sweep's ``every``)."""
        return read_trajectories(self.directory, self.keep.every)


def read_table(directory: str | os.PathLike[str]) -> Any:
    """The sweep's rows (a pyarrow Table), sorted by run index.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     _ = sweep(base, [parse_axis("law.kf=0.5,2", "--grid")], folder, keep="none")
    ...     table = read_table(folder)
    >>> table.column("run").to_pylist(), table.column("law.kf").to_pylist()
    ([0, 1], [0.5, 2.0])
    """
    import pyarrow.parquet as pq

    parts = sorted((Path(directory) / "runs").glob("part-*.parquet"))
    if not parts:
        raise ConfigError("sweep folder", str(directory), "a folder with runs/part-*.parquet")
    # a column that is null throughout one shard (no run settled) takes the others' type
    return _concat([pq.read_table(p) for p in parts]).sort_by("run")


def _concat(tables: list[Any]) -> Any:
    import pyarrow as pa

    return pa.concat_tables(tables, promote_options="permissive")


def trajectory_folder(directory: str | os.PathLike[str], every: int) -> Path:
    """Where a sweep keeps its trajectories at one logged row in ``every``:
    ``DIR/trajectories/every=K`` (a hive partition: a dataset reader adds an ``every``
    column)."""
    return Path(directory) / TRAJECTORIES / f"every={every}"


def kept_rates(directory: str | os.PathLike[str]) -> list[int]:
    """The K of every ``DIR/trajectories/every=K`` that holds a part, smallest first."""
    root = Path(directory) / TRAJECTORIES
    rates = []
    for folder in root.glob("every=*"):
        text = folder.name.removeprefix("every=")
        if text.isdigit() and folder.is_dir() and any(folder.glob("part-*.parquet")):
            rates.append(int(text))
    return sorted(rates)


def read_trajectories(directory: str | os.PathLike[str], every: int | None = None) -> Any:
    """The kept trajectories of a sweep (``--keep every=K``).

    Parameters
    ----------
    directory : path-like
        The sweep's folder.
    every : int, optional
        The rate to read when the folder keeps several (a sweep rerun with another K);
        without it, the one there.

    Returns
    -------
    pyarrow.Table
        Sorted by ``run``, ``t``, ``robot``: ``run`` (the runs table's), then the columns of
        ``trajectory.parquet``.

    Raises
    ------
    ConfigError
        No trajectories kept, several rates and no ``every``, or a rate not kept.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     _ = sweep(base, [], folder, seeds=2, keep="every=50", predict="none")
    ...     table = read_trajectories(folder)
    >>> table.num_rows, sorted(set(table.column("run").to_pylist()))  # 3 rows × 5 robots a run
    (30, [0, 1])
    """
    import pyarrow.parquet as pq

    rates = kept_rates(directory)
    if not rates:
        raise ConfigError(
            "sweep folder",
            str(directory),
            "a folder with trajectories/every=K/part-*.parquet (--keep every=K)",
        )
    if every is None and len(rates) > 1:
        raise ConfigError("every", None, "one of " + ", ".join(map(str, rates)),
                          "the folder keeps trajectories at several rates")  # fmt: skip
    every = rates[0] if every is None else every
    if every not in rates:
        raise ConfigError("every", every, "one of " + ", ".join(map(str, rates)))
    parts = sorted(trajectory_folder(directory, every).glob("part-*.parquet"))
    table = _concat([pq.read_table(p) for p in parts])
    return table.sort_by([("run", "ascending"), ("t", "ascending"), ("robot", "ascending")])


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
    keep: str | Keep = "summary",
) -> SweepResult:
    """Run the sweep into ``out`` (see the module docstring); shards already written there are
    not run again. A shard that raises is retried once, then recorded in
    ``DIR/failed/<shard>.txt`` while the sweep goes on.

    ``keep`` (:data:`KEEPS`): ``none`` writes the runs table (and ``sweep.yaml``) only,
    ``summary`` also ``summary.html``, ``every=K`` also each run's trajectory (one logged row
    in K) under ``DIR/trajectories/every=K/``, a part per shard named as its runs part. A
    shard is done when the files its ``keep`` asks for are there: rerun with ``every=K`` after
    ``none``, the shards are simulated again for their trajectories alone (their runs parts
    are left as they are).

    ``scheduler`` (``tcp://host:8786``) runs the shards as tasks on that dask.distributed
    cluster, ``workers`` on a LocalCluster of that many single-threaded worker processes
    started here; the rows come back to this process, which writes them (no shared file
    system needed). The table is the same either way.

    Examples
    --------
    >>> import formationlab as fl
    >>> base = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     done = sweep(base, [parse_axis("law.kf=0.5:2:3", "--grid")], folder, seeds=2,
    ...                  keep="none")
    ...     table = done.table()
    >>> done.runs, table.column("law.kf").to_pylist(), table.column("seed").to_pylist()
    (6, [0.5, 0.5, 1.25, 1.25, 2.0, 2.0], [1, 2, 1, 2, 1, 2])
    """

    from formationlab.rundir import check_path

    if shard_size < 1:
        raise ConfigError("--shard-size", shard_size, "at least 1")
    if predict not in PREDICTIONS:
        from formationlab.errors import UnknownNameError

        raise UnknownNameError("--predict", predict, list(PREDICTIONS))
    kept = parse_keep(keep, "--keep")
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers", workers, "either --scheduler or --workers, not both")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "at least 1")
    runs = plan_runs(base, axes, seeds, samples, sampling)
    directory = check_path(out, "--out")
    resolved = {
        "base": base.resolved(),
        "axes": [a.as_dict() for a in axes],
        "seeds": seeds, "samples": samples, "sampling": sampling, "predict": predict,
        "shard_size": shard_size, "keep": kept.text, "runs": len(runs),
    }  # fmt: skip
    # the cluster first: a scheduler that cannot be reached is refused before a file is written
    client, cluster = _client(scheduler, workers) if scheduler or workers else (None, None)
    try:
        return _sweep(base, runs, directory, resolved, kept, progress, client)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _folders(directory: Path, keep: Keep) -> tuple[Path, Path | None]:
    """The runs folder and the trajectories folder (None: none kept), made, without what a
    killed sweep was writing."""
    parts = directory / "runs"
    kept = None if keep.every is None else trajectory_folder(directory, keep.every)
    for folder in (parts, kept):
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            for stale in folder.glob(".part-*.tmp"):
                stale.unlink(missing_ok=True)
    return parts, kept


def _todo(shards: Sequence[_Shard], parts: Path, kept: Path | None) -> list[_Shard]:
    """The shards that lack a file, each marked with what it lacks."""
    todo = []
    for shard in shards:
        shard.rows = not (parts / f"part-{shard.key}.parquet").exists()
        shard.trajectories = kept is not None and not (kept / f"part-{shard.key}.parquet").exists()
        if shard.rows or shard.trajectories:
            todo.append(shard)
    return todo


def _write_shard(shard: _Shard, output: ShardOutput, parts: Path, kept: Path | None) -> None:
    """The files a shard lacks, each written whole (its trajectories first: a sweep killed
    between the two writes runs it again for its rows alone)."""
    import pyarrow as pa

    name = f"part-{shard.key}.parquet"
    if shard.trajectories and kept is not None:
        _write_table(output.trajectories, kept / name, compression="zstd")
    if shard.rows:
        _write_table(pa.Table.from_pylist(output.rows), parts / name)


def _sweep(
    base: Scenario,
    runs: list[Run],
    directory: Path,
    resolved: dict[str, Any],
    keep: Keep,
    progress: Progress | None,
    client: Any,
) -> SweepResult:
    """The sweep of :func:`sweep`, its input checked: ``DIR/sweep.yaml`` (``resolved``), then
    the shards that lack a file, then the summary."""
    import yaml

    predict = resolved["predict"]
    shards = _shards(base, runs, resolved["shard_size"], predict)
    parts, kept = _folders(directory, keep)
    text = yaml.safe_dump(resolved, sort_keys=False, allow_unicode=True)
    (directory / "sweep.yaml").write_text(text, encoding="utf-8")
    todo = _todo(shards, parts, kept)
    reused = len(shards) - len(todo)
    done = len(runs) - sum(len(s.runs) for s in todo)
    if progress is not None:
        progress(done, len(runs))
    ran, failed = 0, {}
    for shard, output, error in _execute(base, todo, predict, keep.every, client):
        if error is None:
            try:
                _write_shard(shard, output, parts, kept)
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
    if keep.summary and (ran or not (directory / "summary.html").exists()):
        from formationlab.viz.sweep_summary import write_summary

        write_summary(directory)
    return SweepResult(directory, len(runs), ran, reused, failed, keep)


def _task(shard: _Shard, predict: str, every: int | None) -> tuple[str, int | None]:
    """What ``run_shard`` is asked for this shard: the predictor's columns only when its rows
    are written, the trajectories only when they are."""
    return (predict if shard.rows else "none"), (every if shard.trajectories else None)


def _execute(base, shards, predict, every, client):
    """(shard, output, error) for each shard as it finishes: here, one after the other, or as
    dask.distributed tasks; each tried twice before its error is given (and the sweep goes
    on)."""
    if not shards:
        return
    if client is None:
        for shard in shards:
            error = None
            for _ in range(2):  # once more after a failure
                try:
                    output = run_shard(base, shard.runs, *_task(shard, predict, every))
                except Exception as exc:
                    error = f"{type(exc).__name__}: {exc}"
                    continue
                yield shard, output, None
                break
            else:
                yield shard, None, error
        return
    from distributed import as_completed

    shared = client.scatter(base, broadcast=True)
    futures = {
        client.submit(run_shard, shared, shard.runs, *_task(shard, predict, every),
                      key=f"shard-{shard.key}", retries=1, pure=False): shard
        for shard in shards
    }  # fmt: skip
    for future in as_completed(futures):
        shard = futures[future]
        try:
            output = future.result()
        except Exception as exc:
            yield shard, None, f"{type(exc).__name__}: {exc}"
            continue
        yield shard, output, None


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
    import dask

    spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **WORKER_ALLOCATOR}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": spawn}):
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
            silence_logs=logging.ERROR, env=WORKER_THREADS,
        )  # fmt: skip
    return Client(cluster), cluster
