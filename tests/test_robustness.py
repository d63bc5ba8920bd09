"""No input that breaks a run (issue 7 §3, the I/O half): output folders, saved results, text
input and the command line's exit codes and progress."""

from __future__ import annotations

import errno
import importlib
import itertools
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from rich.console import Console
from typer.testing import CliRunner

from formationlab import cli
from formationlab.cli import app, parse_sets
from formationlab.errors import ConfigError
from formationlab.result import SimulationResult
from formationlab.rundir import LOCK_FILE, OUTPUT_FILES, STAGING_PREFIX, RunDir, atomic_path

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--set", "integration.duration=2"]
DATA_FILES = {"trajectory.parquet", "metrics.json", "scenario.yaml"}


def invoke(*args: str):
    return CliRunner().invoke(app, list(args), catch_exceptions=False)


def one_line_error(res, *fragments: str) -> str:
    """Exit 2, exactly one ``error:`` line on stderr holding every fragment, no traceback."""
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert "Traceback" not in res.stdout + res.stderr
    return lines[0]


def python(code: str, *args: str, **kwargs):
    """A Python process using this checkout's package."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-c", code, *args], env=env, text=True, **kwargs)


def listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if a simulation, a tuning or a reproduction starts."""

    def refuse(*args, **kwargs):
        raise AssertionError("work started before the output was checked")

    for module, name in (
        ("formationlab.simulation", "simulate"),
        ("formationlab.simulation", "simulate_batch"),
        ("formationlab.analysis.tune", "tune"),  # the module (its package exports the function)
        ("formationlab.reproduce", "reproduce"),
    ):
        monkeypatch.setattr(importlib.import_module(module), name, refuse)


# --------------------------------------------------------------------------- A. output folders


def test_out_on_a_mount_point_never_renames_across_file_systems(tmp_path, monkeypatch):
    """Renaming from outside --out into it fails as it would if --out were a mount point."""
    target = tmp_path / "mnt"
    target.mkdir()
    real_replace, real_rename = os.replace, os.rename

    def inside(path) -> bool:
        return Path(os.path.abspath(path)).is_relative_to(target)

    def guarded(real):
        def move(src, dst, *args, **kwargs):
            if inside(src) != inside(dst):
                raise OSError(errno.EXDEV, "Invalid cross-device link", str(src))
            return real(src, dst, *args, **kwargs)

        return move

    monkeypatch.setattr(os, "replace", guarded(real_replace))
    monkeypatch.setattr(os, "rename", guarded(real_rename))
    res = invoke("run", "line-forward", "--out", str(target), "-q", *SHORT)
    assert res.exit_code == 0, res.stdout + res.stderr
    assert {p.name for p in target.iterdir()} == DATA_FILES | {
        "trajectories.png", "errors.png", "heading_speed.png", "inputs.png", "report.html",
    }  # fmt: skip


def _writable_mount_point() -> Path | None:
    for line in Path("/proc/mounts").read_text().splitlines():
        point = Path(line.split()[1].replace("\\040", " "))
        if (
            point != Path("/")
            and point.is_dir()
            and "ro" not in line.split()[3].split(",")
            and os.access(point, os.W_OK)
            and point.stat().st_dev != point.parent.stat().st_dev
            and not any((point / name).exists() for name in OUTPUT_FILES)
            and point.as_posix().startswith(("/dev/shm", "/tmp", "/run", "/mnt", "/media"))
        ):
            return point
    return None


@pytest.mark.skipif(_writable_mount_point() is None, reason="no writable tmpfs mount point")
def test_out_that_is_a_real_mount_point():
    point = _writable_mount_point()
    written = [point / name for name in DATA_FILES]
    try:
        res = invoke("run", "line-forward", "--out", str(point), "-q", "--no-plots", *SHORT)
        assert res.exit_code == 0, res.stdout + res.stderr
        assert all(p.is_file() for p in written)
        assert not [p for p in point.iterdir() if p.name.startswith(STAGING_PREFIX)]
    finally:
        for path in written:
            path.unlink(missing_ok=True)


def _bad_outs(tmp: Path) -> dict[str, tuple[str, str]]:
    """--out value → a fragment of the message."""
    (tmp / "file").write_text("a user's file")
    return {
        "empty": ("", "it is empty"),
        "blank": ("   ", "it is empty"),
        "under /proc": ("/proc/formationlab-test/out", "cannot create /proc/formationlab-test"),
        "under /sys": ("/sys/formationlab-test", "cannot create /sys/formationlab-test"),
        "an existing /proc folder": ("/proc/self", "cannot write /proc/self"),
        "under a regular file": (str(tmp / "file" / "out"), f"{tmp / 'file'} is a file"),
    }


BAD_OUT_CASES = ["empty", "blank", "under /proc", "under /sys", "an existing /proc folder",
                 "under a regular file"]  # fmt: skip


@pytest.mark.parametrize("case", BAD_OUT_CASES)
@pytest.mark.parametrize(
    "command",
    [
        ["run", "line-forward", "-q"],
        ["compare", "line-forward", "--vary", "law.kg=1,2"],
        ["reproduce", "--quick"],
    ],
    ids=["run", "compare", "reproduce"],
)
def test_unwritable_out_is_refused_before_any_work(tmp_path, no_work, command, case):
    out, fragment = _bad_outs(tmp_path)[case]
    before = listing(tmp_path)
    res = invoke(*command, "--out", out)
    shown = repr(out) if len(repr(out)) <= 60 else repr(out)[:57]  # long values are shortened
    one_line_error(res, "--out", shown, "expected a director", fragment)
    assert listing(tmp_path) == before


def test_out_that_is_a_regular_file_is_refused(tmp_path, no_work):
    target = tmp_path / "results"
    target.write_text("keep me")
    res = invoke("run", "line-forward", "--out", str(target), "-q")
    one_line_error(res, "--out", "expected a directory path", "is a file")
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("case", ["empty", "under /proc", "under a regular file"])
def test_tune_out_is_checked_before_tuning(tmp_path, no_work, case):
    out, _ = _bad_outs(tmp_path)[case]
    out = out if case == "empty" else out + ".yaml"
    before = listing(tmp_path)
    res = invoke("tune", "line-forward", "--out", out)
    one_line_error(res, "--out", "expected a file")
    assert listing(tmp_path) == before
    res = invoke("tune", "line-forward", "--out", str(tmp_path))  # a folder, not a file
    one_line_error(res, "--out", "expected a file path", "is a directory")


#: As root, mode bits do not stop writes; without the capabilities that override them (util-linux
#: ``setpriv``, part of every Debian system) root meets them like a normal user.
AS_NORMAL_USER = (
    ["setpriv", "--bounding-set=-dac_override,-dac_read_search"] if os.geteuid() == 0 else []
)


def test_read_only_folder_is_refused_for_a_normal_user(tmp_path):
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o555)
    proc = subprocess.run(
        [*AS_NORMAL_USER, sys.executable, "-m", "formationlab", "run", "line-forward", "-q",
         "--out", str(locked / "out")],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "--out" in lines[0] and "Permission denied" in lines[0], lines[0]
    assert list(locked.iterdir()) == []


def test_killed_run_leaves_no_visible_file_and_the_next_run_cleans_up(tmp_path):
    out = tmp_path / "out"
    # a run killed (SIGKILL: no clean-up code runs) while writing its files
    killed = python(
        "import os, signal, sys\n"
        "from formationlab.rundir import RunDir\n"
        "folder = RunDir(sys.argv[1]); folder.open()\n"
        "(folder.path / 'trajectory.parquet').write_bytes(b'PAR1 half a file')\n"
        "(folder.path / 'errors.png').write_bytes(b'')\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n",
        str(out),
    )
    assert killed.wait(60) == -9
    assert not [p for p in out.iterdir() if p.name in OUTPUT_FILES]  # nothing half-written
    # files of an earlier run, leftovers of older versions, and a user's own file
    for name in ("report.html", "errors.png", "trajectories.png", "animation.gif", "compare.csv"):
        (out / name).write_bytes(b"old run")
    (out / ".animation.gif.tmp").write_bytes(b"partial")
    (out / "notes.txt").write_text("mine")
    old_staging = tmp_path / ".out.abcd1234.tmp"
    old_staging.mkdir()
    (old_staging / "trajectory.parquet").write_bytes(b"partial")

    res = invoke("run", "line-forward", "--out", str(out), "-q", "--no-plots", *SHORT)
    assert res.exit_code == 0, res.stdout + res.stderr
    assert {p.name for p in out.iterdir()} == DATA_FILES | {"notes.txt"}
    assert (out / "notes.txt").read_text() == "mine"
    assert not old_staging.exists()
    SimulationResult.load(out)  # the new, complete data


def test_reused_out_gets_the_new_report_and_plots_and_loses_the_old_animation(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "animation.gif").write_bytes(b"GIF89a of an earlier run")
    (out / "report.html").write_text("an earlier report")
    res = invoke("run", "line-forward", "--out", str(out), "-q", *SHORT)
    assert res.exit_code == 0, res.stdout + res.stderr
    assert not (out / "animation.gif").exists()
    assert "an earlier report" not in (out / "report.html").read_text()
    assert (out / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no lock, no staging


def test_failure_while_writing_the_report_keeps_the_previous_folder(tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert invoke("run", "line-forward", "--out", str(out), "-q", *SHORT).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    import formationlab.viz.report

    def broken(*args, **kwargs):
        raise ConfigError("report", "x", "a report that can be written")

    monkeypatch.setattr(formationlab.viz.report, "write_report", broken)
    res = invoke("run", "line-forward", "--out", str(out), "-q", "--set", "law.kg=2", *SHORT)
    one_line_error(res, "report")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # old plots and data kept


def test_failure_in_a_new_folder_removes_it(tmp_path, monkeypatch):
    import formationlab.simulation

    def refused(scenario, **kwargs):  # e.g. a start inside an obstacle, found when preparing
        raise ConfigError("world.obstacles[1]", "at the start", "clear of the robots' starts")

    monkeypatch.setattr(formationlab.simulation, "simulate", refused)
    res = invoke("run", "line-forward", "--out", str(tmp_path / "a" / "b"), "-q")
    one_line_error(res, "world.obstacles[1]")
    assert list(tmp_path.iterdir()) == []  # --out and its parent were made, then removed


def test_a_half_written_figure_never_replaces_a_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from formationlab.viz.report import save_figures

    result = SimulationResult.load(_saved_run(tmp_path))
    folder = tmp_path / "figures"

    def killed(self, path, **kwargs):
        Path(path).write_bytes(b"")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", killed)
    with pytest.raises(KeyboardInterrupt):
        save_figures(result, folder)
    assert list(folder.iterdir()) == []
    with pytest.raises(KeyboardInterrupt), atomic_path(folder / "x.png") as tmp:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt
    assert list(folder.iterdir()) == []


def _saved_run(tmp_path: Path) -> Path:
    out = tmp_path / "saved"
    res = invoke("run", "line-forward", "--out", str(out), "-q", "--no-plots", *SHORT)
    assert res.exit_code == 0
    return out


def _hold(path: Path, kind: str = "RunDir"):
    holder = python(
        "import sys\n"
        f"from formationlab.rundir import {kind}\n"
        f"with {kind}(sys.argv[1]) as out:\n"
        "    print('ready', flush=True)\n"
        "    sys.stdin.readline()\n",
        str(path),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    assert holder.stdout.readline().strip() == "ready"
    return holder


def test_a_second_writer_into_the_same_out_is_refused(tmp_path, no_work):
    out = tmp_path / "out"
    holder = _hold(out)
    try:
        res = invoke("run", "line-forward", "--out", str(out), "-q")
        one_line_error(res, "--out", "no other formationlab process is writing", LOCK_FILE)
        res = invoke("reproduce", "--out", str(out))
        one_line_error(res, "--out", "no other formationlab process is writing")
    finally:
        holder.communicate("done\n", timeout=60)
    assert holder.returncode == 0
    assert list(out.iterdir()) == []  # the holder wrote nothing and its lock is gone


def test_a_second_writer_of_the_same_tune_out_is_refused(tmp_path, no_work):
    out = tmp_path / "tuned.yaml"
    holder = _hold(out, "OutputFile")
    try:
        res = invoke("tune", "line-forward", "--out", str(out))
        one_line_error(res, "--out", "no other formationlab process is writing")
    finally:
        holder.communicate("done\n", timeout=60)
    assert out.read_text() == ""  # the holder's (empty) file, not a half one of ours


def test_writers_of_different_folders_do_not_block_each_other(tmp_path):
    holder = _hold(tmp_path / "one")
    try:
        with RunDir(tmp_path / "two") as two:
            (two.path / "metrics.json").write_text("{}")
    finally:
        holder.communicate("done\n", timeout=60)
    assert (tmp_path / "two" / "metrics.json").read_text() == "{}"


# --------------------------------------------------------------------------- B. saved results


def test_door_crossing_round_trip_is_equal_and_keeps_its_metrics(tmp_path):
    from formationlab.simulation import simulate

    r = simulate("door-crossing")
    assert r.world is not None and r.clearance is not None
    back = SimulationResult.load(r.save(tmp_path / "door"))
    assert back == r
    assert back.metrics() == r.metrics()
    assert back.clearance.tobytes() == r.clearance.tobytes()


def test_world_collisions_survive_save_and_load(tmp_path):
    out = tmp_path / "crash"
    # no formation switch: the wide wedge hits the wall beside the door
    res = invoke("run", "door-crossing", "--out", str(out), "-q", "--no-plots",
                 "--set", "plan=[]", "--set", "integration.duration=60")  # fmt: skip
    assert res.exit_code == 1  # collided: still written
    saved = json.loads((out / "metrics.json").read_text())["team"]
    assert saved["world_collisions"] > 0
    sc = yaml.safe_load((out / "scenario.yaml").read_text())
    m = sc["metrics"]
    back = SimulationResult.load(out)
    team = back.metrics(band=m["settle_band"], threshold=m["stable_threshold"])["team"]
    assert team["world_collisions"] == saved["world_collisions"]
    assert team["min_clearance_m"] == saved["min_clearance_m"] < 0
    for key, value in saved.items():  # every team metric as written (non-finite as null)
        mine = team[key]
        assert (None if isinstance(mine, float) and not math.isfinite(mine) else mine) == value


def test_folder_saved_without_clearances_gets_them_recomputed(tmp_path):
    from formationlab.simulation import simulate

    r = simulate("door-crossing", plan=[], integration__duration=60)
    old = SimulationResult(
        r.t, r.log, r.frame, r.radius, r.edges, r.diverged, r.diverged_at, r.switch_times,
        r.scenario, world=r.world, clearance=None,
    )  # fmt: skip
    out = old.save(tmp_path / "old")  # as formationlab wrote it before the clearance column
    assert "clearance" not in pq.read_schema(out / "trajectory.parquet").names
    back = SimulationResult.load(out)
    np.testing.assert_array_equal(back.clearance, r.clearance)
    assert back.metrics()["team"]["world_collisions"] == r.metrics()["team"]["world_collisions"]
    assert r.metrics()["team"]["world_collisions"] > 0


# --------------------------------------------------------------------------- C. text input


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


ENCODINGS = {
    "latin-1": ("name: café\nlaw: {kg: 2}\n".encode("latin-1"), "byte 0xE9 at line 1, column 10"),
    "utf-16 with BOM": ("name: x\n".encode("utf-16"), "UTF-16"),
    "utf-32 with BOM": ("name: x\n".encode("utf-32"), "UTF-32"),
    "binary garbage": (bytes(range(0x80, 0x100)) * 3, "byte 0x80 at line 1, column 1 (not UTF-8)"),
    "binary with NUL": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary data"),
}


@pytest.mark.parametrize("command", ["run", "validate", "explain"])
@pytest.mark.parametrize("case", ENCODINGS)
def test_a_file_that_is_not_utf8_is_one_clear_line(tmp_path, no_work, command, case):
    data, fragment = ENCODINGS[case]
    path = _write(tmp_path, "bad.yaml", data)
    res = invoke(command, str(path))
    one_line_error(res, str(path), fragment, "expected UTF-8 text, with or without a byte-order")


def test_not_utf8_from_a_real_process_has_no_traceback(tmp_path):
    path = _write(tmp_path, "latin.yaml", "name: Zürich\n".encode("latin-1"))
    proc = python("from formationlab.cli import main; main()", "run", str(path),
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)  # fmt: skip
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert err.strip().count("\n") == 0 and "UTF-8" in err and "Traceback" not in err
    assert [p.name for p in tmp_path.iterdir()] == ["latin.yaml"]


def test_utf8_with_or_without_a_bom_is_read(tmp_path):
    for name, prefix in (("plain.yaml", b""), ("bom.yaml", b"\xef\xbb\xbf")):
        path = _write(tmp_path, name, prefix + "name: zürich\nrobots: {count: 3}\n".encode())
        res = invoke("validate", str(path))
        assert res.exit_code == 0, res.stderr


def _bomb(levels: int = 9, width: int = 9) -> str:
    names = [chr(ord("a") + k) for k in range(levels)]
    lines = [f"{names[0]}: &{names[0]} [" + ", ".join(["x"] * width) + "]"]
    for prev, name in itertools.pairwise(names):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * width) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("command", ["run", "validate", "explain"])
def test_an_alias_bomb_is_refused_in_well_under_a_second(tmp_path, no_work, command):
    path = _write(tmp_path, "bomb.yaml", _bomb().encode())
    start = time.perf_counter()
    res = invoke(command, str(path))
    took = time.perf_counter() - start
    one_line_error(res, str(path), "aliases", "expected aliases adding at most")
    assert took < 2.0


def test_a_recursive_alias_and_deep_nesting_are_refused(tmp_path, no_work):
    path = _write(tmp_path, "loop.yaml", b"world: &w {walls: [*w]}\n")
    one_line_error(invoke("validate", str(path)), "world.walls[1]", "alias")
    path = _write(tmp_path, "deep.yaml", b"law: " + b"[" * 3000 + b"]" * 3000 + b"\n")
    one_line_error(invoke("validate", str(path)), "nested")
    path = _write(tmp_path, "deep2.yaml", b"law: " + b"[" * 150 + b"]" * 150 + b"\n")
    one_line_error(invoke("validate", str(path)), "nested")


def test_a_file_over_10_mb_is_refused_quickly(tmp_path, no_work):
    path = tmp_path / "huge.yaml"
    with path.open("wb") as f:
        f.write(b"name: big\n")
        f.write(b"# padding\n" * (1024 * 1024 + 1))
    start = time.perf_counter()
    one_line_error(invoke("validate", str(path)), str(path), "at most 10 MB")
    assert time.perf_counter() - start < 2.0


def test_alias_bomb_in_set_is_refused(no_work):
    bomb = "[" + ", ".join(["&a [x, x, x, x, x, x, x, x, x, x]"] + ["*a"] * 9) + "]"
    assert len(parse_sets([f"description={bomb}"])["description"]) == 10  # small: fine
    nested = "{" + _bomb(7, 10).replace("\n", ", ")[:-2] + "}"
    res = invoke("run", "line-forward", "--set", f"description={nested}")
    one_line_error(res, "--set description", "aliases")


DUPLICATES = {
    "section twice": ("integration:\n  duration: 5\nlaw: {kg: 2}\nintegration:\n  dt: 0.002\n",
                      "integration: got a second 'integration' at line 4, column 1",
                      "the first is at line 1, column 1"),
    "gain twice": ("law:\n  name: coupled\n  kg: 1.0\n  dg: 2.0\n  kg: 3.0\n",
                   "law.kg: got a second 'kg' at line 5, column 3",
                   "the first is at line 3, column 3"),
    "flow mapping": ("robots: {count: 3, count: 4}\n", "robots.count: got a second 'count'",
                     "line 1"),
    "in a list item": ("world:\n  walls:\n    - {start: [0, 0], end: [1, 0], start: [2, 2]}\n",
                       "world.walls[1].start: got a second 'start' at line 3", "line 3"),
}  # fmt: skip


@pytest.mark.parametrize("case", DUPLICATES)
def test_duplicate_keys_are_refused_with_their_line(tmp_path, no_work, case):
    text, *fragments = DUPLICATES[case]
    path = _write(tmp_path, "dup.yaml", text.encode())
    one_line_error(invoke("run", str(path)), str(path), *fragments)


def test_a_merge_key_may_still_be_overridden(tmp_path):
    text = "x-gains: &g {kg: 2.0, dg: 3.0}\n"
    path = _write(tmp_path, "merge.yaml", (text + "law:\n  <<: *g\n  kg: 4.0\n").encode())
    res = invoke("validate", str(path))
    assert res.exit_code == 2 and "x-gains" in res.stderr  # an unknown top key, not a duplicate
    path = _write(tmp_path, "merge2.yaml", b"law:\n  <<: {kg: 2.0, dg: 3.0}\n  kg: 4.0\n")
    assert invoke("validate", str(path)).exit_code == 0


@pytest.mark.parametrize(
    "text",
    [b"", b"\n\n", b"# only a comment\n\n# and another\n", b"---\n", b"null\n", b"~\n"],
    ids=["empty", "blank lines", "comments", "document marker", "null", "tilde"],
)
def test_an_empty_file_is_refused(tmp_path, no_work, text):
    path = _write(tmp_path, "empty.yaml", text)
    out = tmp_path / "out"
    res = invoke("run", str(path), "--out", str(out))
    one_line_error(res, str(path), "an empty document", "write {} to use every default")
    assert not out.exists()


def test_an_explicit_empty_mapping_means_every_default(tmp_path):
    path = _write(tmp_path, "defaults.yaml", b"# all defaults\n{}\n")
    res = invoke("validate", str(path))
    assert res.exit_code == 0, res.stderr


def test_python_tags_and_syntax_errors_keep_their_messages(tmp_path, no_work):
    path = _write(tmp_path, "tag.yaml", b"seed: !!python/name:os.system\n")
    one_line_error(invoke("run", str(path)), "invalid YAML at line 1, column 7", "valid YAML",
                   "could not determine a constructor")  # fmt: skip
    path = _write(tmp_path, "syntax.yaml", b"law:\n  kg: [1, 2\n")
    one_line_error(invoke("run", str(path)), "invalid YAML at line", "expected valid YAML")


# --------------------------------------------------------------------------- D. command line


@pytest.mark.parametrize("margin", ["-1", "0", "0.5", "10.5", "1e9", "nan", "inf"])
def test_tune_refuses_a_margin_outside_1_to_10(tmp_path, no_work, margin):
    out = tmp_path / "tuned.yaml"
    res = invoke("tune", "line-forward", "--margin", margin, "--out", str(out))
    one_line_error(res, "--margin", "expected a number from 1 (no margin) to 10")
    assert list(tmp_path.iterdir()) == []


def test_tune_refuses_bad_bounds_up_front(no_work):
    one_line_error(invoke("tune", "line-forward", "--min", "2", "--max", "1"), "--min/--max")
    one_line_error(invoke("tune", "line-forward", "--min", "0"), "--min/--max")


def test_tune_exits_1_when_no_stable_setting_is_found(tmp_path):
    out = tmp_path / "tuned.yaml"
    res = invoke(
        "tune", "line-forward", "--set", "integration.control_period=0.8",
        "--set", "integration.duration=20", "--margin", "1", "--gains", "kg",
        "--min", "5", "--max", "10", "--out", str(out),
    )  # fmt: skip
    assert res.exit_code == 1, res.stdout + res.stderr
    assert "no stable setting found" in res.stdout
    assert "Traceback" not in res.stdout + res.stderr
    assert yaml.safe_load(out.read_text())["law"]["name"] == "coupled"  # still written


def test_tune_exits_0_with_a_stable_setting(tmp_path):
    res = invoke("tune", "line-forward", "--set", "integration.duration=10", "--gains", "kg,dg",
                 "--margin", "1.5")  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    assert "no stable setting" not in res.stdout


def test_compare_exits_1_when_a_run_diverged(tmp_path):
    out = tmp_path / "cmp"
    res = invoke("compare", "line-forward", "--out", str(out), "--set", "integration.duration=40",
                 "--vary", "integration.control_period=0.01,0.8")  # fmt: skip
    assert res.exit_code == 1, res.stdout + res.stderr
    rows = (out / "compare.csv").read_text().splitlines()
    assert len(rows) == 3 and (out / "report.html").is_file()  # still written


def test_compare_exits_0_when_every_run_is_fine(tmp_path):
    res = invoke("compare", "line-forward", "--out", str(tmp_path / "c"), *SHORT,
                 "--vary", "law.kg=1,2")  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr


@pytest.fixture
def plain_stderr(monkeypatch):
    """stderr is not a terminal, and progress lines come at every update."""
    monkeypatch.setattr(cli, "_err", Console(stderr=True, force_terminal=False))
    monkeypatch.setattr(cli, "PLAIN_EVERY", 0.0)


def test_compare_prints_plain_progress_lines_when_stderr_is_not_a_terminal(tmp_path, plain_stderr):
    res = invoke("compare", "line-forward", "--out", str(tmp_path / "c"), *SHORT,
                 "--vary", "law.kg=0.5,1,1.5,2,2.5", "--vary", "law.kf=0,1")  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert lines, "no progress at all"
    rate = r"(, [\d.e+-]+ runs/s)?"  # from the second update on
    assert all(re.fullmatch(rf"compare: \d+/10 runs{rate}, ETA \d+ s", x) for x in lines[:-1])
    assert any("runs/s" in x for x in lines[:-1]), lines
    assert re.fullmatch(r"compare: 10/10 runs in \d+ s", lines[-1])
    assert "\x1b" not in res.stderr  # no terminal control codes


def test_tune_prints_plain_progress_lines_when_stderr_is_not_a_terminal(plain_stderr):
    res = invoke("tune", "line-forward", "--set", "integration.duration=5", "--gains", "kg",
                 "--margin", "1")  # fmt: skip
    assert res.exit_code in (0, 1), res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert any(re.fullmatch(r"tune: \d+/21 steps(, [\d.e+-]+ steps/s)?, ETA \d+ s", x)
               for x in lines), lines  # fmt: skip
    assert re.fullmatch(r"tune: 21/21 steps in \d+ s", lines[-1])


def test_no_progress_lines_at_the_default_rate_for_a_short_job(tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "_err", Console(stderr=True, force_terminal=False))
    res = invoke("compare", "line-forward", "--out", str(tmp_path / "c"), *SHORT,
                 "--vary", "law.kg=1,2")  # fmt: skip
    assert res.exit_code == 0 and res.stderr == ""


def test_on_a_terminal_compare_shows_runs_done_of_total_and_the_time_left(tmp_path, monkeypatch):
    import io

    screen = io.StringIO()
    monkeypatch.setattr(cli, "_err", Console(file=screen, force_terminal=True, width=150))
    res = invoke("compare", "line-forward", "--out", str(tmp_path / "c"), *SHORT,
                 "--vary", "law.kg=0.5,1,1.5,2,2.5,3")  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", screen.getvalue())  # without colours
    assert re.search(r"\b[1-5]/6 runs", text), text[-500:]
    assert "ETA" in text and "running line-forward: 6 settings" in text
    assert re.search(r"[\d.]+ runs/s", text), text[-500:]


def test_compares_shard_runner_reports_progress_and_gives_the_same_results():
    import formationlab.simulation
    from formationlab.sweep import parse_axis, plan_runs, simulate_runs

    base = formationlab.simulation.to_scenario("line-forward").with_overrides(
        {"integration.duration": 1.0}
    )
    runs = plan_runs(base, [parse_axis("law.kg=0.5:2.5:9", "--grid")])
    calls: list[tuple[int, int]] = []
    reported = simulate_runs(base, runs, progress=lambda d, t: calls.append((d, t)))
    whole = formationlab.simulation.simulate_batch([base.with_overrides(r.values) for r in runs])
    assert list(reported) == list(whole)
    assert calls[0] == (0, 9) and calls[-1] == (9, 9) and len(calls) > 2
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


def test_set_takes_the_bracket_form_that_error_messages_print():
    assert parse_sets(["world.walls[1].doors[2].width=3", "robots.2.m=4"]) == {
        "world.walls.1.doors.2.width": 3,
        "robots.2.m": 4,
    }
    for bad in ("world.walls[x].length=1", "world.walls[1.length=1", "world..walls=1",
                "[1].m=2"):  # fmt: skip
        with pytest.raises(ConfigError, match=r"--set: got .*expected a key path like"):
            parse_sets([bad])


def test_a_field_copied_from_an_error_message_works_in_set(tmp_path):
    res = invoke("run", "door-crossing", "--out", str(tmp_path / "a"), "-q",
                 "--set", "world.walls.1.doors.1.width=1.0")  # fmt: skip
    line = one_line_error(res, "world.walls[1].doors[1].width: got 1.0")
    field = line.removeprefix("error: ").split(": got ")[0].split(": ")[-1]
    assert field == "world.walls[1].doors[1].width"
    out = tmp_path / "b"
    res = invoke("run", "door-crossing", "--out", str(out), "-q", "--no-plots",
                 "--set", f"{field}=4.5", "--set", "integration.duration=5")  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    resolved = yaml.safe_load((out / "scenario.yaml").read_text())
    assert resolved["world"]["walls"][0]["doors"][0]["width"] == 4.5
    res = invoke("explain", "door-crossing", "--set", "robots[2].m=-1")
    one_line_error(res, "robots[2].m: got -1")


def test_vary_takes_the_bracket_form_too(tmp_path):
    from formationlab.compare import parse_vary

    assert [(a.key, list(a.values)) for a in parse_vary(["robots[1].m=1,2"])] == [
        ("robots.1.m", [1, 2])
    ]
