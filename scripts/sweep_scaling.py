"""Measure what docs/benchmarks.md quotes for sweeps: end to end against the raw kernel, and
Dask from one worker to two, with the per-shard cost and the scheduler's overhead.

    .venv/bin/python scripts/sweep_scaling.py [--runs 2000] [--scenario door-crossing]

1. ``kernel``: the runs' teams as one batch straight into ``run_engine`` (inputs built once,
   not timed) — the raw throughput a sweep could reach;
2. ``in-process``: ``formationlab sweep SCENARIO --seeds RUNS`` in this process (planning,
   compiling the setting, the kernel, metrics, Parquet), as a fraction of the kernel;
3. ``workers=1`` and ``workers=2``: the same sweep on the dask.distributed LocalCluster that
   ``sweep --workers N`` starts (one single-threaded worker process per core; cluster
   start-up excluded, each worker warmed with a first sweep), and the speed-up 1 → 2;
4. from the two-worker run: a shard's cost on a worker (wall × workers / shards, scheduling
   and transfer included) and what 10⁶ runs would take on 16 and 64 machines of two such
   workers each if that cost stays what it is here.

Every sweep writes into a fresh temporary directory (nothing is resumed). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def _sweep_seconds(base, runs: int, shard: int, **kw) -> float:
    from formationlab.sweep import sweep

    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        sweep(base, [], Path(out) / "s", seeds=runs, shard_size=shard, predict="none", **kw)
        return time.perf_counter() - t0


def _kernel_seconds(base, runs: int) -> tuple[float, float]:
    """Wall time of the runs as one batch in the kernel, and their simulated robot-seconds."""
    from formationlab.engine import run_engine
    from formationlab.simulation import engine_inputs, prepare

    teams = [prepare(base.with_overrides({"seed": base.seed + k})) for k in range(runs)]
    inp = engine_inputs(teams)
    run_engine(inp)  # warm
    t0 = time.perf_counter()
    run_engine(inp)
    wall = time.perf_counter() - t0
    robot_seconds = runs * len(base.robots) * base.integration.duration
    return wall, robot_seconds


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--shard", type=int, default=250)
    parser.add_argument("--scenario", default="door-crossing")
    args = parser.parse_args()

    from formationlab.catalogue import get_scenario
    from formationlab.sweep import _client

    base = get_scenario(args.scenario)
    kernel_s, robot_seconds = _kernel_seconds(base, args.runs)
    _sweep_seconds(base, 10, 10)  # compile / load caches
    local_s = _sweep_seconds(base, args.runs, args.shard)
    out = {
        "scenario": args.scenario,
        "runs": args.runs,
        "shard_size": args.shard,
        "robot_seconds": robot_seconds,
        "kernel_s": kernel_s,
        "kernel_robot_s_per_s": robot_seconds / kernel_s,
        "in_process_s": local_s,
        "in_process_robot_s_per_s": robot_seconds / local_s,
        "in_process_of_kernel": kernel_s / local_s,
    }
    for workers in (1, 2):
        client, cluster = _client(None, workers)  # the cluster `sweep --workers N` starts
        try:
            address = cluster.scheduler_address
            _sweep_seconds(base, 2 * workers * 10, 10, scheduler=address)  # warm every worker
            wall = _sweep_seconds(base, args.runs, args.shard, scheduler=address)
        finally:
            client.close()
            cluster.close()
        out[f"workers_{workers}_s"] = wall
        if workers == 2:
            # a shard's cost on a worker, scheduling and transfer included
            shards = -(-args.runs // args.shard)
            per_shard = wall * workers / shards
            out["per_shard_on_a_worker_s"] = per_shard
            tasks = -(-1_000_000 // args.shard)
            for machines in (16, 64):
                out[f"million_runs_on_{machines}_machines_s"] = tasks * per_shard / (2 * machines)
    out["speedup_1_to_2"] = out["workers_1_s"] / out["workers_2_s"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
