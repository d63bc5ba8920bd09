"""Kernel time of the door crossing alone and with a robot failing (docs/benchmarks.md)."""

import time

import formationlab as fl
from formationlab.engine import run_engine
from formationlab.simulation import engine_inputs, prepare

base = fl.get_scenario("door-crossing")
d = base.resolved()
d["law"].pop("P", None)
d["events"] = [{"at": 31.0, "robot": 2, "fails": "stop"}]
fail = fl.parse_scenario(d)
inps = {"plain": engine_inputs([prepare(base)]), "failure": engine_inputs([prepare(fail)])}
for k in inps:
    run_engine(inps[k])
best = {k: 9.0 for k in inps}
for _ in range(8):
    for k, inp in inps.items():
        t0 = time.perf_counter()
        run_engine(inp)
        best[k] = min(best[k], time.perf_counter() - t0)
for k, v in best.items():
    print(k, f"{v * 1e3:.1f} ms", f"{5 * 95 / v:.3g} robot-s/s")
print("ratio", best["failure"] / best["plain"])
t0 = time.perf_counter()
fl.parse_scenario(d).compile()
print("parse+compile with failures", f"{(time.perf_counter() - t0) * 1e3:.0f} ms")
t0 = time.perf_counter()
fl.parse_scenario(base.resolved()).compile()
print("parse+compile plain", f"{(time.perf_counter() - t0) * 1e3:.0f} ms")
