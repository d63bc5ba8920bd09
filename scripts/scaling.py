"""How the slowest ring mode and the critical values scale with team size and speed
(docs/analysis.md, "Scaling"). Linear model only (formationlab.analysis); prints Markdown.

Usage: ``.venv/bin/python scripts/scaling.py``.
"""

from __future__ import annotations

import math

from formationlab.analysis import closed_form, critical_values, predict
from formationlab.scenario import parse_scenario


def team(n: int, speed: float):
    motion = (
        {"kind": "static"}
        if speed == 0
        else {"kind": "constant_velocity", "velocity": [speed, 0.0]}
    )
    return parse_scenario({
        "robots": {"count": n}, "motion": motion,
        "formation": {"shape": "line", "spacing": 1.5},
        "comms": {"latency_own": 0.1, "latency_neighbour": 0.1},
    })  # fmt: skip


def main() -> None:
    print("| N | λ₁ | (2π/N)² | slowest decay at rest [1/s] | speed [m/s] | decay [1/s] | "
          "T* [s] | τ* [s] |")  # fmt: skip
    print("| --: | --: | --: | --: | --: | --: | --: | --: |")
    for n in (3, 5, 8, 12, 20, 40):
        rest = closed_form(team(n, 0.0).compile())
        lam1 = float(sorted(rest.eigenvalues)[1])
        for speed in (0.0, 0.5, 1.0):
            sc = team(n, speed)
            p, b = predict(sc), critical_values(sc)
            print(f"| {n} | {lam1:.4g} | {(2 * math.pi / n) ** 2:.4g} | "
                  f"{rest.slowest_decay:.3g} | {speed:g} | {-p.rate:.3g} | "
                  f"{b.control_period:.3f} | {b.latency:.3f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
