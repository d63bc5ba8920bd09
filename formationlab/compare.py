"""Compare settings: run a grid of overrides of one scenario as a batch (the paper's Figs. 7–12).

Examples
--------
>>> grid = parse_vary(["law.kf=0.1,0.5", "comms.order=synchronous,sequential"])
>>> [dict(g) for g in expand_grid(grid)][:2]
[{'law.kf': 0.1, 'comms.order': 'synchronous'}, {'law.kf': 0.1, 'comms.order': 'sequential'}]
"""

from __future__ import annotations

import csv
import io
import itertools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formationlab.errors import ConfigError
from formationlab.result import BatchResult
from formationlab.scenario import Scenario
from formationlab.yamlio import YAMLSyntaxError, key_path, load_text

__all__ = ["Comparison", "Progress", "compare", "expand_grid", "parse_vary", "run_batch"]

#: ``progress(done, total)``: runs finished so far out of all of them.
Progress = Callable[[int, int], None]


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["law.kf=0.1,0.5"]`` → ``[("law.kf", [0.1, 0.5])]`` (each value read as YAML)."""
    grid = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise ConfigError("--vary", item, "key.path=v1,v2,…")
        key = key_path(key, field="--vary")
        values = []
        for part in text.split(","):
            try:
                values.append(load_text(part, source=f"--vary {key}"))
            except YAMLSyntaxError:
                raise ConfigError(f"--vary {key}", part, "a YAML value") from None
        grid.append((key, values))
    keys = [k for k, _ in grid]
    if len(set(keys)) != len(keys):
        raise ConfigError("--vary", keys, "each key varied once")
    return grid


def expand_grid(grid: Sequence[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    """Every combination of the varied values, the last key varying fastest."""
    keys = [k for k, _ in grid]
    return [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in grid))
    ]


def _label(overrides: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in overrides.items()) or "base"


@dataclass
class Comparison:
    """The runs of a comparison grid, with their overrides and team metrics."""

    base: Scenario
    overrides: list[dict[str, Any]]
    results: BatchResult

    @property
    def labels(self) -> list[str]:
        return [_label(o) for o in self.overrides]

    def rows(self) -> list[dict[str, Any]]:
        """One row per run: the varied values, then the team metrics."""
        out = []
        for over, res in zip(self.overrides, self.results, strict=True):
            team = res.metrics()["team"]  # each run with its own thresholds
            out.append({**over, **team})
        return out

    def to_csv(self) -> str:
        rows = self.rows()
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
        return buffer.getvalue()

    @property
    def any_failed(self) -> bool:
        """Whether a run diverged or collided (with a robot or the world): exit status 1."""
        for row in self.rows():
            if row["diverged"] or row["collisions"] or row.get("world_collisions"):
                return True
        return self.results.any_diverged

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``compare.csv``, overlaid plots and ``report.html`` into ``directory``, as one
        :class:`~formationlab.rundir.RunDir` transaction; return the (absolute) directory."""
        from formationlab.rundir import RunDir

        with RunDir(directory) as out:
            self.write_files(out.path)
        return out.target

    def write_files(self, directory: str | os.PathLike[str]) -> None:
        """Write the files into an existing folder as they are (no transaction)."""
        from formationlab.viz.report import write_compare_report

        directory = Path(directory)
        (directory / "compare.csv").write_text(self.to_csv(), encoding="utf-8")
        write_compare_report(list(self.results), self.labels, self.rows(), directory)


def compare(
    base: Scenario,
    grid: Sequence[tuple[str, list[Any]]],
    progress: Progress | None = None,
    fixed: dict[str, Any] | None = None,
) -> Comparison:
    """Run ``base`` once per combination of ``grid`` (one batch where the runs allow it).

    ``fixed`` overrides (the CLI's ``--set``) go into every run together with its grid values,
    in one change: a row that switches ``law.name`` starts from that law's defaults and still
    takes the fixed gains — or, for a gain that law does not have, the comparison is refused
    (a ConfigError naming the row's law and the gain) before anything runs.
    ``progress(done, total)`` is called as runs finish (see :func:`run_batch`).

    Examples
    --------
    >>> from formationlab.catalogue import get_scenario
    >>> base = get_scenario("line-forward").with_overrides({"integration.duration": 2.0})
    >>> grid = parse_vary(["law.name=coupled,saturated"])
    >>> cmp = compare(base, grid, fixed={"law.kg": 3.0})
    >>> [r.scenario["law"]["kg"] for r in cmp.results]
    [3.0, 3.0]
    """
    fixed = dict(fixed or {})
    overrides = expand_grid(grid)
    scenarios = []
    for o in overrides:
        try:
            scenarios.append(base.with_overrides({**fixed, **o}))
        except ConfigError as exc:
            where = f"in the run {_label(o)}"
            hint = f"{exc.hint}; {where}" if exc.hint else where
            raise ConfigError(exc.field, exc.value, exc.expected, hint) from None
    shown = base.with_overrides(fixed) if fixed else base
    return Comparison(shown, overrides, run_batch(scenarios, progress))


def run_batch(scenarios: Sequence[Any], progress: Progress | None = None) -> BatchResult:
    """:func:`~formationlab.simulation.simulate_batch`, reporting ``progress(done, total)``
    from the start (0 done) and after every kernel call."""
    from formationlab.simulation import simulate_batch

    scenarios = list(scenarios)
    if progress is not None:
        progress(0, len(scenarios))
    return simulate_batch(scenarios, progress=progress)
