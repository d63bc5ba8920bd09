"""Compare settings: run a grid of overrides of one scenario as a batch (the paper's Figs. 7–12).

A thin user of :mod:`formationlab.sweep`: the ``--vary`` axes are read by its
:func:`~formationlab.sweep.parse_axis`, the runs planned and checked by its
:func:`~formationlab.sweep.plan_runs` and simulated by its shard runner
(:func:`~formationlab.sweep.simulate_runs`); what is compare's own is the result — rows,
``compare.csv``, the overlaid plots and the report.

Examples
--------
>>> from formationlab.sweep import plan_runs
>>> from formationlab.catalogue import get_scenario
>>> grid = parse_vary(["law.kf=0.1,0.5", "comms.order=synchronous,sequential"])
>>> [r.values for r in plan_runs(get_scenario("line-forward"), grid)][:2]
[{'law.kf': 0.1, 'comms.order': 'synchronous'}, {'law.kf': 0.1, 'comms.order': 'sequential'}]
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formationlab.result import BatchResult
from formationlab.scenario import Scenario
from formationlab.sweep import (
    Axis,
    Progress,
    check_distinct,
    parse_axis,
    plan_runs,
    setting_label,
    simulate_runs,
)

__all__ = ["Comparison", "Progress", "compare", "grid_size", "parse_vary"]


def parse_vary(items: Sequence[str]) -> list[Axis]:
    """``["law.kf=0.1,0.5"]`` → one axis of ``law.kf`` with the values 0.1 and 0.5 (each
    value read as YAML; ``key=a:b:n`` gives n values from a to b, as ``sweep --grid``).

    Examples
    --------
    >>> [(a.key, a.values) for a in parse_vary(["law.kf=0.1,0.5", "comms.order=sequential"])]
    [('law.kf', (0.1, 0.5)), ('comms.order', ('sequential',))]
    >>> [round(v, 2) for v in parse_vary(["law.kf=0.1:0.5:3"])[0].values]
    [0.1, 0.3, 0.5]
    """
    axes = [parse_axis(item, "--vary") for item in items]
    check_distinct(axes, "--vary")
    return axes


def grid_size(grid: Sequence[Axis]) -> int:
    """How many runs the grid makes: the product of its axes' lengths.

    Examples
    --------
    >>> grid_size(parse_vary(["law.kf=0.1,0.5", "comms.order=synchronous,sequential"]))
    4
    """
    return math.prod(len(a.values) for a in grid)


@dataclass
class Comparison:
    """The runs of a comparison grid, with their overrides and team metrics.

    Examples
    --------
    >>> from formationlab.catalogue import get_scenario
    >>> base = get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> cmp = compare(base, parse_vary(["law.kf=0.1,2"]))
    >>> cmp.labels
    ['law.kf=0.1', 'law.kf=2.0']
    >>> [(row["law.kf"], round(row["final_error_m"], 3)) for row in cmp.rows()]
    [(0.1, 0.702), (2.0, 0.675)]
    >>> cmp.to_csv().splitlines()[0].split(",")[:2]
    ['law.kf', 'final_error_m']
    """

    base: Scenario
    overrides: list[dict[str, Any]]
    results: BatchResult

    @property
    def labels(self) -> list[str]:
        return [setting_label(o) for o in self.overrides]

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
    grid: Sequence[Axis],
    progress: Progress | None = None,
    fixed: dict[str, Any] | None = None,
) -> Comparison:
    """Run ``base`` once per combination of ``grid`` (:func:`parse_vary`; the last axis
    varying fastest), in as few kernel calls as the runs allow.

    ``fixed`` overrides (the CLI's ``--set``) go into every run together with its grid values,
    in one change: a row that switches ``law.name`` starts from that law's defaults and still
    takes the fixed gains — or, for a gain that law does not have, the comparison is refused
    (a ConfigError naming the row's law and the gain) before anything runs.
    ``progress(done, total)`` is called from the start (0 done) and after every kernel call.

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
    runs = plan_runs(base, grid, fixed=fixed)  # every row checked before anything runs
    results = simulate_runs(base, runs, fixed=fixed, progress=progress)
    shown = base.with_overrides(fixed) if fixed else base
    return Comparison(shown, [r.values for r in runs], results)
