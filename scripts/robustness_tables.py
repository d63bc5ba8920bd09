"""A wrong inversion and packet loss, predicted against simulation (docs/analysis.md,
"Robustness").

1. T* and τ* when the inversion assumes other m, J, L than the robots' (``model.assumed_*``):
   the predictor next to the bracket found by batched simulation (80 s runs).
2. Packet loss: the predicted growth rate of the formation error's mean square,
   ln ρ(𝓛)/T, next to the one fitted to 128 engine runs with different seeds.

Usage: ``.venv/bin/python scripts/robustness_tables.py``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from formationlab.analysis.loss import mean_square
from formationlab.analysis.predict import inversion_scales, predict
from formationlab.analysis.validate import compare
from formationlab.metrics import formation_error
from formationlab.scenario import parse_scenario
from formationlab.simulation import simulate_batch


def team(law: str, v: float, **sections):
    motion = {"kind": "static"} if v == 0 else {"kind": "constant_velocity", "velocity": [v, 0.0]}
    base = {
        "robots": {"count": 5}, "law": {"name": law}, "motion": motion,
        "formation": {"shape": "line", "spacing": 1.5}, "seed": 3,
        "initial": {"position_noise": 0.01, "heading_noise": 0.0, "offset": [0.0, 0.0]},
        "integration": {"duration": 80.0},
    }  # fmt: skip
    base.update(sections)
    return parse_scenario(base)


MISMATCH = [
    ("coupled, at rest, m̂ = 2m", team("coupled", 0.0, model={"assumed_m": 20.0})),
    ("coupled, at rest, m̂ = m/2", team("coupled", 0.0, model={"assumed_m": 5.0})),
    ("coupled, 0.5 m/s, m̂ = 2m", team("coupled", 0.5, model={"assumed_m": 20.0})),
    ("coupled, 0.5 m/s, Ĵ = 2J", team("coupled", 0.5, model={"assumed_J": 2.0})),
    ("coupled, 1 m/s, L̂ = 0.7L", team("coupled", 1.0, model={"assumed_L": 0.35})),
    ("passivity, 0.5 m/s, m̂ = 1.5m, Ĵ = 0.6J",
     team("passivity", 0.5, model={"assumed_m": 15.0, "assumed_J": 0.6})),
    ("coupled, 0.5 m/s, robot 3 weighs 5 kg, m̂ = 10 kg",
     team("coupled", 0.5, model={"assumed_m": 10.0},
          robots={"count": 5, "overrides": {3: {"m": 5.0}}})),
]  # fmt: skip

NEEDY = {"law": {"name": "coupled", "kg": 0.15, "dg": 0.2, "kf": 3.2, "df": 0.2},
         "integration": {"control_period": 0.1}}  # fmt: skip
LOSS = [
    ("default, 0.2 s latency", {"comms": {"latency_own": 0.2, "latency_neighbour": 0.2}},
     [0.3, 0.7, 0.9], 30.0),
    ("default, T = 0.5 s (T* = 0.525 s)", {"integration": {"control_period": 0.5}},
     [0.0, 0.1, 0.3, 0.6], 25.0),
    ("K_G = 0.15, D_G = 0.2, K_F = 3.2, D_F = 0.2, T = 0.1 s", NEEDY,
     [0.2, 0.35, 0.5, 0.6, 0.7], None),
]  # fmt: skip


def simulated_rate(sections: dict, loss: float, duration: float, seeds: int = 128) -> float:
    base = {**sections, "comms": {**sections.get("comms", {}), "loss": loss},
            "initial": {"position_noise": 0.01},
            "integration": {**sections.get("integration", {}), "duration": duration}}  # fmt: skip
    runs = simulate_batch([parse_scenario({**base, "seed": s}) for s in range(seeds)])
    ms = np.mean([formation_error(r.log) ** 2 for r in runs], axis=0)
    t = np.linspace(0.0, duration, len(ms))
    tail = slice(len(ms) // 3, None)
    return float(np.polyfit(t[tail], np.log(ms[tail]), 1)[0])


def main() -> None:
    start = time.perf_counter()
    print("| case | α (along), β (across) | | predicted | simulated bracket | error |")
    print("| --- | --- | --- | --: | --: | --: |")
    for name, sc in MISMATCH:
        scales = sorted(set(inversion_scales(sc)))
        text = ", ".join(f"{a:g}, {b:g}" for a, b in scales)
        for check in compare(sc):
            lo, hi = check.simulated
            print(f"| {name} | {text} | {check.what} | {check.predicted:.3f} s | "
                  f"{lo:.3f}–{hi:.3f} s | {100 * check.error:+.1f} % |", flush=True)  # fmt: skip
    print()
    print("| team | loss | loss-free 2·rate [1/s] | predicted mean-square rate [1/s] | "
          "simulated (128 seeds) [1/s] | critical loss |")  # fmt: skip
    print("| --- | --: | --: | --: | --: | --: |")
    for name, sections, losses, duration in LOSS:
        crit = mean_square(parse_scenario(sections)).critical_loss
        for p in losses:
            sc = parse_scenario({**sections, "comms": {**sections.get("comms", {}), "loss": p}})
            ms = mean_square(sc, critical=False)
            predicted = math.log(ms.spectral_radius) / ms.period
            free = 2 * predict(sc).rate
            run_for = duration or (60.0 if predicted < 0 else 15.0)
            simulated = simulated_rate(sections, p, run_for)
            print(f"| {name} | {p:g} | {free:+.4f} | {predicted:+.4f} | {simulated:+.4f} | "
                  f"{'none' if crit is None else f'{crit:g}'} |", flush=True)  # fmt: skip
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
