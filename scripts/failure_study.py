"""Robot failures and joins measured: the tables and pictures of docs/failures.md.

Every case is a catalogue scenario with failure or join events added; each is run once (the
runs are deterministic) and reported through :func:`formationlab.failures.failure_report`.

    .venv/bin/python scripts/failure_study.py            # tables to stdout, figures to docs/img
    .venv/bin/python scripts/failure_study.py --no-figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import formationlab as fl

ROOT = Path(__file__).resolve().parents[1]


def scenario(name: str, events: list[dict], law: str | None = None, **sections) -> fl.Scenario:
    data = fl.get_scenario(name).resolved()
    data["law"].pop("P", None)
    if law is not None:
        data["law"] = {"name": law}
    data["events"] = events
    data.update(sections)
    return fl.parse_scenario(data)


def cases() -> list[tuple[str, fl.Scenario]]:
    out = []
    for law in ("coupled", "passivity", "saturated"):
        for robot in range(1, 6):
            out.append((f"wedge, robot {robot} stops ({law})",
                        scenario("wedge-forward", [{"at": 20.0, "robot": robot,
                                                    "fails": "stop"}], law)))  # fmt: skip
    out.append(
        (
            "wedge, robots 2 then 4 stop",
            scenario(
                "wedge-forward",
                [
                    {"at": 20.0, "robot": 2, "fails": "stop"},
                    {"at": 30.0, "robot": 4, "fails": "stop"},
                ],
            ),
        )
    )
    out.append(
        (
            "wedge turning left, leader stops",
            scenario("wedge-turn-left", [{"at": 20.0, "robot": 1, "fails": "stop"}]),
        )
    )
    out.append(
        (
            "column, robot 3 stops (two drive round it)",
            scenario("column-forward", [{"at": 20.0, "robot": 3, "fails": "stop"}]),
        )
    )
    for robot, how in ((2, "stop"), (1, "vanish")):
        verb = "vanishes" if how == "vanish" else "stops"
        out.append(
            (
                f"door crossing, robot {robot} {verb} inside the first morph",
                scenario("door-crossing", [{"at": 31.0, "robot": robot, "fails": how}]),
            )
        )
    robots = fl.get_scenario("wedge-forward").resolved()["robots"]
    out.append(("wedge, robot 6 joins at (8, −4)",
                scenario("wedge-forward", [{"at": 20.0, "robot": 6, "joins": [8.0, -4.0]}],
                         robots=[*robots, robots[-1]])))  # fmt: skip
    out.append(("wedge, robot 3 stops, 30 % loss, 50 ms latency",
                scenario("wedge-forward", [{"at": 20.0, "robot": 3, "fails": "stop"}],
                         comms={"loss": 0.3, "latency_neighbour": 0.05})))  # fmt: skip
    return out


def _f(value, digits: int = 2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args()
    print(
        "| case | detected after [s] | all know after [s] | re-formed after [s] | "
        "min separation [m] | extra path [m] | collisions | final error [m] |"
    )
    print("| --- | --: | --: | --: | --: | --: | --: | --: |")
    results = {}
    for label, sc in cases():
        res = fl.simulate(sc)
        results[label] = res
        m = res.metrics()
        for row in m["failures"]:
            know = None if row["known_by_all_s"] is None else row["known_by_all_s"] - row["at_s"]
            print(f"| {label}{'' if len(m['failures']) == 1 else ' — event ' + str(row['event'])}"
                  f" | {_f(row['detection_time_s'])} | {_f(know)} | "
                  f"{_f(row['time_to_reform_s'])} | {_f(row['min_separation_m'], 3)} | "
                  f"{_f(row['extra_path_m'])} | {m['team']['collisions']} | "
                  f"{m['team']['final_error_m']:.1e} |")  # fmt: skip
    if args.no_figures:
        return
    img = ROOT / "docs" / "img"
    for label, name in (("column, robot 3 stops (two drive round it)", "failure-column"),
                        ("door crossing, robot 2 stops inside the first morph", "failure-door"),
                        ("wedge, robot 6 joins at (8, −4)", "failure-join")):  # fmt: skip
        res = results[label]
        res.plot("trajectories").savefig(img / f"{name}.png", dpi=90)
        res.plot("errors").savefig(img / f"{name}-errors.png", dpi=80)


if __name__ == "__main__":
    main()
