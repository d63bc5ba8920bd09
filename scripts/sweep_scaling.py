"""Measure what docs/benchmarks.md quotes for sweeps: end to end against the raw kernel, and
Dask from one worker to two, with the per-shard cost and the scheduler's overhead.

    .venv/bin/python scripts/sweep_scaling.py [--runs 2000] [--scenario door-crossing]

1. ``kernel``: the runs' teams straight into ``run_engine``, a shard's teams per call (inputs
   built beforehand, not timed), each call logging every row of its runs into a fresh array —
   what a sweep that keeps the logs could reach;
2. ``kernel_chunked``: the same calls in time chunks into one reused buffer
   (:data:`formationlab.summaries.CHUNK_ROBOT_ROWS` robot-rows), no metrics — the raw kernel
   the sweep's rows are computed beside (``formationlab.summaries``);
3. ``in-process``: ``formationlab sweep SCENARIO --seeds RUNS`` in this process (planning,
   compiling each run, the kernel, metrics, Parquet), as a fraction of both;
4. ``workers=1`` and ``workers=2``: the same sweep on the dask.distributed LocalCluster that
   ``sweep --workers N`` starts (one single-threaded worker process per core; cluster
   start-up excluded, each worker warmed with a first sweep), and the speed-up 1 → 2
   (``--no-dask``: skipped);
5. from the two-worker run: a shard's cost on a worker (wall × workers / shards, scheduling
   and transfer included) and what 10⁶ runs would take on 16 and 64 machines of two such
   workers each if that cost stays what it is here.

``--alternate K``: instead, K rounds of (chunked kernel, in-process sweep, chunked kernel),
each sweep's ratio to the mean of the two kernel runs beside it, and their median (the
machine is shared: the ratio within a round is what to read).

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
        sweep(
            base,
            [],
            Path(out) / "s",
            seeds=runs,
            shard_size=shard,
            predict="none",
            keep="none",
            **kw,
        )
        return time.perf_counter() - t0


def _kernel_seconds(base, runs: int, shard: int, chunked: bool) -> tuple[float, float]:
    """Wall time of the runs in the kernel, a shard's teams per call (whole, or in time chunks
    into one reused buffer), and their simulated robot-seconds."""
    import numpy as np

    from formationlab.engine import log_rows, run_engine, start_carry
    from formationlab.layout import N_LOG
    from formationlab.simulation import engine_inputs, prepare
    from formationlab.summaries import CHUNK_ROBOT_ROWS

    wall = 0.0
    for first in range(0, runs, shard):
        size = min(shard, runs - first)
        teams = [prepare(base.with_seed(base.seed + first + k)) for k in range(size)]
        inp = engine_inputs(teams)
        n = teams[0].n_robots
        if not chunked:
            t0 = time.perf_counter()
            run_engine(inp)
            wall += time.perf_counter() - t0
            continue
        every = teams[0].timing.log_every
        rows = max(1, CHUNK_ROBOT_ROWS // (size * n))
        buffer = np.empty((size, min(rows, inp.n_rows), n, N_LOG))
        t0 = time.perf_counter()
        carry, end = start_carry(inp), inp.n_ticks + 1
        while carry.tick < end:
            r0, r1 = log_rows(carry.tick, min(end, carry.tick + rows * every), every)
            if r1 - r0 != buffer.shape[1]:
                buffer = np.empty((size, r1 - r0, n, N_LOG))
            run_engine(inp, buffer, carry=carry, ticks=rows * every, advance_carry=True)
        wall += time.perf_counter() - t0
    robot_seconds = runs * len(base.robots) * base.integration.duration
    return wall, robot_seconds


def _alternated(base, runs: int, shard: int, rounds: int) -> dict:
    """Rounds of (chunked kernel, sweep, chunked kernel): each sweep's fraction of the mean of
    the kernel runs on either side of it."""
    import statistics

    out: dict = {"runs": runs, "shard_size": shard, "rounds": []}
    for _ in range(rounds):
        before, _ = _kernel_seconds(base, runs, shard, chunked=True)
        swept = _sweep_seconds(base, runs, shard)
        after, _ = _kernel_seconds(base, runs, shard, chunked=True)
        out["rounds"].append({"kernel_chunked_s": [before, after], "in_process_s": swept,
                              "of_kernel_chunked": (before + after) / 2 / swept})  # fmt: skip
    out["median_of_kernel_chunked"] = statistics.median(
        r["of_kernel_chunked"] for r in out["rounds"]
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--shard", type=int, default=250)
    parser.add_argument("--scenario", default="door-crossing")
    parser.add_argument("--no-dask", action="store_true", help="in-process figures only")
    parser.add_argument(
        "--alternate", type=int, default=0, metavar="K",
        help="K alternated rounds of the chunked kernel and the sweep, and their ratios",
    )  # fmt: skip
    args = parser.parse_args()

    import os

    from formationlab.catalogue import get_scenario
    from formationlab.sweep import _client

    base = get_scenario(args.scenario)
    base.compile()
    _sweep_seconds(base, 10, 10)  # compile / load caches
    if args.alternate:
        print(json.dumps(_alternated(base, args.runs, args.shard, args.alternate), indent=1))
        return
    kernel_s, robot_seconds = _kernel_seconds(base, args.runs, args.shard, chunked=False)
    chunked_s, _ = _kernel_seconds(base, args.runs, args.shard, chunked=True)
    local_s = _sweep_seconds(base, args.runs, args.shard)
    out = {
        "scenario": args.scenario,
        "runs": args.runs,
        "shard_size": args.shard,
        "robot_seconds": robot_seconds,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "kernel_s": kernel_s,
        "kernel_robot_s_per_s": robot_seconds / kernel_s,
        "kernel_chunked_s": chunked_s,
        "kernel_chunked_robot_s_per_s": robot_seconds / chunked_s,
        "in_process_s": local_s,
        "in_process_robot_s_per_s": robot_seconds / local_s,
        "in_process_of_kernel": kernel_s / local_s,
        "in_process_of_kernel_chunked": chunked_s / local_s,
    }
    for workers in () if args.no_dask else (1, 2):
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
    if not args.no_dask:
        out["speedup_1_to_2"] = out["workers_1_s"] / out["workers_2_s"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
