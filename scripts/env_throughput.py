"""Throughput of formationlab.envs.vector_env against the raw engine, at a few batch sizes.

    .venv/bin/python scripts/env_throughput.py [--batches 1 64 1024 8192] [--seconds 2]
                                              [--scenario line-forward] [--json]

For each batch size B (teams of the scenario's N robots) it times, on the same machine and in
the same process:

* ``env``: ``vector_env(scenario, B).step(actions)`` with a fixed action array (the cost of the
  environment alone: one compiled call, the rewards, the observation copy);
* ``env+law``: the same with ``law_policy("coupled")`` computing the actions from the
  observations in the loop (what an "RL vs Eq. 3" comparison runs);
* ``engine``: ``formationlab.engine.run_engine`` of the same B teams for the same number of
  control ticks in one call (its law inside the kernel, logging every 100 ticks).

An env step is one control tick (10 physics steps of 1 ms for the built-in scenarios) of every
team. Reported: env steps/s (batch steps × B), robot-ticks/s (× N: one agent's step, what
VMAS calls a robot step) and physics robot-steps/s (× steps per tick: the unit of
docs/benchmarks.md). The best of five repeats of each case is kept. On a machine other
processes share, ``--threads 1`` avoids the stalls of a parallel region per step.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np

from formationlab.engine import run_engine
from formationlab.envs import law_policy, vector_env
from formationlab.simulation import engine_inputs, prepare, to_scenario

#: VMAS's navigation scenario on this machine (issue 11), agent-steps per second
VMAS_ROBOT_STEPS = 2.6e5


def _time(fn, steps: int, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return best


def _steps_for(fn, seconds: float) -> int:
    """How many steps of ``fn`` fill about ``seconds`` (from a short probe)."""
    probe = 5
    t0 = time.perf_counter()
    fn(probe)
    dt = max(time.perf_counter() - t0, 1e-6) / probe
    return max(10, int(seconds / dt / 5))


def measure(scenario: str, batch: int, seconds: float) -> list[dict]:
    sc = to_scenario(scenario).with_overrides({"integration.duration": 600.0})
    compiled = prepare(sc)
    n = compiled.n_robots
    per_tick = compiled.timing.steps_per_tick
    envs = vector_env(sc, batch)
    envs.reset(seed=0)
    actions = np.zeros((batch, n, 2))
    policy = law_policy("coupled", envs)

    def env_only(steps: int) -> None:
        for _ in range(steps):
            envs.step(actions)

    def env_law(steps: int) -> None:
        o = envs.batch.obs
        for _ in range(steps):
            o = envs.step(policy(o))[0]

    teams = [compiled.with_overrides({"seed": s}) for s in range(min(batch, 16))]
    base = engine_inputs([teams[k % len(teams)] for k in range(batch)])
    inp = dataclasses.replace(base, log_every=100)

    def engine(steps: int) -> None:
        run_engine(inp, ticks=steps)

    rows = []
    for case, fn in (("env", env_only), ("env+law", env_law), ("engine", engine)):
        fn(3)  # warm: dispatch, caches
        steps = _steps_for(fn, seconds)
        if case != "engine" and envs.batch.tick.max() + 4 * steps >= envs.batch.n_ticks:
            envs.reset(seed=0)
        wall = _time(fn, steps)
        env_steps = steps * batch / wall
        rows.append({
            "case": case,
            "batch": batch,
            "n_robots": n,
            "steps": steps,
            "wall_s": wall,
            "env_steps_per_s": env_steps,
            "robot_ticks_per_s": env_steps * n,
            "physics_robot_steps_per_s": env_steps * n * per_tick,
            "vs_vmas": env_steps * n / VMAS_ROBOT_STEPS,
        })  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--seconds", type=float, default=2.0, help="per case (5 repeats)")
    parser.add_argument("--scenario", default="line-forward")
    parser.add_argument("--json", action="store_true", help="rows as JSON, nothing else")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default all)")
    args = parser.parse_args()
    if args.threads:
        import numba

        numba.set_num_threads(args.threads)
    rows = []
    for b in args.batches:
        rows += measure(args.scenario, b, args.seconds)
        if not args.json:
            for r in rows[-3:]:
                print(
                    f"{r['case']:8s} B={r['batch']:6d}  {r['env_steps_per_s']:10.3g} env-steps/s"
                    f"  {r['robot_ticks_per_s']:10.3g} robot-ticks/s"
                    f"  {r['physics_robot_steps_per_s']:10.3g} physics robot-steps/s"
                    f"  {r['vs_vmas']:7.2f}× VMAS",
                    flush=True,
                )
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        import numba

        print(f"threads: {numba.get_num_threads()}, cpus: {os.cpu_count()}")


if __name__ == "__main__":
    main()
