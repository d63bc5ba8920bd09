"""The ``formationlab`` command line: a thin shell over scenarios, the simulator and results.

Exit status: 0 success, 1 the run diverged or collided (its files are still written), 2 bad
input (one line on stderr, no traceback, no output files).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
import yaml
from rich.console import Console
from rich.table import Table

from formationlab.errors import ConfigError, FormationLabError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Decentralized formation control of multi-robot teams: simulate, compare, analyse.",
    pretty_exceptions_enable=False,
)
_out = Console()
_err = Console(stderr=True)


def _fail(exc: Exception) -> None:
    _err.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``["law.kg=2", "comms.order=sequential"]`` → ``{"law.kg": 2, ...}`` (values are YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", item, "key.path=value")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError(f"--set {key}", text, "a YAML value") from None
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
    """A transient rich progress display on stderr (nothing when disabled)."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=_err,
        transient=True,
        disable=not enabled,
    )


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    out: Annotated[Path | None, typer.Option("--out", help="output directory")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="override, e.g. --set law.kg=2")
    ] = None,
    animate: Annotated[
        str | None, typer.Option("--animate", help="also write animation.gif or .mp4: gif|mp4")
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="PNG plots + report")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no table, no progress")] = False,
) -> None:
    """Run a scenario; write trajectory.parquet, metrics.json, scenario.yaml, plots, report.html."""
    from formationlab.simulation import simulate

    try:
        if animate not in (None, "gif", "mp4"):
            raise ConfigError("--animate", animate, "gif or mp4")
        sc = _load(scenario, set_)
        with _stages(not quiet) as progress:
            task = progress.add_task(f"simulating {sc.name}", total=None)
            result = simulate(sc)
            directory = out or Path("runs") / sc.name
            m = sc.metrics
            progress.update(task, description="writing results")
            result.save(directory, band=m.settle_band, threshold=m.stable_threshold)
            report = None
            if plots:
                from formationlab.viz.report import save_figures, write_report

                progress.update(task, description="drawing plots")
                images = save_figures(result, directory)
                if animate:
                    from formationlab.viz.animation import animate as make_animation

                    progress.update(task, description=f"rendering animation.{animate}")
                    images["animation"] = make_animation(
                        result, directory / f"animation.{animate}", max_frames=120
                    )
                progress.update(task, description="writing report.html")
                report = write_report(result, directory, images)
    except FormationLabError as exc:
        _fail(exc)
        return
    team = result.metrics(band=m.settle_band, threshold=m.stable_threshold)["team"]
    if not quiet:
        _out.print(_metrics_table(team, f"{sc.name} — {sc.law.name} law"))
    _out.print(f"wrote {directory}", highlight=False)
    if report is not None:
        _out.print(f"report: {report}", highlight=False)
    bad = team["diverged"] or team["collisions"] > 0 or team.get("world_collisions", 0) > 0
    raise typer.Exit(1 if bad else 0)


@app.command()
def compare(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    vary: Annotated[list[str], typer.Option("--vary", help="key=v1,v2,… (repeat for a grid)")],
    out: Annotated[Path | None, typer.Option("--out", help="output directory")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="base override")] = None,
) -> None:
    """Run a grid of settings as one batch; write compare.csv, overlaid plots, report.html."""
    from formationlab.compare import compare as run_compare
    from formationlab.compare import parse_vary

    try:
        sc = _load(scenario, set_)
        grid = parse_vary(vary)
        with _stages(True) as progress:
            progress.add_task(f"running {sc.name} × {len(vary)} varied keys", total=None)
            comparison = run_compare(sc, grid)
            directory = comparison.save(out or Path("runs") / f"{sc.name}-compare")
    except FormationLabError as exc:
        _fail(exc)
        return
    table = Table(title=f"{sc.name}: {len(comparison.overrides)} runs", header_style="bold")
    for col in ("setting", "final_error_m", "settling_time_s", "max_error_m", "diverged"):
        table.add_column(col)
    for label, row in zip(comparison.labels, comparison.rows(), strict=True):
        table.add_row(label, *(_cell(row[k]) for k in ("final_error_m", "settling_time_s",
                                                       "max_error_m", "diverged")))  # fmt: skip
    _out.print(table)
    _out.print(f"report: {directory / 'report.html'}", highlight=False)


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="output directory")] = Path("runs/reproduce"),
    quick: Annotated[bool, typer.Option("--quick", help="shorter runs (a rough pass)")] = False,
) -> None:
    """Reproduce the paper's Results section: each claim next to what we measure."""
    from formationlab.reproduce import reproduce as run_reproduce

    with _stages(True) as progress:
        task = progress.add_task("reproducing the paper", total=None)
        rep = run_reproduce(
            duration_scale=0.5 if quick else 1.0,
            progress=lambda text: progress.update(task, description=text),
        )
        rep.save(out)
    table = Table(title="the paper's claims", header_style="bold", show_lines=True)
    for col in ("id", "claim", "verdict", "measured"):
        table.add_column(col, overflow="fold")
    for claim, finding in rep.findings:
        table.add_row(claim.id, claim.text, finding.verdict, finding.measured)
    _out.print(table)
    _out.print(f"report: {out / 'report.html'}", highlight=False)


def _cell(value: Any) -> str:
    if value is None:
        return "—"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


@app.command()
def explain(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override")] = None,
) -> None:
    """Predict (linear model) whether a setting converges, oscillates or diverges, and why."""
    from formationlab.analysis import predict, stability_report

    try:
        sc = _load(scenario, set_)
        prediction = predict(sc)
    except FormationLabError as exc:
        _fail(exc)
        return
    typer.echo(prediction.explain())
    law = sc.law.resolved()
    scalar = all(isinstance(law.get(k), float) for k in ("kg", "dg", "kf", "df"))
    if sc.law.name == "coupled" and scalar and sc.topology == "ring":
        bounds = stability_report(law["kg"], law["dg"], law["kf"], law["df"], sc.n_robots)
        latency = max(sc.comms.latency_own, sc.comms.latency_neighbour)
        typer.echo(
            "closed form (ring modes): " + bounds.explain(sc.integration.control_period, latency)
        )


@app.command()
def tune(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or YAML file")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="override")] = None,
    gains: Annotated[str | None, typer.Option("--gains", help="e.g. kg,dg (default: all)")] = None,
    margin: Annotated[
        float, typer.Option("--margin", help="robust to period and latency × this")
    ] = 1.5,
    low: Annotated[float, typer.Option("--min", help="lower bound of every gain")] = 0.05,
    high: Annotated[float, typer.Option("--max", help="upper bound of every gain")] = 10.0,
    out: Annotated[Path | None, typer.Option("--out", help="write the tuned scenario")] = None,
) -> None:
    """Tune the gains for the fastest robust convergence (linear model), checked by simulation."""
    from formationlab.analysis.tune import tune as run_tune

    try:
        sc = _load(scenario, set_)
        names = [g.strip() for g in gains.split(",")] if gains else None
        with _stages(True) as progress:
            progress.add_task(f"tuning {sc.name}", total=None)
            result = run_tune(sc, gains=names, bounds=(low, high), margin=margin)
    except FormationLabError as exc:
        _fail(exc)
        return
    typer.echo(result.summary())
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(yaml.safe_dump(result.tuned.resolved(), sort_keys=False), encoding="utf-8")
        typer.echo(f"wrote {out}")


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


def main() -> None:
    """Entry point of the ``formationlab`` script."""
    try:
        app()
    except ConfigError as exc:  # raised outside a command (e.g. while parsing options)
        _err.print(f"error: {exc}", markup=False, highlight=False)
        sys.exit(2)
