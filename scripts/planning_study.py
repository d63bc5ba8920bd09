"""Automatic planning on random worlds: success rate, clearances, "no plan" (docs/planning.md).

For each of ``--worlds`` seeded random corridors (:func:`formationlab.autoplan.random_world`),
the planner makes the route and switches once; every law then runs it (batched through
:func:`formationlab.simulate_batch`). A world succeeds for a law when the team reaches the goal
(the frame ends there and every hand point holds its final slot within 0.1 m) with no contact
with the world (least clearance > 0) and no collision between robots; a world the planner
refuses is a "no plan" (counted as not a success). Also runs the paper's two scenarios as
goal + ``plan: auto`` next to the catalogue's hand-made plans.

    python scripts/planning_study.py --worlds 1000 --json /tmp/planning_study.json

Prints the Markdown tables docs/planning.md shows, and draws docs/img/planning.png (the
planner's picture of one random world) with ``--picture``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

import formationlab as fl
from formationlab import paper
from formationlab.autoplan import arrival_time, deformed_time, random_world

LAWS = ("coupled", "passivity", "saturated")
#: What the planner decides for each leg between doors (docs/planning.md counts them).
LEG_DECISIONS = ("around as a team", "squeeze", "split lanes")
ROOT = Path(__file__).resolve().parent.parent


def as_goal(hand: dict, goal: list[float]) -> dict:
    data = {k: v for k, v in hand.items() if k != "integration"}
    data["motion"] = {
        "kind": "goal",
        "start": [0.0, 0.0, 0.0],
        "goal": goal,
        "cruise_speed": hand["motion"]["cruise_speed"],
        "max_accel": hand["motion"]["max_accel"],
    }
    data["plan"] = "auto"
    data["name"] = hand["name"] + "-auto"
    return data


def side_by_side() -> list[dict]:
    rows = []
    for name, build, goal in (
        ("door crossing", paper.door_crossing, [40.0, 0.0]),
        ("obstacle avoidance", paper.obstacle_avoidance, [80.0, 0.0]),
    ):
        auto = fl.parse_scenario(as_goal(build(), goal))
        for law in LAWS:
            hand = fl.parse_scenario(build(law))
            planned = auto.with_overrides({"law.name": law})
            for label, res in zip(
                ("hand-made", "auto"), fl.simulate_batch([hand, planned]), strict=True
            ):
                m = res.metrics()["team"]
                rows.append(
                    {
                        "scenario": name,
                        "law": law,
                        "plan": label,
                        "min_clearance_m": m["min_clearance_m"],
                        "min_separation_m": m["min_separation_m"],
                        "collisions": m["collisions"],
                        "deformed_s": deformed_time(res),
                        "arrival_s": arrival_time(res),
                    }
                )
    return rows


def _plan(seed: int) -> tuple[int, str, object]:
    """One world planned: its resolved scenario (plain data), or the planner's refusal."""
    from formationlab.autoplan import expand

    try:  # the planner alone: the scenario is validated and compiled when its chunk runs
        return seed, "ok", expand(random_world(seed))
    except fl.ConfigError as exc:
        return seed, "no plan", str(exc)


def study(n_worlds: int, processes: int = 2, chunk: int = 20) -> dict:
    """Plan every world (``processes`` at a time), then run each chunk of worlds with every
    law in one batch. Compiled scenarios are dropped after their chunk: a 200 s run's frame
    table alone is ~14 MB."""
    import multiprocessing

    t0 = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(processes) as pool:
        planned = sorted(pool.imap_unordered(_plan, range(n_worlds), chunksize=4))
    t_plan = time.perf_counter() - t0
    no_plan = {seed: what for seed, status, what in planned if status != "ok"}
    data = {seed: what for seed, status, what in planned if status == "ok"}
    legs = [d["decision"] for s in data.values() for d in s["motion"]["autoplan"]["decisions"]
            if d["decision"] in LEG_DECISIONS]  # fmt: skip
    out: dict = {"worlds": n_worlds, "no_plan": no_plan, "plan_s": t_plan,
                 "legs": {d: legs.count(d) for d in LEG_DECISIONS},
                 "laws": {law: {"rows": []} for law in LAWS}}  # fmt: skip
    t1 = time.perf_counter()
    seeds = list(data)
    for k in range(0, len(seeds), chunk):
        part = seeds[k : k + chunk]
        base = [fl.parse_scenario(data[s]) for s in part]
        batch, keys = [], []
        for law in LAWS:
            overrides = {"law.name": law, "integration.log_every": 5}
            batch += [sc.with_overrides(overrides) for sc in base]
            keys += [(law, s) for s in part]
        for (law, seed), sc, run in zip(
            keys, batch, fl.simulate_batch(batch, raw=True), strict=True
        ):
            m = run.team_metrics()
            at_goal = bool(np.allclose(run.frame[-1, :2], sc.motion.goal, atol=1e-9))
            arrived = arrival_time(run) is not None
            ok = (not m["diverged"] and m["collisions"] == 0 and m["world_collisions"] == 0
                  and m["min_clearance_m"] > 0 and at_goal and arrived)  # fmt: skip
            out["laws"][law]["rows"].append({
                "seed": seed, "ok": ok, "min_clearance_m": m["min_clearance_m"],
                "min_separation_m": m["min_separation_m"], "collisions": m["collisions"],
                "diverged": m["diverged"],
                "expected_m": sc.motion.autoplan["expected"]["min_clearance_m"],
                "split": any(d["decision"] == "split lanes"
                             for d in sc.motion.autoplan["decisions"]),
            })  # fmt: skip
    out["sim_s"] = time.perf_counter() - t1
    return out


def summary(result: dict) -> str:
    n = result["worlds"]
    lines = [
        f"{n} worlds, {len(result['no_plan'])} without a plan (planning {result['plan_s']:.0f} s "
        f"on 2 processes, simulating every law {result['sim_s']:.0f} s)",
        "",
        "| law | success | no plan | contact or collision "
        "| least clearance, percentiles 0 / 1 / 5 / 50 % [m] | least disc gap [m] |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for law, part in result["laws"].items():
        rows = part["rows"]
        ok = sum(r["ok"] for r in rows)
        bad = len(rows) - ok
        clear = np.array([r["min_clearance_m"] for r in rows])
        sep = np.array([r["min_separation_m"] for r in rows])
        q = np.percentile(clear, [0, 1, 5, 50])
        lines.append(
            f"| {law} | {ok}/{n} ({100 * ok / n:.1f} %) | {len(result['no_plan'])} "
            f"| {bad} | " + " / ".join(f"{v:.3f}" for v in q) + f" | {sep.min():.3f} |"
        )
    legs = result.get("legs", {})
    lines += ["", "Legs between doors, by decision: " + ", ".join(
        f"{d} {k}" for d, k in legs.items())]  # fmt: skip
    for law, part in result["laws"].items():
        split = [r for r in part["rows"] if r.get("split")]
        if split:
            ok = sum(r["ok"] for r in split)
            least = min(r["min_clearance_m"] for r in split)
            lines.append(f"- {law}: {ok}/{len(split)} worlds whose plan splits lanes succeed "
                         f"(least clearance {least:.3f} m)")  # fmt: skip
    if result["no_plan"]:
        lines += ["", "No plan:"] + [
            f"- world {s}: {m}" for s, m in sorted(result["no_plan"].items())
        ]
    return "\n".join(lines)


def histogram(result: dict) -> str:
    edges = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0, 2.0, np.inf]
    lines = [
        "| least clearance [m] | " + " | ".join(result["laws"]) + " |",
        "| --- |" + " --- |" * len(result["laws"]),
    ]
    for lo, hi in itertools.pairwise(edges):
        cells = []
        for part in result["laws"].values():
            c = np.array([r["min_clearance_m"] for r in part["rows"]])
            cells.append(str(int(((c >= lo) & (c < hi)).sum())))
        label = f"{lo:g} – {hi:g}" if np.isfinite(hi) else f"≥ {lo:g}"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=1000)
    ap.add_argument("--json", type=Path, default=None, help="write the raw results here")
    ap.add_argument("--picture", action="store_true", help="draw docs/img/planning.png")
    ap.add_argument("--no-paper", action="store_true", help="skip the paper side-by-side")
    args = ap.parse_args()
    if args.picture:
        import matplotlib

        matplotlib.use("Agg")
        from formationlab.autoplan import review

        for seed, target in ((2, "planning.png"),):
            ax = review(fl.parse_scenario(random_world(seed))).plot()
            ax.figure.savefig(ROOT / "docs" / "img" / target, dpi=110, bbox_inches="tight")
        lanes = fl.get_scenario("pillar-corridor")
        ax = review(lanes).plot()
        ax.figure.savefig(
            ROOT / "docs" / "img" / "planning-lanes.png", dpi=110, bbox_inches="tight"
        )
        fig = fl.simulate(lanes).plot("trajectories")
        fig.savefig(ROOT / "docs" / "img" / "planning-lanes-run.png", dpi=110, bbox_inches="tight")
        door = fl.parse_scenario(as_goal(paper.door_crossing(), [40.0, 0.0]))
        ax = review(door).plot()
        ax.figure.savefig(ROOT / "docs" / "img" / "planning-door.png", dpi=110, bbox_inches="tight")
    if not args.no_paper:
        rows = side_by_side()
        print(
            "| scenario | law | plan | least clearance [m] | least disc gap [m] "
            "| deformed [s] | at the goal [s] |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            print(
                f"| {r['scenario']} | {r['law']} | {r['plan']} | {r['min_clearance_m']:.3f} | "
                f"{r['min_separation_m']:.3f} | {r['deformed_s']:.1f} | {r['arrival_s']:.2f} |"
            )
        print()
    if args.worlds <= 0:
        return
    t0 = time.perf_counter()
    result = study(args.worlds)
    print(summary(result))
    print()
    print(histogram(result))
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
