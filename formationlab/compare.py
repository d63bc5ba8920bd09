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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from formationlab.errors import ConfigError
from formationlab.result import BatchResult
from formationlab.scenario import Scenario

__all__ = ["Comparison", "compare", "expand_grid", "parse_vary"]


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["law.kf=0.1,0.5"]`` → ``[("law.kf", [0.1, 0.5])]`` (each value read as YAML)."""
    grid = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise ConfigError("--vary", item, "key.path=v1,v2,…")
        values = []
        for part in text.split(","):
            try:
                values.append(yaml.safe_load(part))
            except yaml.YAMLError:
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
        m = self.base.metrics
        out = []
        for over, res in zip(self.overrides, self.results, strict=True):
            team = res.metrics(band=m.settle_band, threshold=m.stable_threshold)["team"]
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

    def save(self, directory: str | Path) -> Path:
        """Write ``compare.csv``, overlaid plots and ``report.html`` into ``directory``."""
        from formationlab.viz.report import write_compare_report

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        (directory / "compare.csv").write_text(self.to_csv(), encoding="utf-8")
        write_compare_report(list(self.results), self.labels, self.rows(), directory)
        return directory


def compare(base: Scenario, grid: Sequence[tuple[str, list[Any]]]) -> Comparison:
    """Run ``base`` once per combination of ``grid`` (one batch where the runs allow it)."""
    from formationlab.simulation import simulate_batch

    overrides = expand_grid(grid)
    scenarios = [base.with_overrides(o) for o in overrides]
    return Comparison(base, overrides, simulate_batch(scenarios))
