"""Predicted T* and τ* against simulation (docs/analysis.md, "The operating point").

Each row: the predictor's critical control period (latency as set: none) and critical latency
(own = neighbour, control period as set), and the bracket found by batched simulation from a
small perturbation (formationlab.analysis.validate). Prints a Markdown table.

Usage: ``.venv/bin/python scripts/validate_predictor.py``.
"""

from __future__ import annotations

import time

from formationlab.analysis.validate import compare
from formationlab.scenario import parse_scenario


def team(law: str, motion: dict, n: int = 5, order: str = "synchronous", duration=40.0):
    return parse_scenario({
        "robots": {"count": n}, "law": {"name": law}, "motion": motion,
        "formation": {"shape": "line", "spacing": 1.5}, "comms": {"order": order},
        "initial": {"position_noise": 0.01, "heading_noise": 0.0, "offset": [0.0, 0.0]},
        "seed": 3, "integration": {"duration": duration},
    })  # fmt: skip


def straight(v: float) -> dict:
    return {"kind": "static"} if v == 0 else {"kind": "constant_velocity", "velocity": [v, 0.0]}


def arc(v: float, radius: float) -> dict:
    return {"kind": "path", "cruise_speed": v, "max_accel": 10.0,
            "path": [{"kind": "turn_left", "radius": radius, "angle_deg": 360.0}] * 2}  # fmt: skip


CASES = [
    *[(f"{law}, straight {v:g} m/s", team(law, straight(v)))
      for law in ("coupled", "passivity") for v in (0.0, 0.5, 1.0)],
    ("coupled, straight 0.5 m/s, N = 3", team("coupled", straight(0.5), n=3)),
    ("coupled, straight 0.5 m/s, N = 12", team("coupled", straight(0.5), n=12)),
    ("coupled, straight 0.5 m/s, sequential", team("coupled", straight(0.5), order="sequential")),
    ("coupled, backward 0.5 m/s (turned round)", team("coupled", straight(-0.5))),
    ("coupled, arc R = 5 m at 0.5 m/s", team("coupled", arc(0.5, 5.0))),
    ("passivity, arc R = 5 m at 0.5 m/s", team("passivity", arc(0.5, 5.0))),
]  # fmt: skip


def main() -> None:
    print("| case | | predicted | simulated bracket | error |")
    print("| --- | --- | --: | --: | --: |")
    start = time.perf_counter()
    for name, sc in CASES:
        for check in compare(sc):
            lo_hi = check.simulated
            sim = "—" if lo_hi is None else f"{lo_hi[0]:.3f}–{lo_hi[1]:.3f} s"
            err = "—" if check.error is None else f"{100 * check.error:+.1f} %"
            row = f"| {name} | {check.what} | {check.predicted:.3f} s | {sim} | {err} |"
            print(row, flush=True)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
