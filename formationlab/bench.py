"""``formationlab bench``: throughput of the compiled engine, and the cold start of a process.

A **step** is one physics step (``dt``) of the whole batch: a kernel run of ``n_ticks`` control
ticks of ``steps_per_tick`` physics steps each is ``n_steps = n_ticks · steps_per_tick`` steps,
whatever the team size and batch size; a **robot-step** is one robot advanced by one step, so a
run is ``n_steps · N · batch`` robot-steps. With ``wall`` the kernel's wall time::

    steps_per_s       = n_steps / wall
    robot_steps_per_s = n_steps · N · batch / wall
    ns_per_robot_step = 1e9 · wall / (n_steps · N · batch)
    sim_robot_seconds_per_s = n_steps · dt · N · batch / wall

The last is what a user waits for (a step of 1 ms and one of 0.1 s are not the same work); it
is quoted with ``max_position_error_m``, the accuracy of the run's integration against a
converged reference, the same scenario by RK4 at a ten times shorter dt
(:func:`position_error`).

Inputs are built by the simulator's own code (scenario data → ``simulation.prepare`` →
``simulation.engine_inputs``; a big batch repeats a few prepared teams); only
:func:`~formationlab.engine.run_engine` is timed (it includes the allocation of the log, part
of any run). Every case is warmed up once (a 10-tick run of the
same inputs), then run until a time budget is spent (at most five times) and the best run is
reported, with its CPU time ``cpu_s`` (all threads) and ``preempted``, the involuntary context
switches during it: many of them mean other processes took the cores and the figure is low.

The cases, each with every law (see ``docs/benchmarks.md``):

``single``
    one team of 5 (the built-in ``line-forward`` scenario), 60 s simulated, dt 1 ms, control
    10 ms, logging every control tick (the normal use).
``single+latency+loss``
    the same with ``comms.latency_own = 0.02 s``, ``latency_neighbour = 0.05 s``,
    ``loss = 0.2``.
``batch``
    1 000 teams of 5, 60 s simulated, in one kernel call (``prange`` over teams), logging every
    100 ticks (every tick would be a 4.5 GB log).
``large-1k``, ``large-100k``
    one team of 1 000 (2 s simulated) and one of 100 000 (0.2 s), logging every 10 ticks; their
    ``ns_per_robot_step`` show how the cost per robot-step scales with the team size.
``limit-single``, ``limit-batch``
    the hand-written limit kernel (:mod:`formationlab.limit_kernel`: structure of arrays, batch
    innermost, no trigonometric call, none of the engine's features) on the ``single`` and
    ``batch`` cases with the coupled law; the coupled engine rows of those cases get
    ``of_limit``, their robot-s/s as a fraction of the limit's, measured in the same run.
``recompile``
    what a live change costs: the built-in door crossing changed (a gain, the duration) or
    compiled afresh, to new kernel inputs (``gain_change_ms``, ``duration_change_ms``,
    ``fresh_compile_ms``, medians); the step fields are ``None``.
``startup``
    a fresh ``python -c "from formationlab.simulation import simulate; simulate(tiny)"``
    process (kernel cache on disk): ``wall_s`` is the time from spawning it to the first
    result; the step fields are ``None``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich import box
from rich.table import Table

__all__ = [
    "CASES",
    "Case",
    "case_specs",
    "engine_inputs",
    "format_table",
    "machine",
    "registered_laws",
    "run_benchmarks",
]


def registered_laws() -> tuple[str, ...]:
    """The laws every case is run with by default: every registered law.

    Examples
    --------
    >>> registered_laws()
    ('coupled', 'passivity', 'saturated')
    """
    from formationlab.laws import law_names

    return tuple(law_names())


#: Names of the case families, in run order (``cases=`` of :func:`run_benchmarks`).
CASES = ("single", "single+latency+loss", "batch", "large", "limit", "recompile", "startup")

BASE_SCENARIO = "line-forward"
LATENCY_LOSS = {"latency_own": 0.02, "latency_neighbour": 0.05, "loss": 0.2}
WARMUP_TICKS = 10
MAX_REPEATS = 5

# simulated time, batch size and team sizes: full / --quick
_FULL = {"single_s": 60.0, "batch": 1000, "batch_s": 60.0, "large": ((1_000, 2.0), (100_000, 0.2))}
_QUICK = {"single_s": 10.0, "batch": 200, "batch_s": 10.0, "large": ((1_000, 1.0), (10_000, 0.2))}

#: Every row has at least these keys (the ``--json`` contract).
KEYS = ("case", "law", "n_robots", "batch", "steps_per_s", "robot_steps_per_s")

_STARTUP_CODE = """\
import json, sys, time
t0 = time.time()
from formationlab.simulation import simulate
t1 = time.time()
simulate({"robots": {"count": 3}, "integration": {"duration": 0.1}})
t2 = time.time()
sys.stdout.write(json.dumps([t0, t1, t2]))
"""


@dataclass(frozen=True)
class Case:
    """One engine case: its name, team size, batch size, simulated time, logging, comms.

    Examples
    --------
    >>> case = Case("single", n_robots=5, batch=1, duration=60.0, log_every=1)
    >>> case.n_robots * case.batch, case.comms
    (5, {})
    """

    case: str
    n_robots: int
    batch: int
    duration: float
    log_every: int
    comms: dict[str, float] = field(default_factory=dict)


def _size_label(n: int) -> str:
    if n >= 1000 and n % 1000 == 0:
        return f"{n // 1000}k"
    return str(n)


def _duration(seconds: float) -> float:
    """A simulated time rounded to whole control ticks (10 ms), at least one tick."""
    return max(0.01, round(seconds, 2))


def case_specs(quick: bool = False, scale: float = 1.0, cases: Iterable[str] = CASES) -> list[Case]:
    """The engine cases run by :func:`run_benchmarks` (``startup`` is not an engine case).

    ``scale`` multiplies every simulated time and the batch and large team sizes (for tests).

    Examples
    --------
    >>> [c.case for c in case_specs(quick=True)]
    ['single', 'single+latency+loss', 'batch', 'large-1k', 'large-10k']
    >>> case_specs(cases=("batch",), scale=0.01)
    [Case(case='batch', n_robots=5, batch=10, duration=0.6, log_every=100, comms={})]
    """
    if not scale > 0:
        raise ValueError(f"scale: got {scale!r}, expected a number > 0")
    p = _QUICK if quick else _FULL
    wanted = set(cases)
    unknown = wanted - set(CASES)
    if unknown:
        raise ValueError(f"cases: got {sorted(unknown)}, expected some of {list(CASES)}")
    single = _duration(p["single_s"] * scale)
    out: list[Case] = []
    if "single" in wanted:
        out.append(Case("single", 5, 1, single, 1))
    if "single+latency+loss" in wanted:
        out.append(Case("single+latency+loss", 5, 1, single, 1,
                        dict(LATENCY_LOSS)))  # fmt: skip
    if "batch" in wanted:
        teams = max(2, round(p["batch"] * scale))
        out.append(Case("batch", 5, teams, _duration(p["batch_s"] * scale), 100))
    if "large" in wanted:
        for n, seconds in p["large"]:
            size = max(10, round(n * scale))
            out.append(Case(f"large-{_size_label(size)}", size, 1,
                            _duration(seconds * scale), 10))  # fmt: skip
    return out


# --- building the engine's inputs the way the simulator does -----------------------------------


def _scenario_data(case: Case, law: str, seed: int) -> dict[str, Any]:
    from formationlab.catalogue import scenario_data

    data = scenario_data(BASE_SCENARIO)
    data["name"] = f"bench-{case.case}"
    data["law"] = {"name": law}
    data["robots"] = {**data["robots"], "count": case.n_robots}
    data["integration"] = {
        **data.get("integration", {}),
        "duration": case.duration,
        "log_every": case.log_every,
    }
    if case.comms:
        data["comms"] = {**data.get("comms", {}), **case.comms}
    data["seed"] = seed
    return data


_SHARED = ("nbr_ptr", "nbr_idx", "frames")  # the other arrays of EngineInputs are per team


def engine_inputs(case: Case, law: str, distinct: int = 16) -> Any:
    """``EngineInputs`` for ``case`` with ``law``, built by the simulator's own code.

    ``min(batch, distinct)`` scenarios (different seeds, so the teams start differently) go
    through ``simulation.prepare`` and ``simulation.engine_inputs``; a larger batch repeats
    them cyclically along the team axis, each copy with its own random seed. (Preparing 1 000
    scenarios one by one takes half a minute and changes nothing in the kernel's work.)

    Examples
    --------
    >>> case = Case("batch", n_robots=5, batch=4, duration=0.1, log_every=1)
    >>> inputs = engine_inputs(case, "coupled", distinct=2)  # 2 teams prepared, repeated twice
    >>> inputs.state.shape[:2], inputs.n_ticks
    ((4, 5), 10)
    """
    from formationlab.layout import TI_SEED
    from formationlab.simulation import engine_inputs as build
    from formationlab.simulation import prepare, to_scenario

    m = min(case.batch, distinct)
    teams = [prepare(to_scenario(_scenario_data(case, law, seed))) for seed in range(m)]
    inp = build(teams)
    if case.batch == m:
        return inp
    pick = np.arange(case.batch) % m
    tiled = {
        f.name: getattr(inp, f.name)[pick]
        for f in dataclasses.fields(inp)
        if f.name not in _SHARED and isinstance(getattr(inp, f.name), np.ndarray)
    }
    tiled["team_int"][:, TI_SEED] += np.arange(case.batch) // m  # own random stream
    return dataclasses.replace(inp, **tiled)


# --- measuring ---------------------------------------------------------------------------------


@dataclass
class _Timing:
    wall_s: float = math.inf
    cpu_s: float = math.nan
    preempted: int = 0
    repeats: int = 0
    diverged: int = 0


def _involuntary_switches() -> int:
    try:
        import resource
    except ImportError:  # not on Windows
        return 0
    return resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw


def _best_time(run: Callable[[], Any], budget_s: float, max_repeats: int) -> _Timing:
    """Best wall time of ``run()`` (already warmed up), with that run's CPU time and
    involuntary context switches (a sign that other processes took the cores); ``run``
    returns the number of diverged teams."""
    best = _Timing()
    spent = 0.0
    while best.repeats < max_repeats and (best.repeats == 0 or spent < budget_s):
        switches = _involuntary_switches()
        cpu = time.process_time()
        t0 = time.perf_counter()
        best.diverged = run()
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu
        switches = _involuntary_switches() - switches
        if wall < best.wall_s:
            best.wall_s, best.cpu_s, best.preempted = wall, cpu, switches
        spent += wall
        best.repeats += 1
    return best


def _time_engine(inp: Any, budget_s: float, max_repeats: int) -> _Timing:
    """:func:`_best_time` of ``run_engine(inp)`` after a short warm-up run."""
    from formationlab.engine import run_engine

    run_engine(dataclasses.replace(inp, n_ticks=min(inp.n_ticks, WARMUP_TICKS)))
    # the log is freed before the next run: only the diverged count is kept
    return _best_time(lambda: int(np.count_nonzero(run_engine(inp).diverged)), budget_s,
                      max_repeats)  # fmt: skip


def _throughput(case: Case, inp: Any, timing: _Timing) -> dict[str, Any]:
    """The figures every timed row has: steps, robot-steps and simulated robot-seconds per
    second of ``inp`` run in ``timing.wall_s``."""
    wall = timing.wall_s
    n_steps = inp.n_ticks * inp.steps_per_tick
    robot_steps = n_steps * case.n_robots * case.batch
    return {
        "n_robots": case.n_robots,
        "batch": case.batch,
        "steps_per_s": n_steps / wall,
        "robot_steps_per_s": robot_steps / wall,
        "ns_per_robot_step": 1e9 * wall / robot_steps,
        # what a user waits for: simulated robot-seconds per wall second, at this accuracy
        "sim_robot_seconds_per_s": robot_steps * inp.dt / wall,
        "n_steps": n_steps,
        "sim_time_s": n_steps * inp.dt,
        "wall_s": wall,
        "cpu_s": timing.cpu_s,
        "preempted": timing.preempted,
        "repeats": timing.repeats,
        "dt_s": inp.dt,
        "control_period_s": inp.dt * inp.steps_per_tick,
    }


#: The accuracy run: at most this many robots, for at most this long [s].
ACCURACY_ROBOTS, ACCURACY_S = 100, 10.0


def position_error(case: Case, law: str) -> float:
    """The largest hand-point position error [m] of the case's integration: its scenario
    (one team, at most :data:`ACCURACY_ROBOTS` robots for at most :data:`ACCURACY_S`) against a
    converged reference — the same run integrated by RK4 at a ten times shorter ``dt`` (same
    control period and latencies; RK4 at 0.1 ms is converged to rounding) — over every
    logged row: the accuracy a throughput figure is quoted at."""
    from formationlab.layout import LOG_COLUMNS
    from formationlab.simulation import simulate_batch, to_scenario

    short = dataclasses.replace(
        case, n_robots=min(case.n_robots, ACCURACY_ROBOTS), batch=1, log_every=1,
        duration=min(case.duration, ACCURACY_S),
    )  # fmt: skip
    sc = to_scenario(_scenario_data(short, law, 0))
    reference = {"integration.dt": sc.integration.dt / 10}
    if "integrator" in type(sc.model.params()).model_fields:
        reference["model.integrator"] = "rk4"
    coarse, ref = simulate_batch([sc, sc.with_overrides(reference)])
    cols = [LOG_COLUMNS.index("hx"), LOG_COLUMNS.index("hy")]
    rows = min(len(coarse.log), len(ref.log))
    diff = coarse.log[:rows, :, cols] - ref.log[:rows, :, cols]
    return float(np.max(np.hypot(diff[..., 0], diff[..., 1])))


def _engine_row(case: Case, law: str, budget_s: float, max_repeats: int) -> dict[str, Any]:
    import numba

    from formationlab.engine import kernel_for, start_carry

    inp = engine_inputs(case, law)
    timing = _time_engine(inp, budget_s, max_repeats)
    return {
        "case": case.case,
        "law": law,
        **_throughput(case, inp, timing),
        "max_position_error_m": position_error(case, law),
        "log_every": inp.log_every,
        "log_rows": inp.n_rows,
        "threads": min(case.batch, numba.get_num_threads()),
        "options": ", ".join(f"{k}={v:g}" for k, v in case.comms.items()),
        # which kernel ran the case: lanes, solo or general (engine.kernel_for)
        "kernel": kernel_for(inp, start_carry(inp)),
        "diverged": timing.diverged,
    }


def _limit_row(case: Case, budget_s: float, max_repeats: int) -> dict[str, Any]:
    """The hand-written limit kernel (:mod:`formationlab.limit_kernel`) on ``case``'s batch
    with the coupled law: the same arithmetic without the engine's features."""
    from formationlab.limit_kernel import LimitRun

    inp = engine_inputs(case, "coupled")
    kernel = LimitRun(inp)
    LimitRun(dataclasses.replace(inp, n_ticks=min(inp.n_ticks, WARMUP_TICKS))).run()  # warm-up

    def run() -> int:
        kernel.run()
        return 0  # it has no divergence check

    timing = _best_time(run, budget_s, max_repeats)
    return {
        "case": f"limit-{case.case}",
        "law": "coupled",
        **_throughput(case, inp, timing),
        "max_position_error_m": None,
        "log_every": None,
        "options": "",
    }


def _with_limit_ratios(rows: list[dict[str, Any]]) -> None:
    """``of_limit`` on the coupled engine rows: their robot-s/s over the limit kernel's on the
    same case, measured in the same run (a ratio survives a noisy, shared machine)."""
    limits = {r["case"][len("limit-") :]: r for r in rows if r["case"].startswith("limit-")}
    for row in rows:
        limit = limits.get(row["case"])
        if limit is not None and row["law"] == "coupled":
            row["of_limit"] = row["sim_robot_seconds_per_s"] / limit["sim_robot_seconds_per_s"]


def _startup_row(repeats: int) -> dict[str, Any]:
    """Best of ``repeats`` fresh processes: spawn → first simulation result."""
    best: dict[str, float] | None = None
    for _ in range(repeats):
        spawn = time.time()
        proc = subprocess.run(
            [sys.executable, "-c", _STARTUP_CODE],
            capture_output=True,
            text=True,
            check=False,
        )
        done = time.time()
        if proc.returncode != 0:
            raise RuntimeError(f"startup benchmark failed:\n{proc.stderr.strip()}")
        t0, t1, t2 = json.loads(proc.stdout)
        got = {
            "wall_s": t2 - spawn,
            "interpreter_s": t0 - spawn,
            "import_s": t1 - t0,
            "first_run_s": t2 - t1,
            "process_s": done - spawn,
        }
        if best is None or got["wall_s"] < best["wall_s"]:
            best = got
    assert best is not None
    return {
        "case": "startup",
        "law": "coupled",
        "n_robots": 3,
        "batch": 1,
        "steps_per_s": None,
        "robot_steps_per_s": None,
        "ns_per_robot_step": None,
        "sim_robot_seconds_per_s": None,
        "max_position_error_m": None,
        **best,
        "repeats": repeats,
        "options": "fresh process, kernel cache on disk; 0.1 s simulated",
        "bytecode_cached": _bytecode_cached(),
    }


def _recompile_row(repeats: int) -> dict[str, Any]:
    """What the live simulator pays per change: a scenario change → new kernel inputs.

    Medians over ``repeats`` changes of the built-in door crossing (60 s, plan, world): a gain
    (``law.kg``; only the gains are rebuilt), the simulated time (``integration.duration``; the
    time grid, reference and plan are rebuilt) and a fresh compilation of the same scenario.
    """
    import statistics

    from formationlab.catalogue import get_scenario
    from formationlab.compiled import compile_scenario
    from formationlab.simulation import engine_inputs

    base = get_scenario("door-crossing")
    base.compile()
    changes = {
        "gain_change_ms": lambda k: base.with_overrides({"law.kg": 1.0 + 0.01 * k}).compile(),
        "duration_change_ms": lambda k: base.with_overrides(
            {"integration.duration": 50.0 + 0.01 * k}
        ).compile(),
        "fresh_compile_ms": lambda k: compile_scenario(base),
    }
    # the three in turn at each repeat, so that a busy moment of the machine falls on all of
    # them alike (one after the other, a busy second could reverse their order)
    times: dict[str, list[float]] = {name: [] for name in changes}
    for k in range(repeats):
        for name, change in changes.items():
            t0 = time.perf_counter()
            engine_inputs([change(k)])
            times[name].append(time.perf_counter() - t0)

    return {
        "case": "recompile",
        "law": base.law.name,
        "n_robots": base.n_robots,
        "batch": 1,
        "steps_per_s": None,
        "robot_steps_per_s": None,
        "ns_per_robot_step": None,
        "sim_robot_seconds_per_s": None,
        "max_position_error_m": None,
        **{name: 1e3 * statistics.median(t) for name, t in times.items()},
        "repeats": repeats,
        "options": "door-crossing: with_overrides → compile → engine_inputs, median",
    }


def _bytecode_cached() -> bool:
    """Whether formationlab's own modules have compiled bytecode (``.pyc``) to start from."""
    import importlib.util

    import formationlab.engine

    return os.path.exists(importlib.util.cache_from_source(formationlab.engine.__file__))


def _progress_line(row: dict[str, Any]) -> str:
    if row["case"] == "recompile":
        return (
            f"{row['case']:<20} a gain change → kernel inputs {row['gain_change_ms']:.2f} ms, "
            f"a duration change {row['duration_change_ms']:.2f} ms, "
            f"a fresh compile {row['fresh_compile_ms']:.2f} ms"
        )
    if row["steps_per_s"] is None:
        return (
            f"{row['case']:<20} {row['wall_s']:.3f} s to the first result "
            f"(import {row['import_s']:.3f} s, run {row['first_run_s']:.3f} s)"
        )
    return (
        f"{row['case']:<19} {row['law']:<9} N={row['n_robots']:<6} B={row['batch']:<4} "
        f"{row['sim_robot_seconds_per_s']:8.3g} robot-s/s "
        f"{row['robot_steps_per_s']:8.3g} robot-steps/s "
        f"{row['ns_per_robot_step']:5.1f} ns ({row['wall_s']:.3f} s)"
    )


def run_benchmarks(
    quick: bool = False,
    progress: Any = None,
    *,
    scale: float = 1.0,
    cases: Iterable[str] = CASES,
    laws: Sequence[str] | None = None,
    startup_repeats: int | None = None,
) -> list[dict[str, Any]]:
    """Run the benchmark cases and return one row (a JSON-able dict) per (case, law).

    Parameters
    ----------
    quick : bool
        Shorter runs (10 s simulated, a batch of 200, large teams of 1 000 and 10 000).
    progress : rich Console or None
        Where to print one line per finished row (the CLI passes its stderr console).
    scale : float
        Factor on every simulated time and on the batch and large team sizes (tests use a
        small one).
    cases : iterable of str
        Which of :data:`CASES` to run.
    laws : sequence of str, optional
        Which laws to run every engine case with (default: every registered law).
    startup_repeats : int, optional
        Fresh processes for ``startup`` (best is kept); default 3, 2 with ``quick``.

    Examples
    --------
    One tiny case (0.1 % of the quick durations), the coupled law only:

    >>> rows = run_benchmarks(quick=True, scale=0.001, cases=("single",), laws=("coupled",))
    >>> [(r["case"], r["law"], r["n_robots"], r["n_steps"]) for r in rows]
    [('single', 'coupled', 5, 10)]
    >>> rows[0]["robot_steps_per_s"] > 0
    True
    """
    cases = tuple(cases)
    budget_s = 0.3 if quick else 1.0
    rows: list[dict[str, Any]] = []

    def emit(row: dict[str, Any]) -> None:
        rows.append(row)
        if progress is not None:
            progress.print(_progress_line(row), markup=False, highlight=False, soft_wrap=True)

    for case in case_specs(quick, scale, cases):
        for law in registered_laws() if laws is None else laws:
            emit(_engine_row(case, law, budget_s, MAX_REPEATS))
    if "limit" in cases:
        for case in case_specs(quick, scale, ("single", "batch")):
            emit(_limit_row(case, budget_s, MAX_REPEATS))
    _with_limit_ratios(rows)
    if "recompile" in cases:
        emit(_recompile_row(10 if quick else 30))
    if "startup" in cases:
        emit(_startup_row(startup_repeats or (2 if quick else 3)))
    return rows


def machine() -> dict[str, Any]:
    """The machine and versions a benchmark ran on (for ``docs/benchmarks.md``).

    Examples
    --------
    >>> info = machine()
    >>> sorted(info)
    ['cpu', 'cpus', 'numba', 'numba_threads', 'numpy', 'os', 'python']
    """
    import numba

    return {
        "cpu": _cpu_model(),
        "cpus": os.cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# --- the table -----------------------------------------------------------------------------------


def _si(value: Any) -> str:
    """3 significant digits with an SI suffix: 4.46M, 22.3M, 15.0k, 884; "—" for None."""
    if value is None or not math.isfinite(value):
        return "—"
    for factor, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(value) >= factor:
            return f"{value / factor:.3g}{suffix}"
    return f"{value:.3g}"


def _num(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return format(value, spec)


_COLUMNS: tuple[tuple[str, Callable[[dict[str, Any]], str]], ...] = (
    ("case", lambda r: str(r["case"])),
    ("law", lambda r: str(r["law"])),
    ("N×batch", lambda r: f"{r['n_robots']}×{r['batch']}"),
    ("kernel", lambda r: str(r.get("kernel") or "—")),  # lanes, solo or general (engine rows)
    ("sim\ns", lambda r: _num(r.get("sim_time_s"), "g")),
    ("wall\ns", lambda r: _num(r.get("wall_s"), ".3f")),
    ("steps\n/s", lambda r: _si(r["steps_per_s"])),
    ("robot-\nsteps/s", lambda r: _si(r["robot_steps_per_s"])),
    ("robot-s\n/s", lambda r: _si(r.get("sim_robot_seconds_per_s"))),
    ("position\nerror m", lambda r: _num(r.get("max_position_error_m"), ".1e")),
    ("ns per\nrobot-\nstep", lambda r: _num(r.get("ns_per_robot_step"), ".1f")),
    ("of\nlimit", lambda r: _num(r.get("of_limit"), ".2f")),
)


def format_table(rows: Sequence[dict[str, Any]]) -> Table:
    """The rows as a rich Table, one line per row ("—" where a figure does not apply).

    Throughputs are given with SI suffixes (22.3M = 2.23 × 10⁷); the JSON has the exact
    numbers and the other fields (``log_every``, ``cpu_s``, ``preempted`` …).

    Examples
    --------
    >>> rows = [{"case": "single", "law": "coupled", "n_robots": 5, "batch": 1,
    ...          "steps_per_s": 2.23e7, "robot_steps_per_s": 1.1e8}]
    >>> table = format_table(rows)
    >>> table.row_count, table.columns[0].header
    (1, 'case')
    """
    table = Table(
        title="formationlab bench",
        box=box.SIMPLE_HEAD,
        header_style="bold",
        pad_edge=False,
        collapse_padding=True,
    )
    for title, _ in _COLUMNS:
        text = title in ("case", "law", "kernel")
        table.add_column(title, justify="left" if text else "right", no_wrap=True)
    for row in rows:
        table.add_row(*(get(row) for _, get in _COLUMNS))
    return table
