"""formationlab's batched env against VMAS's navigation scenario, same machine, same process.

    python scripts/vmas_side_by_side.py [--batches 1 64 1024 8192] [--seconds 2] [--json]

VMAS (and torch) are not formationlab dependencies: run this from an environment that has both
and formationlab installed, e.g.::

    python -m venv /tmp/peers && /tmp/peers/bin/pip install vmas -e ".[rl]"
    /tmp/peers/bin/python scripts/vmas_side_by_side.py

For each batch size B it times, alternately and best of three:

* ``vmas``: ``vmas.make_env("navigation", num_envs=B, n_agents=5, device="cpu")`` stepped with
  a fixed random action per agent (continuous actions; torch on the CPU with its default
  threads);
* ``formationlab``: ``formationlab.envs.vector_env("line-forward", B)`` (teams of 5) stepped
  with a fixed ν.

An env step is one step of every env: for VMAS one world step (its navigation scenario's
dt = 0.1 s), for formationlab one control tick (0.01 s: ten 1 ms physics steps, integrated
exactly). Reported: robot-steps/s (env steps × B × 5, the unit issue 11 names) and, because
the two steps do not cover the same simulated time, simulated robot-seconds per second too.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def _best(fn, steps: int, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return best


def _steps_for(fn, seconds: float) -> int:
    t0 = time.perf_counter()
    fn(3)
    per = max(time.perf_counter() - t0, 1e-6) / 3
    return max(5, int(seconds / per / 3))


def vmas_stepper(batch: int, agents: int):
    import torch
    import vmas

    env = vmas.make_env("navigation", num_envs=batch, device="cpu", continuous_actions=True,
                        n_agents=agents, seed=0)  # fmt: skip
    env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand((batch, 2), generator=gen) * 2 - 1 for _ in range(agents)]
    dt = float(env.scenario.world.dt)

    def run(steps: int) -> None:
        for _ in range(steps):
            env.step(actions)

    return run, dt


def formationlab_stepper(batch: int):
    from formationlab.envs import vector_env

    envs = vector_env("line-forward", batch, integration__duration=600.0)
    envs.reset(seed=0)
    action = np.full(envs.action_space.shape, 0.01)

    def run(steps: int) -> None:
        for _ in range(steps):
            envs.step(action)

    period = 0.01
    return run, period


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    import torch
    import vmas

    agents = 5
    rows = []
    for batch in args.batches:
        vm, vm_dt = vmas_stepper(batch, agents)
        fl, fl_dt = formationlab_stepper(batch)
        fl(3)  # compile and warm
        vm(3)
        n_vm, n_fl = _steps_for(vm, args.seconds), _steps_for(fl, args.seconds)
        t_vm = t_fl = float("inf")
        for _ in range(3):  # alternately, so both see the same machine
            t_vm = min(t_vm, _best(vm, n_vm, 1))
            t_fl = min(t_fl, _best(fl, n_fl, 1))
        vm_steps = n_vm * batch * agents / t_vm
        fl_steps = n_fl * batch * agents / t_fl
        rows.append({
            "batch": batch,
            "vmas_robot_steps_per_s": vm_steps,
            "formationlab_robot_steps_per_s": fl_steps,
            "ratio_steps": fl_steps / vm_steps,
            "vmas_robot_seconds_per_s": vm_steps * vm_dt,
            "formationlab_robot_seconds_per_s": fl_steps * fl_dt,
            "ratio_robot_seconds": fl_steps * fl_dt / (vm_steps * vm_dt),
        })  # fmt: skip
    info = {"machine": platform.processor() or platform.machine(), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(), "vmas": vmas.__version__}  # fmt: skip
    if args.json:
        print(json.dumps({"info": info, "rows": rows}, indent=1))
        return
    print(info)
    print(f"{'B':>6} {'VMAS robot-steps/s':>20} {'formationlab':>14} {'ratio':>7}"
          f" {'VMAS robot-s/s':>16} {'formationlab':>14} {'ratio':>7}")  # fmt: skip
    for r in rows:
        print(f"{r['batch']:>6} {r['vmas_robot_steps_per_s']:>20.3g}"
              f" {r['formationlab_robot_steps_per_s']:>14.3g} {r['ratio_steps']:>7.2f}"
              f" {r['vmas_robot_seconds_per_s']:>16.3g}"
              f" {r['formationlab_robot_seconds_per_s']:>14.3g}"
              f" {r['ratio_robot_seconds']:>7.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
