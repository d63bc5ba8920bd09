"""The ``formationlab`` command line: a thin shell over scenarios, the simulator and results.

Exit status: 0 success, 1 a run diverged or collided (its files are still written) or
``tune`` found no stable setting, 2 bad input (one line on stderr, no traceback, no output
files).

Output folders (``--out``) are checked, created and locked before any simulation, and written
as one transaction (:mod:`formationlab.rundir`). ``--set`` keys take list items as ``walls.1``
or ``walls[1]`` (1-based, as error messages print them).
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Annotated, Any

import typer
import yaml
from rich.console import Console
from rich.table import Table

from formationlab.errors import ConfigError, FormationLabError
from formationlab.rundir import OUTPUT_FILES, OutputFile, RunDir
from formationlab.yamlio import YAMLSyntaxError, key_path, load_text

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Decentralized formation control of multi-robot teams: simulate, compare, analyse.",
    pretty_exceptions_enable=False,
)
#: Files of an output folder that ``run`` owns: the files of any run, and ``run --mcap``'s
#: (:data:`formationlab.foxglove.MCAP_FILE`, not imported here: the command line starts fast).
_RUN_FILES = OUTPUT_FILES | {"run.mcap"}
_out = Console(emoji=False)  # ":b:" in "a:b:n" is text, not an emoji
_err = Console(stderr=True, emoji=False)


def _fail(exc: Exception) -> None:
    _err.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``["law.kg=2", "world.walls[1].doors[1].width=3"]`` → ``{"law.kg": 2,
    "world.walls.1.doors.1.width": 3}``: values are YAML (:func:`formationlab.yamlio.load_text`),
    list items 1-based as ``walls.1`` or ``walls[1]``.

    Examples
    --------
    >>> parse_sets(["law.kg=2", "world.walls[1].doors[1].width=3", "comms.order=sequential"])
    {'law.kg': 2, 'world.walls.1.doors.1.width': 3, 'comms.order': 'sequential'}
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", item, "key.path=value")
        path = key_path(key)
        try:
            out[path] = load_text(text, source=f"--set {key.strip()}")
        except YAMLSyntaxError:
            raise ConfigError(f"--set {key.strip()}", text, "a YAML value") from None
    return out


def _load(scenario: str, sets: list[str] | None):
    """A built-in name or file, with ``--set`` overrides applied."""
    from formationlab.simulation import to_scenario

    sc = to_scenario(scenario)
    overrides = parse_sets(sets or [])
    return sc.with_overrides(overrides) if overrides else sc


def _metrics_table(team: dict[str, Any], title: str) -> Table:
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in team.items():
        table.add_row(key, _cell(value))
    return table


def _stages(enabled: bool):
    """A transient rich spinner with the current stage on stderr (nothing when disabled or when
    stderr is not a terminal)."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=_err,
        transient=True,
        disable=not (enabled and _err.is_terminal),
    )


#: Seconds between two plain progress lines when stderr is not a terminal.
PLAIN_EVERY = 10.0


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class _Counter:
    """Progress of a long job, ``counter(done, total)``: on a terminal a transient rich bar
    with done/total and the time left; otherwise a plain line such as ``compare: 12/40 runs,
    ETA 3 s`` at most every :data:`PLAIN_EVERY` seconds, and a last line when any was printed.
    """

    def __init__(self, label: str, description: str, unit: str, enabled: bool = True):
        self.label, self.description, self.unit = label, description, unit
        self.enabled = enabled
        self._bar: Any = None
        self._task: Any = None
        self._start = self._last = 0.0
        self._printed = False
        self._done = self._total = 0
        self._base: tuple[float, int] | None = None

    def __enter__(self) -> _Counter:
        self._start = self._last = time.monotonic()
        if self.enabled and _err.is_terminal:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                SpinnerColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                MofNCompleteColumn(), TextColumn(self.unit), TextColumn("{task.fields[rate]}"),
                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=_err,
                transient=True,
            )  # fmt: skip
            self._bar.start()
            self._task = self._bar.add_task(self.description, total=None, rate="")
        return self

    def _rate(self, done: int) -> str:
        """Units per second since the first update (a resumed job's earlier work not
        counted), as text; empty until there is one."""
        now = time.monotonic()
        if self._base is None:
            self._base = (now, done)
            return ""
        start, first = self._base
        if done <= first or now <= start:
            return ""
        return f"{(done - first) / (now - start):.3g} {self.unit}/s"

    def __call__(self, done: int, total: int) -> None:
        self._done, self._total = done, total
        rate = self._rate(done)
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total, rate=rate, refresh=True)
            return
        now = time.monotonic()
        if not self.enabled or done <= 0 or done >= total or now - self._last < PLAIN_EVERY:
            return
        eta = (now - self._start) / done * (total - done)
        speed = f", {rate}" if rate else ""
        self._line(f"{self.label}: {done}/{total} {self.unit}{speed}, ETA {_duration(eta)}")
        self._last = now

    def _line(self, text: str) -> None:
        _err.print(text, markup=False, highlight=False, soft_wrap=True)
        self._printed = True

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()
        elif self._printed and exc[0] is None:
            took = _duration(time.monotonic() - self._start)
            self._line(f"{self.label}: {self._done}/{self._total} {self.unit} in {took}")


def _write_error(exc: OSError, out: object) -> ConfigError:
    """An OSError while writing the output, as the one-line error of --out."""
    return ConfigError("--out", str(out), "a writable output path", exc.strerror or str(exc))


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    out: Annotated[str | None, typer.Option("--out", help="output directory")] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="override, e.g. --set law.kg=2 or world.walls[1].length=5"),
    ] = None,
    animate: Annotated[
        str | None, typer.Option("--animate", help="also write animation.gif or .mp4: gif|mp4")
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="PNG plots + report")] = True,
    mcap: Annotated[
        bool, typer.Option("--mcap", help="also write run.mcap for Foxglove (docs/foxglove.md)")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no table, no progress")] = False,
) -> None:
    """Run a scenario; write trajectory.parquet, metrics.json, scenario.yaml, plots, report.html."""
    from formationlab.simulation import simulate

    directory: Any = out
    try:
        if animate not in (None, "gif", "mp4"):
            raise ConfigError("--animate", animate, "gif or mp4")
        if mcap:
            from formationlab.foxglove import require_sdk

            require_sdk("--mcap")  # before anything runs
        sc = _load(scenario, set_)
        directory = Path("runs") / sc.name if out is None else out
        # the folder is checked, created and locked before the simulation runs; a run.mcap of
        # an earlier run is removed when this one writes none
        with (
            RunDir(directory, field="--out", replaces=_RUN_FILES) as folder,
            _stages(not quiet) as progress,
        ):
            task = progress.add_task(f"simulating {sc.name}", total=None)
            result = simulate(sc)
            progress.update(task, description="writing results")
            staging = folder.path
            result.write_files(staging)
            if mcap:
                from formationlab.foxglove import MCAP_FILE, write_mcap

                progress.update(task, description=f"writing {MCAP_FILE}")
                write_mcap(result, staging / MCAP_FILE)
            if plots:
                from formationlab.viz.report import save_figures, write_report

                progress.update(task, description="drawing plots")
                images = save_figures(result, staging)
                if animate:
                    from formationlab.viz.animation import animate as make_animation

                    progress.update(task, description=f"rendering animation.{animate}")
                    images["animation"] = make_animation(
                        result, staging / f"animation.{animate}", max_frames=120
                    )
                progress.update(task, description="writing report.html")
                write_report(result, staging, images)
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, directory))
        return
    team = result.metrics()["team"]
    if not quiet:
        _out.print(_metrics_table(team, f"{sc.name} — {sc.law.name} law"))
    _out.print(f"wrote {directory}", highlight=False)
    if plots:
        _out.print(f"report: {Path(directory) / 'report.html'}", highlight=False)
    if mcap:
        _out.print(f"mcap: {Path(directory) / 'run.mcap'}", highlight=False, soft_wrap=True)
    bad = team["diverged"] or team["collisions"] > 0 or team.get("world_collisions", 0) > 0
    raise typer.Exit(1 if bad else 0)


@app.command()
def plan(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object: the report")] = False,
    plot: Annotated[
        str | None, typer.Option("--plot", help="also draw the route and switches to this PNG")
    ] = None,
) -> None:
    """Print a scenario's route, formation switches and the clearances expected on the
    reference, without simulating. A scenario with motion kind goal and plan: auto is planned
    (docs/planning.md); any other has its plan replayed on its reference."""
    from formationlab.autoplan import review

    try:
        sc = _load(scenario, set_)
        report = review(sc)
        if plot:
            import matplotlib

            matplotlib.use("Agg")
            ax = report.plot()
            ax.figure.savefig(plot, dpi=120, bbox_inches="tight")
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(ConfigError("--plot", plot, "a writable PNG path", exc.strerror or str(exc)))
        return
    if as_json:
        sys.stdout.write(json.dumps({"scenario": sc.name, **report.to_dict()}, indent=2) + "\n")
        return
    exp = report.expected
    auto = sc.motion.autoplan is not None
    _out.print(
        f"{sc.name}: {'planned automatically' if auto else 'hand-made plan'}, path "
        f"{exp['path_length_m']:.1f} m in {exp['path_duration_s']:.1f} s",
        highlight=False,
    )
    if report.route:
        points = " → ".join(f"({x:.1f}, {y:.1f})" for x, y in [report.start[:2], *report.route])
        _out.print(f"route: {points}, corner ramps {report.corner_length:.2f} m",
                   highlight=False, soft_wrap=True)  # fmt: skip
    table = Table(title="switches", header_style="bold")
    for col in ("#", "trigger", "formation", "morph [s]", "fires at [s]"):
        table.add_column(col)
    for k, sw in enumerate(report.switches):
        trig = sw["trigger"]
        when = (f"t ≥ {trig['at']:g} s" if trig["kind"] == "time" else
                f"{trig['kind']} {trig['feature']} {trig['distance']:g} m, robots "
                f"{','.join(map(str, trig['robots']))}")  # fmt: skip
        form = {k2: v for k2, v in sw["formation"].items() if k2 != "offsets"}
        if "offsets" in sw["formation"]:
            form["offsets"] = "…"
        fired = exp["fired_at_s"][k] if k < len(exp["fired_at_s"]) else None
        table.add_row(str(k + 1), when, _cell(form), f"{sw['transition']:g}",
                      "never" if fired is None else f"{fired:g}")  # fmt: skip
    _out.print(table)
    if report.decisions:
        why = Table(title="why", header_style="bold")
        for col in ("feature", "decision", "reason"):
            why.add_column(col)
        for d in report.decisions:
            why.add_row(d["feature"], d["decision"], d["reason"])
        _out.print(why)
    clear = Table(title="expected clearances (reference, perfect tracking)", header_style="bold")
    clear.add_column("of")
    clear.add_column("metres", justify="right")
    clear.add_row("least, to the world", _cell(exp["min_clearance_m"]))
    clear.add_row("least, between robots' discs", _cell(exp["min_separation_m"]))
    for name, value in exp["per_feature_m"].items():
        clear.add_row(f"  {name}", _cell(value))
    clear.add_row("time in a deformed shape [s]", _cell(exp["deformed_s"]))
    _out.print(clear)
    if plot:
        _out.print(f"wrote {plot}", highlight=False)


@app.command()
def export(
    run_dir: Annotated[str, typer.Argument(help="a run folder (formationlab run --out)")],
    to: Annotated[str, typer.Option("--to", help="the format: mcap (Foxglove)")] = "mcap",
    out: Annotated[
        str | None, typer.Option("--out", help="the file to write [RUN_DIR/run.mcap]")
    ] = None,
    every: Annotated[int, typer.Option("--every", help="write one logged row in K [1]")] = 1,
) -> None:
    """Export a run folder to one file: --to mcap writes an MCAP file for Foxglove (the world,
    the robots' frames and discs, the formation, the plan's switches as log messages, the errors
    and inputs as time series; see docs/foxglove.md). Written to a temporary file that replaces
    the output only when complete."""
    from formationlab.foxglove import export_run

    try:
        summary = export_run(run_dir, out, to=to, every=every,
                             fields=("RUN_DIR", "--out", "--to", "--every"))  # fmt: skip
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, out if out is not None else run_dir))
        return
    _out.print(
        f"wrote {summary.path} ({summary.total} messages on {len(summary.messages)} topics, "
        f"{summary.size / 1e6:.3g} MB) in {summary.seconds:.2g} s",
        highlight=False,
        soft_wrap=True,
    )


@app.command()
def sweep(
    scenario: Annotated[
        str, typer.Argument(help="built-in scenario name, scenario YAML or sweep file")
    ],
    grid: Annotated[
        list[str] | None, typer.Option("--grid", help="key=a:b:n or key=v1,v2,… (repeat)")
    ] = None,
    random: Annotated[
        list[str] | None, typer.Option("--random", help="key=lo:hi or key=log:lo:hi (repeat)")
    ] = None,
    samples: Annotated[
        int | None, typer.Option("--samples", help="points of the random axes")
    ] = None,
    sampling: Annotated[
        str | None, typer.Option("--sampling", help="random, latin (hypercube) or sobol")
    ] = None,
    seeds: Annotated[int | None, typer.Option("--seeds", help="seeds per setting [1]")] = None,
    out: Annotated[str | None, typer.Option("--out", help="output directory")] = None,
    shard_size: Annotated[
        int | None,
        typer.Option("--shard-size", help="runs per shard (one kernel call, one file) [256]"),
    ] = None,
    predict: Annotated[
        str | None,
        typer.Option("--predict", help="none, verdict (per setting) or bounds (also T*, τ*)"),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="a dask.distributed scheduler (tcp://host:8786)"),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="run on a local Dask cluster of N workers")
    ] = None,
    keep: Annotated[
        str | None,
        typer.Option(
            "--keep",
            help="none (the table only), summary (also DIR/summary.html) or every=K (also each "
            "run's trajectory, one logged row in K, in DIR/trajectories/) [summary]",
        ),
    ] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="base override")] = None,
) -> None:
    """Run a grid (and random samples) of settings × seeds in shards into a Parquet dataset
    DIR/runs/part-*.parquet and DIR/summary.html (--keep none: the table only; --keep every=K:
    also the trajectories); rerunning skips the shards already written. SCENARIO may be a
    sweep file (base, axes, seeds, …; DIR/sweep.yaml is one): the options then add axes or
    replace its settings.

    Exits 1 when a shard failed twice (recorded in DIR/failed/; the others are written)."""
    from formationlab.sweep import (
        is_sweep_file,
        parse_axis,
        parse_keep,
        plan_runs,
        read_sweep_file,
        read_table,
        trajectory_folder,
    )
    from formationlab.sweep import sweep as run_sweep
    from formationlab.yamlio import load_file

    directory: Any = out
    try:
        given: dict[str, Any] = {}
        axes = []
        path = Path(scenario)
        data = load_file(path) if path.suffix in (".yaml", ".yml") and path.is_file() else None
        if is_sweep_file(data):
            spec = read_sweep_file(data, source=str(path))
            sc = spec.base.with_overrides(parse_sets(set_ or [])) if set_ else spec.base
            axes, given = list(spec.axes), dict(spec.settings)
        else:
            sc = _load(scenario, set_)
        axes += [parse_axis(g, "--grid") for g in grid or []]
        axes += [parse_axis(r, "--random") for r in random or []]
        options = {"seeds": seeds, "samples": samples, "sampling": sampling,
                   "shard_size": shard_size, "predict": predict, "keep": keep}  # fmt: skip
        defaults = {"seeds": 1, "samples": 0, "sampling": "random", "shard_size": 256,
                    "predict": "verdict", "keep": "summary"}  # fmt: skip
        chosen = {k: v if v is not None else given.get(k, defaults[k]) for k, v in options.items()}
        if not axes and chosen["seeds"] < 2:  # a Monte Carlo over seeds needs no axis
            raise ConfigError(
                "--grid", None, "at least one --grid or --random axis, or --seeds ≥ 2"
            )
        chosen["keep"] = parse_keep(chosen["keep"], "--keep")  # before anything runs
        total = len(plan_runs(sc, axes, chosen["seeds"], chosen["samples"], chosen["sampling"]))
        directory = Path("runs") / f"{sc.name}-sweep" if out is None else out
        counter = _Counter("sweep", f"sweeping {sc.name}: {total} runs", "runs")
        with counter:
            result = run_sweep(sc, axes, directory, **chosen, progress=counter,
                               scheduler=scheduler, workers=workers)  # fmt: skip
        table = read_table(result.directory)
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, directory))
        return
    diverged = sum(bool(v) for v in table.column("diverged").to_pylist())
    _out.print(
        f"{result.runs} runs ({result.shards_run} shards run, {result.shards_reused} reused"
        f"{f', {len(result.failed)} failed' if result.failed else ''}); {diverged} diverged",
        highlight=False,
    )
    _out.print(f"table: {result.directory / 'runs'}", highlight=False)
    if result.keep.summary:
        _out.print(f"summary: {result.directory / 'summary.html'}", highlight=False)
    if result.keep.every is not None:
        folder = trajectory_folder(result.directory, result.keep.every)
        _out.print(f"trajectories: {folder}", highlight=False)
    for key, error in result.failed.items():
        _err.print(f"shard {key} failed: {error}", markup=False, highlight=False)
    raise typer.Exit(1 if result.failed else 0)


@app.command()
def compare(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    vary: Annotated[
        list[str], typer.Option("--vary", help="key=v1,v2,… or key=a:b:n (repeat for a grid)")
    ],
    out: Annotated[str | None, typer.Option("--out", help="output directory")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="base override")] = None,
) -> None:
    """Run a grid of settings as one batch; write compare.csv, overlaid plots, report.html.

    Exits 1 when any run diverged or collided (the files are still written)."""
    from formationlab.compare import compare as run_compare
    from formationlab.compare import grid_size, parse_vary

    directory: Any = out
    try:
        sc = _load(scenario, None)
        fixed = parse_sets(set_ or [])
        sc.with_overrides(fixed)  # a bad --set is refused before the grid is read
        grid = parse_vary(vary)
        directory = Path("runs") / f"{sc.name}-compare" if out is None else out
        runs = grid_size(grid)
        counter = _Counter("compare", f"running {sc.name}: {runs} settings", "runs")
        with RunDir(directory, field="--out") as folder:
            with counter:
                # --set reaches every row, also the rows that change the law
                comparison = run_compare(sc, grid, progress=counter, fixed=fixed)
            with _stages(True) as progress:
                progress.add_task("writing compare.csv, plots and report.html", total=None)
                comparison.write_files(folder.path)
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, directory))
        return
    table = Table(title=f"{sc.name}: {len(comparison.overrides)} runs", header_style="bold")
    for col in ("setting", "final_error_m", "settling_time_s", "max_error_m", "diverged"):
        table.add_column(col)
    for label, row in zip(comparison.labels, comparison.rows(), strict=True):
        table.add_row(label, *(_cell(row[k]) for k in ("final_error_m", "settling_time_s",
                                                       "max_error_m", "diverged")))  # fmt: skip
    _out.print(table)
    _out.print(f"report: {Path(directory) / 'report.html'}", highlight=False)
    raise typer.Exit(1 if comparison.any_failed else 0)


@app.command()
def reproduce(
    out: Annotated[str, typer.Option("--out", help="output directory")] = "runs/reproduce",
    seeds: Annotated[int, typer.Option("--seeds", help="seeds per cell (2 to 100)")] = 3,
    quick: Annotated[
        bool, typer.Option("--quick", help="two seeds (the fewest an interval needs)")
    ] = False,
) -> None:
    """Reproduce the paper's Results and Conclusion: each claim, quoted, against what we
    measure in both forms of the laws, with intervals over seeds and one verdict rule."""
    from formationlab.reproduce import CLAIMS, check_seeds
    from formationlab.reproduce import reproduce as run_reproduce

    try:
        check_seeds(seeds, "--seeds")
        # the folder is checked, created and locked before the simulations run
        with RunDir(out, field="--out") as folder, _stages(True) as progress:
            task = progress.add_task("reproducing the paper", total=None)
            rep = run_reproduce(
                seeds=2 if quick else seeds,
                progress=lambda text: progress.update(task, description=text),
            )
            progress.update(task, description="writing the report")
            rep.write_files(folder.path)
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, out))
        return
    table = Table(title="the paper's claims", header_style="bold", show_lines=True)
    for col in ("id", "claim", *rep.forms):
        table.add_column(col, overflow="fold")
    for claim in CLAIMS:
        table.add_row(claim.id, claim.sentence, *(
            " — ".join(filter(None, rep.verdicts[(claim.id, form)])) for form in rep.forms
        ))  # fmt: skip
    _out.print(table)
    _out.print(f"report: {Path(out) / 'report.html'}", highlight=False)


def _cell(value: Any) -> str:
    if value is None:
        return "—"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


@app.command()
def explain(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="one JSON object (see docs)")] = False,
    roa: Annotated[
        bool | None,
        typer.Option(
            "--roa/--no-roa",
            help="estimate how large an initial error converges (simulated; default: near a bound)",
        ),
    ] = None,
) -> None:
    """Predict (linear model) whether a setting converges, oscillates or diverges, and why;
    the critical control period T* and latency τ*, the margins, the factor responsible."""
    from formationlab.analysis import closed_form, explanation, predict

    try:
        sc = _load(scenario, set_)
        prediction = predict(sc)
        suspects = prediction.suspects()
        facts = explanation(sc, prediction, suspects, region=roa)
    except FormationLabError as exc:
        _fail(exc)
        return
    if as_json:
        typer.echo(json.dumps(facts, indent=2, ensure_ascii=False))
        return
    typer.echo(prediction.explain(suspects))
    if facts["mean_square"] is not None:
        typer.echo(_mean_square_text(facts["mean_square"]))
    limits = facts["saturation"]
    if limits is not None:
        typer.echo(
            "actuators (linear response to the initial error): |F| up to "
            f"{limits['force_peak_N']:.3g} N, |τ| up to {limits['torque_peak_Nm']:.3g} N·m"
            + (f"; the limits bind from {100 * limits['linear_up_to']:.3g} % of this error"
               if limits["binds"] else "; no limit binds" if limits["linear_up_to"] else "")
        )  # fmt: skip
    typer.echo(
        "critical values (linear model, on the engine's dt grid): "
        + _critical("T*", facts["critical_control_period_s"], "no control period converges")
        + ", "
        + _critical("τ*", facts["critical_latency_s"], "no latency converges")
        + " (own and neighbour latency scaled together)"
    )
    modes = facts["margins"]["modes"]
    if modes:
        typer.echo(
            "per mode (Laplacian eigenvalue: own T*, τ*, gain margin): "
            + "; ".join(
                f"{m['laplacian_eigenvalue']:.3g}: {_seconds(m['critical_control_period_s'])}, "
                f"{_seconds(m['critical_latency_s'])}, ×{_seconds(m['gain_margin'], '')}"
                for m in modes
            )
        )
    if facts["responsible"]:
        typer.echo(f"responsible: {facts['responsible']}")
    for warning in facts["warnings"]:
        typer.echo(f"warning: {warning}")
    region = facts["region_of_attraction"]
    if region is not None:
        reach = region["initial_error_m"]
        typer.echo(
            "region of attraction (simulated along one pattern of initial errors): "
            + ("even the smallest tried does not converge" if reach is None else
               f"an initial formation error up to {reach:.3g} m converges"
               + (" (all tried)" if region["lower_bound"] else
                  f", larger fails (tried up to {region['tested_up_to_m']:.3g} m)"))
        )  # fmt: skip
    typer.echo("linearized about: " + facts["operating_point"]["description"])
    compiled = sc.compile()
    bounds = closed_form(compiled) if facts["margins"]["closed_form_modes"] else None
    if bounds is not None:
        g = compiled.timing
        latency = max(g.latency_own, g.latency_neighbour)
        typer.echo(
            "closed form (modes, continuous time: a sampled controller loses about T/2 of "
            "the delay margin): " + bounds.explain(g.control_period, latency)
        )


def _mean_square_text(ms: dict) -> str:
    """The mean-square stability under packet loss, in words."""
    head = f"under {ms['loss']:g} packet loss (mean square): "
    if ms["stable"] is None:
        return head + f"not computed — {ms['why_not']}"
    rate = ms["decay_rate_per_s"]
    how = (f"stable, the error's RMS decays ×1/e every {1 / rate:.3g} s" if ms["stable"] else
           f"unstable, the error's RMS grows ×e every {-1 / rate:.3g} s" if rate < 0 else
           "marginal")  # fmt: skip
    crit = ms["critical_loss"]
    where = (
        "no loss below 1 makes it unstable" if crit is None else
        "not even without loss" if crit == 0 else
        f"it is lost from a loss of {crit:g}"
    )  # fmt: skip
    return head + f"{how}; {where}"


def _seconds(value: float | None, unit: str = " s") -> str:
    return "none below the cap" if value is None else f"{value:.3g}{unit}"


def _critical(name: str, value: float | None, none_converges: str) -> str:
    if value is None:
        return f"{name}: no bound below 10 s"
    return f"{name}: {none_converges}" if value == 0 else f"{name} = {value:g} s"


@app.command()
def tune(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override")] = None,
    gains: Annotated[str | None, typer.Option("--gains", help="e.g. kg,dg (default: all)")] = None,
    margin: Annotated[
        float, typer.Option("--margin", help="robust to period and latency × this, 1 to 10")
    ] = 1.5,
    low: Annotated[float, typer.Option("--min", help="lower bound of every gain")] = 0.05,
    high: Annotated[float, typer.Option("--max", help="upper bound of every gain")] = 10.0,
    out: Annotated[str | None, typer.Option("--out", help="write the tuned scenario")] = None,
) -> None:
    """Tune the gains for the fastest robust convergence (linear model), checked by simulation.

    Exits 1 when no stable setting is found (the result is still printed and written)."""
    from formationlab.analysis.tune import check_margin
    from formationlab.analysis.tune import tune as run_tune

    try:
        margin = check_margin(margin, field="--margin")
        if not 0 < low < high < float("inf"):
            raise ConfigError("--min/--max", (low, high), "0 < --min < --max < ∞")
        sc = _load(scenario, set_)
        names = [g.strip() for g in gains.split(",")] if gains else None
        # the output file's folder is checked, created and locked before the search runs
        target = OutputFile(out, field="--out") if out is not None else nullcontext()
        with target as written:
            with _Counter("tune", f"tuning {sc.name}", "steps") as counter:
                result = run_tune(
                    sc, gains=names, bounds=(low, high), margin=margin, progress=counter
                )
            if written is not None:
                text = yaml.safe_dump(result.tuned.resolved(), sort_keys=False)
                written.path.write_text(text, encoding="utf-8")
    except FormationLabError as exc:
        _fail(exc)
        return
    except OSError as exc:
        _fail(_write_error(exc, out))
        return
    typer.echo(result.summary())
    if out is not None:
        typer.echo(f"wrote {out}")
    raise typer.Exit(0 if result.stable else 1)


@app.command()
def scenarios() -> None:
    """List the built-in scenarios."""
    from formationlab.catalogue import get_scenario, scenario_names

    table = Table(show_header=True, header_style="bold")
    table.add_column("name")
    table.add_column("description")
    for name in scenario_names():
        table.add_row(name, get_scenario(name).description)
    _out.print(table)


@app.command()
def validate(files: Annotated[list[str], typer.Argument(help="scenario files or names")]) -> None:
    """Check scenario files; exit 2 at the first invalid one."""
    from formationlab.simulation import to_scenario

    for name in files:
        try:
            to_scenario(name)
        except FormationLabError as exc:
            _fail(exc)
        _out.print(f"{name}: ok", highlight=False)


@app.command()
def schema() -> None:
    """Print the JSON Schema of scenario files."""
    from formationlab.scenario import Scenario

    _out.print_json(json.dumps(Scenario.model_json_schema()))


@app.command()
def bench(
    quick: Annotated[bool, typer.Option("--quick", help="shorter runs")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON only")] = False,
) -> None:
    """Measure steps/s and robot-steps/s of the engine (see docs/benchmarks.md)."""
    from formationlab.bench import format_table, run_benchmarks

    rows = run_benchmarks(quick=quick, progress=None if as_json else _err)
    if as_json:
        sys.stdout.write(json.dumps(rows, indent=2) + "\n")
    else:
        _out.print(format_table(rows))


@app.command()
def dashboard(
    scenario: Annotated[
        str, typer.Argument(help="built-in scenario name or YAML file to open first")
    ] = "door-crossing",
    host: Annotated[str, typer.Option("--host", help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="port (0: any free one)")] = 5006,
    autoplay: Annotated[bool, typer.Option("--autoplay", help="play when a page opens")] = False,
    no_browser: Annotated[bool, typer.Option("--no-browser", help="do not open a browser")] = False,
    workdir: Annotated[
        Path | None, typer.Option("--workdir", help="the only folder pages write (downloads)")
    ] = None,
    foxglove: Annotated[
        bool,
        typer.Option("--foxglove", help="also stream to Foxglove (WebSocket on 127.0.0.1)"),
    ] = False,
    foxglove_port: Annotated[
        int, typer.Option("--foxglove-port", help="the Foxglove stream's port")
    ] = 8765,
) -> None:
    """Serve the live simulator in the browser: watch the team, change any parameter."""
    try:
        from formationlab.dashboard import is_loopback, serve
    except ImportError as exc:
        _fail(
            ConfigError(
                "dashboard", exc.name, "Panel installed", "pip install formationlab[dashboard]"
            )
        )
        return
    if not 0 <= port <= 65535:
        _fail(ConfigError("--port", port, "a port number from 0 to 65535"))
        return
    if foxglove:
        from formationlab.foxglove import require_sdk

        try:
            if not 0 <= foxglove_port <= 65535:
                raise ConfigError("--foxglove-port", foxglove_port, "a port number 0 to 65535")
            require_sdk("--foxglove")
        except ConfigError as exc:
            _fail(exc)
            return
    if not is_loopback(host):
        _err.print(
            f"warning: listening on {host}: anyone who can reach this machine on that network "
            "can open and drive the simulator",
            markup=False, highlight=False,
        )  # fmt: skip

    def ready(url: str) -> None:
        _out.print(f"formationlab dashboard: {url}", markup=False, highlight=False)
        sys.stdout.flush()

    try:
        serve(scenario, host=host, port=port, autoplay=autoplay, show=not no_browser,
              workdir=workdir, ready=ready,
              foxglove=foxglove_port if foxglove else None)  # fmt: skip
    except FormationLabError as exc:
        _fail(exc)
    except OSError as exc:
        _fail(ConfigError("--port", port, "a free port", exc.strerror))


def main() -> None:
    """Entry point of the ``formationlab`` script.

    Examples
    --------
    The script's exit status is the command's: 2 for bad input, after a one-line error on
    stderr.

    >>> from unittest import mock
    >>> with mock.patch("sys.argv", ["formationlab", "explain", "no-such-scenario"]):
    ...     main()
    Traceback (most recent call last):
    ...
    SystemExit: 2
    """
    try:
        app()
    except ConfigError as exc:  # raised outside a command (e.g. while parsing options)
        _err.print(f"error: {exc}", markup=False, highlight=False)
        sys.exit(2)
