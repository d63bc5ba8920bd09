"""Run the paper's 4 behaviours × 4 formations × 3 laws and write docs/behaviours.md.

Run from anywhere as ``.venv/bin/python scripts/make_behaviour_docs.py``. One
:func:`formationlab.simulate_batch` call per law (16 teams each) with the scenarios of
:func:`formationlab.paper.behaviour`, then the same with ``feedforward: false`` (the paper's
literal form). The page says when and on what machine it was generated.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np

import formationlab as fl
from formationlab import paper

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "behaviours.md"

COLUMNS = [
    ("final_error_m", "final error [m]", "{:.2e}"),
    ("max_error_m", "max error [m]", "{:.3f}"),
    ("rms_error_m", "rms error [m]", "{:.3f}"),
    ("settling_time_s", "settling time [s]", "{:.2f}"),
    ("heading_swing_rad", "heading swing [rad]", "{:.2f}"),
    ("min_separation_m", "min separation [m]", "{:.3f}"),
    ("diverged", "diverged", None),
]


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run(feedforward: bool) -> tuple[dict[tuple[str, str, str], dict[str, Any]], dict[str, float]]:
    """Metrics by (law, shape, behaviour) and the wall time of each law's batch."""
    table: dict[tuple[str, str, str], dict[str, Any]] = {}
    seconds: dict[str, float] = {}
    for law in paper.LAWS:
        scenarios = []
        for shape in paper.FORMATIONS:
            for move in paper.BEHAVIOURS:
                sc = paper.behaviour(shape, move, law)
                sc["law"]["feedforward"] = feedforward
                scenarios.append(sc)
        start = time.perf_counter()
        batch = fl.simulate_batch(scenarios)
        rows = batch.metrics_table()
        seconds[law] = time.perf_counter() - start
        keys = [(law, s, b) for s in paper.FORMATIONS for b in paper.BEHAVIOURS]
        table.update(zip(keys, rows, strict=True))
    return table, seconds


def cell(value: Any, fmt: str | None) -> str:
    if fmt is None:
        return "**yes**" if value else "no"
    if value is None:
        return "—"
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return fmt.format(value)


def law_table(table: dict, law: str) -> list[str]:
    head = ["formation", "behaviour", *[title for _, title, _ in COLUMNS]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for shape in paper.FORMATIONS:
        for move in paper.BEHAVIOURS:
            row = table[(law, shape, move)]
            cells = [cell(row[key], fmt) for key, _, fmt in COLUMNS]
            lines.append(f"| {shape} | {move} | " + " | ".join(cells) + " |")
    return lines


def observations(table: dict, feedforward: bool) -> list[str]:
    """A few facts read off the table (so they cannot go stale)."""
    out = []
    diverged = [k for k, row in table.items() if row["diverged"]]
    out.append(
        f"- {len(table) - len(diverged)} of {len(table)} runs converge without divergence"
        + (f"; diverged: {', '.join('/'.join(k) for k in diverged)}." if diverged else ".")
    )
    for law in paper.LAWS:
        finals = [
            table[(law, s, b)]["final_error_m"] for s in paper.FORMATIONS for b in paper.BEHAVIOURS
        ]
        settles = [
            table[(law, s, b)]["settling_time_s"]
            for s in paper.FORMATIONS
            for b in paper.BEHAVIOURS
        ]
        known = [t for t in settles if t is not None]
        settle_text = f"settling {min(known):.2f}–{max(known):.2f} s" if known else "never settles"
        out.append(f"- `{law}`: final error ≤ {max(finals):.1e} m, {settle_text} (0.05 m band).")

    def spread(law: str, move: str) -> float:
        rms = np.array([table[(law, s, move)]["rms_error_m"] for s in paper.FORMATIONS])
        return float(np.ptp(rms) / max(rms.max(), 1e-300))

    straight = max(spread(law, b) for law in paper.LAWS for b in ("forward", "backward"))
    turning = max(spread(law, b) for law in paper.LAWS for b in ("turn_left", "turn_right"))
    if feedforward and max(straight, turning) < 1e-3:
        out.append(
            "- The error columns hardly depend on the formation: with exact linearization the "
            "hand-point error dynamics are linear and shape-free, and every formation starts "
            "from the same seeded perturbation. The rms errors of the four shapes agree to "
            f"{straight:.0e} (relative) on straights and to {turning:.0e} on turns, where the "
            "zero-order hold between control ticks acts differently on slots far from the "
            "turn's centre. The heading swing and the separation are what differ."
        )
    swing = {
        b: max(
            table[(law, s, b)]["heading_swing_rad"] for law in paper.LAWS for s in paper.FORMATIONS
        )
        for b in paper.BEHAVIOURS
    }
    out.append(
        "- Largest heading swing per behaviour: "
        + ", ".join(f"{b} {v:.2f} rad" for b, v in swing.items())
        + ". Backward turns every robot round (≈ π): the heading is uncontrolled zero dynamics "
        "and a hand point ahead of the axle aligns the robot with its velocity."
    )
    closest = min(table.items(), key=lambda kv: kv[1]["min_separation_m"])
    out.append(
        f"- Closest approach of two discs: {closest[1]['min_separation_m']:.3f} m "
        f"({'/'.join(closest[0])}), during the perturbed start."
    )
    if not feedforward:
        lag = max(
            table[(law, s, "forward")]["rms_error_m"]
            for law in paper.LAWS
            for s in paper.FORMATIONS
        )
        out.append(
            f"- Without feed-forward the damping acts on the absolute hand velocity and the team "
            f"lags its moving slots (rms error up to {lag:.2f} m on forward; the coupled law's "
            "steady lag is d_g·v/k_g = 1 m at 0.5 m/s); the error only settles once the "
            "reference stops."
        )
    return out


def gains_text() -> list[str]:
    lines = []
    for law in paper.LAWS:
        resolved = fl.parse_scenario(paper.behaviour("line", "forward", law)).law.resolved()
        gains = {k: v for k, v in resolved.items() if k not in ("name", "feedforward")}
        lines.append(f"- `{law}`: " + ", ".join(f"{k} = {v}" for k, v in gains.items()))
    return lines


def render(results: dict[bool, tuple[dict, dict[str, float]]], when: str) -> str:
    sample = paper.behaviour("line", "forward")
    ini = sample["initial"]
    lines = [
        "# Behaviours: 4 formations × 4 behaviours × 3 laws",
        "",
        "Generated by `scripts/make_behaviour_docs.py` — do not edit by hand; run it again.",
        "",
        f"- generated: {when}",
        f"- machine: {cpu_model()}, {os.cpu_count()} logical CPUs, {platform.system()} "
        f"{platform.release()} ({platform.machine()})",
        f"- software: Python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}, formationlab {fl.__version__} (commit {git_commit()})",
        "",
        "## Setup",
        "",
        "The scenarios are `formationlab.paper.behaviour(shape, behaviour, law)` (the catalogue's "
        "`<shape>-<behaviour>` for the coupled law): five robots (m = 10 kg, J = 1 kg·m², "
        "L = 0.5 m, disc radius 0.3 m), 2 m spacing, forward / backward "
        f"{paper.BEHAVIOUR_DISTANCE_M:g} m, turns {paper.TURN_ANGLE_DEG:g}° on a "
        f"{paper.TURN_RADIUS_M:g} m radius, cruise {paper.CRUISE_SPEED} m/s, "
        f"acceleration ≤ {paper.MAX_ACCEL} m/s², {sample['integration']['duration']:g} s "
        "simulated (RK4 at 1 ms, controller at 10 ms). The start is perturbed: every hand "
        f"point {-ini['offset'][0]:g} m behind its slot plus Gaussian noise "
        f"σ = {ini['position_noise']} m, headings σ = {ini['heading_noise']} rad, seed "
        f"{sample['seed']}. Default gains:",
        "",
        *gains_text(),
        "",
        "Metrics (formationlab.metrics): formation error e(t) = sqrt(mean_i ‖h̃_i‖²); "
        "settling time = last time e leaves the 0.05 m band (— if it never settles); heading "
        "swing = max |θ_i − ψ| from the settling time on; min separation = closest gap "
        "between two robot discs.",
        "",
    ]
    sections = [
        (True, "With feed-forward (the default)"),
        (False, "Literal paper form (`feedforward: false`)"),
    ]
    for feedforward, title in sections:
        table, seconds = results[feedforward]
        timing = ", ".join(f"{law} {s:.2f} s" for law, s in seconds.items())
        lines += [f"## {title}", "", f"One batch of 16 teams per law ({timing} wall time).", ""]
        lines += observations(table, feedforward)
        lines.append("")
        for law in paper.LAWS:
            lines += [f"### `{law}`", "", *law_table(table, law), ""]
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="output file")
    args = parser.parse_args(argv)
    when = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    results = {ff: run(ff) for ff in (True, False)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render(results, when), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
