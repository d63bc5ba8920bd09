"""Regenerate the golden trajectories in ``tests/golden/`` (checked by ``tests/test_golden.py``).

The goldens are the safety net of engine refactors: ``tests/test_golden.py`` re-simulates every
case from its stored, fully resolved scenario and requires the same numbers to ~1e-9. **Only
rerun this script on purpose, when the physics is meant to change** (a bug fix in the model, a
new integration scheme, a changed random stream), say so in the commit message, and review the
diff of ``manifest.json`` (switch times, divergence). Never rerun it to make a failing golden
test pass after a refactor that was supposed to change no numbers: find the difference instead.

The goldens must come from committed code, not from a working tree with edits in progress, so
the script refuses a formationlab whose git checkout has uncommitted changes (``--allow-dirty``
overrides). From the repository root::

    git worktree add /tmp/golden-src HEAD
    PYTHONPATH=/tmp/golden-src .venv/bin/python scripts/make_golden.py
    git worktree remove /tmp/golden-src

Cases, per registered law: ``<law>-door`` — a shortened door crossing (wall moved to x = 6 m,
1 m/s cruise, 24 s) in which both planned switches fire (near, then past); ``<law>-stress`` — a
right turn with own and neighbour latency, packet loss, sensor noise on every channel, actuator
limits, sequential order and a timed switch, so the random streams, the delay buffer, the
sequential path and the clipping are pinned too. Plus ``coupled-diverging``: a latency above
the delay bound, so the divergence flag and time are pinned. About 100 logged rows each.

Each case is written as ``<case>.npz`` (``t``, ``log``, ``frame``, ``radius``, ``edges``,
float64/int64, deflated, byte-reproducible) and described in ``manifest.json``: the resolved
scenario (``SimulationResult.scenario``), how it was built, the column names, the switch fire
times and divergence, and where the numbers came from (commit, library versions).
"""

from __future__ import annotations

import argparse
import io
import json
import platform
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numba
import numpy as np

import formationlab
from formationlab.catalogue import get_scenario
from formationlab.laws import law_names
from formationlab.layout import FRAME_COLUMNS, LOG_COLUMNS
from formationlab.result import SimulationResult
from formationlab.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "tests" / "golden"

ARRAYS = ("t", "log", "frame", "radius", "edges")

DOOR = {
    "integration.duration": 24.0,
    "integration.log_every": 20,
    "motion.cruise_speed": 1.0,
    "world.walls.1.start": [6.0, -10.0],
    "world.walls.1.end": [6.0, 10.0],
}

STRESS = {
    "comms.order": "sequential",
    "comms.latency_own": 0.02,
    "comms.latency_neighbour": 0.05,
    "comms.loss": 0.2,
    "noise.position": 0.01,
    "noise.heading": 0.005,
    "noise.speed": 0.01,
    "noise.turn_rate": 0.01,
    "limits.force": 4.0,
    "limits.torque": 1.5,
    "integration.duration": 20.0,
    "integration.log_every": 20,
    "plan": [{"trigger": {"kind": "time", "at": 6.0}, "formation": {"spacing": 1.5}}],
}

DIVERGING = {
    "comms.latency_own": 0.3,
    "comms.latency_neighbour": 0.3,
    "metrics.divergence_threshold": 2.0,  # stop before the robots spin wildly
    "integration.duration": 20.0,
    "integration.log_every": 10,
}


def cases() -> dict[str, dict[str, Any]]:
    """The golden cases: ``{name: {law, base, overrides, purpose}}``."""
    out: dict[str, dict[str, Any]] = {}
    for law in law_names():
        door = "door-crossing" if law == "coupled" else f"door-crossing-{law}"
        out[f"{law}-door"] = {
            "law": law,
            "kind": "moving",
            "base": door,
            "overrides": DOOR,
            "purpose": "door crossing, wall at x = 6 m: the near and the past switch both fire",
        }
        out[f"{law}-stress"] = {
            "law": law,
            "kind": "stress",
            "base": "line-turn-right",
            "overrides": {"law.name": law, **STRESS},
            "purpose": "latency, loss, noise, limits, sequential order and a timed switch",
        }
    out["coupled-diverging"] = {
        "law": "coupled",
        "kind": "diverging",
        "base": "line-forward",
        "overrides": DIVERGING,
        "purpose": "latency 0.3 s, above the delay bound: the RMS error passes 2 m",
    }
    return out


def source_commit(allow_dirty: bool) -> dict[str, Any]:
    """The git commit the imported formationlab comes from, refusing uncommitted changes."""
    where = Path(formationlab.__file__).resolve().parent

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", "-C", str(where), *args], capture_output=True, text=True, check=True
        )
        return done.stdout.strip()

    commit = git("rev-parse", "HEAD")
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    if dirty and not allow_dirty:
        sys.exit(
            f"{where} has uncommitted changes:\n{dirty}\n"
            "generate the goldens from a clean worktree of HEAD (see this script's docstring)"
        )
    return {"commit": commit, "dirty": bool(dirty), "package": str(where)}


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed`` with fixed zip timestamps: the same arrays give the same bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.ascontiguousarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, buffer.getvalue(), compresslevel=9)


def run_case(spec: dict[str, Any]) -> SimulationResult:
    """Simulate one case and check its resolved scenario alone reproduces it bit for bit."""
    scenario = get_scenario(spec["base"]).with_overrides(spec["overrides"])
    result = simulate(scenario)
    if simulate(result.scenario) != result:
        raise RuntimeError(f"{spec['base']}: the resolved scenario does not reproduce the run")
    return result


def main(argv: list[str] | None = None) -> None:
    """Write every case's ``.npz`` and ``manifest.json`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of the goldens")
    parser.add_argument(
        "--allow-dirty", action="store_true", help="accept a formationlab with uncommitted edits"
    )
    args = parser.parse_args(argv)
    source = source_commit(args.allow_dirty)
    print(f"formationlab from {formationlab.__file__} at {source['commit'][:12]}")
    args.out.mkdir(parents=True, exist_ok=True)
    manifest: dict[str, Any] = {
        "about": "Golden trajectories checked by tests/test_golden.py; regenerate only on "
        "purpose with scripts/make_golden.py (see its docstring).",
        "generated_from": {
            **source,
            "formationlab": formationlab.__version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "machine": platform.machine(),
        },
        "log_columns": list(LOG_COLUMNS),
        "frame_columns": list(FRAME_COLUMNS),
        "cases": {},
    }
    for name, spec in cases().items():
        result = run_case(spec)
        file = f"{name}.npz"
        write_npz(args.out / file, {key: getattr(result, key) for key in ARRAYS})
        manifest["cases"][name] = {
            **spec,
            "file": file,
            "rows": result.n_rows,
            "switch_times": result.switch_times,
            "diverged": result.diverged,
            "diverged_at": result.diverged_at,
            "scenario": result.scenario,
        }
        size = (args.out / file).stat().st_size
        print(
            f"{name:20} {result.n_rows:4} rows  switches {result.switch_times}  "
            f"diverged {result.diverged_at}  {size / 1024:.0f} KiB"
        )
    text = json.dumps(manifest, indent=1, ensure_ascii=False, allow_nan=False)
    (args.out / "manifest.json").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
