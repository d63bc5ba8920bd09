"""The command line: exit codes, error lines, files written (and not written)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from formationlab.cli import app

BAD = sorted((Path(__file__).parent / "bad_scenarios").glob("*.yaml"))
SHORT = ["--set", "integration.duration=3"]


def invoke(*args: str):
    return CliRunner().invoke(app, list(args), catch_exceptions=False)


def test_corpus_reaches_every_section_of_the_schema():
    """Every top-level section a user writes has a bad file whose error names it (what
    'large enough' means for this corpus), and every file says what it expects."""
    from formationlab.scenario import Scenario

    expected = [p.read_text(encoding="utf-8").splitlines()[0] for p in BAD]
    assert all(line.startswith("# expect: ") for line in expected)
    named = {
        line.removeprefix("# expect: ").split(".")[0].split("[")[0].strip() for line in expected
    }
    sections = {"robots", "law", "topology", "formation", "initial", "comms", "integration",
                "world", "plan", "seed"}  # fmt: skip
    assert sections <= set(Scenario.model_fields)
    assert sections <= named, sections - named


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_scenario_exits_2_with_one_clear_line_and_no_files(path, tmp_path):
    expected = path.read_text(encoding="utf-8").splitlines()[0].removeprefix("# expect: ")
    out = tmp_path / "out"
    res = invoke("run", str(path), "--out", str(out))
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ")
    assert expected in lines[0]
    assert "Traceback" not in res.stderr + res.stdout
    assert not out.exists()


def test_bad_scenario_from_a_real_process_has_no_traceback(tmp_path):
    """The installed entry point, not just the typer app, keeps errors to one line."""
    bad = BAD[0]
    proc = subprocess.run(
        [sys.executable, "-m", "formationlab", "run", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_run_writes_the_files_and_reruns_byte_identically(tmp_path):
    first = tmp_path / "a"
    res = invoke("run", "line-forward", "--out", str(first), "-q", *SHORT)
    assert res.exit_code == 0, res.stdout
    for name in ("trajectory.parquet", "metrics.json", "scenario.yaml"):
        assert (first / name).is_file()
    second = tmp_path / "b"
    res = invoke("run", str(first / "scenario.yaml"), "--out", str(second), "-q")
    assert res.exit_code == 0
    assert (first / "trajectory.parquet").read_bytes() == (
        second / "trajectory.parquet"
    ).read_bytes()
    assert (first / "scenario.yaml").read_text() == (second / "scenario.yaml").read_text()


def test_set_overrides_reach_the_engine(tmp_path):
    invoke("run", "line-forward", "--out", str(tmp_path / "a"), "-q", *SHORT)
    invoke("run", "line-forward", "--out", str(tmp_path / "b"), "-q", *SHORT, "--set", "law.kg=3")
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())["team"]
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())["team"]
    assert a["rms_error_m"] != b["rms_error_m"]
    resolved = yaml.safe_load((tmp_path / "b" / "scenario.yaml").read_text())
    assert resolved["law"]["kg"] == 3.0


def test_set_unknown_key_path_suggests(tmp_path):
    res = invoke("run", "line-forward", "--out", str(tmp_path / "x"), "--set", "comms.lattency=1")
    assert res.exit_code == 2
    assert "comms.lattency" in res.stderr and "did you mean 'latency_own'" in res.stderr
    assert not (tmp_path / "x").exists()


def test_diverged_run_exits_1_and_still_writes(tmp_path):
    out = tmp_path / "d"
    res = invoke(
        "run", "line-forward", "--out", str(out), "-q", "--set", "integration.control_period=0.8",
        "--set", "integration.duration=40",
    )  # fmt: skip
    assert res.exit_code == 1
    assert json.loads((out / "metrics.json").read_text())["team"]["diverged"] is True


def test_validate_and_schema():
    assert invoke("validate", "line-forward").exit_code == 0
    res = invoke("validate", str(BAD[5]))
    assert res.exit_code == 2
    schema = json.loads(invoke("schema").stdout)
    assert "robots" in schema["properties"] and "law" in schema["properties"]


def test_scenarios_lists_the_catalogue():
    from formationlab.catalogue import scenario_names

    res = invoke("scenarios")
    assert res.exit_code == 0
    for name in scenario_names():
        assert name in res.stdout


def test_compare_grid_writes_rows_and_plots(tmp_path):
    out = tmp_path / "cmp"
    res = invoke(
        "compare", "line-forward", "--out", str(out), "--set", "integration.duration=8",
        "--vary", "law.kg=0.5,1,2", "--vary", "law.kf=0,0.5,1",
    )  # fmt: skip
    assert res.exit_code == 0, res.stdout + res.stderr
    lines = (out / "compare.csv").read_text().strip().splitlines()
    assert len(lines) == 1 + 9
    header = lines[0].split(",")
    assert header[:2] == ["law.kg", "law.kf"] and "final_error_m" in header
    for name in ("compare_errors.png", "compare_trajectories.png", "report.html"):
        assert (out / name).is_file()
    assert (out / "compare_errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_bad_vary_is_exit_2(tmp_path):
    res = invoke("compare", "line-forward", "--out", str(tmp_path / "c"), "--vary", "law.kgg=1,2")
    assert res.exit_code == 2
    assert "did you mean 'kg'" in res.stderr
    assert not (tmp_path / "c").exists()


def test_run_with_animation_writes_report_images_and_frames(tmp_path):
    from PIL import Image, ImageSequence

    out = tmp_path / "r"
    res = invoke("run", "line-forward", "--out", str(out), "-q", *SHORT, "--animate", "gif")
    assert res.exit_code == 0, res.stdout + res.stderr
    for name in ("trajectories.png", "errors.png", "heading_speed.png", "inputs.png"):
        with Image.open(out / name) as img:
            assert img.format == "PNG" and img.size[0] > 100
    with Image.open(out / "animation.gif") as gif:
        frames = sum(1 for _ in ImageSequence.Iterator(gif))
    assert frames > 1
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and 'src="http' not in html


def test_compare_set_overrides_reach_every_row_also_a_new_law(tmp_path):
    """`--set law.kg=3 --set law.kf=2 --vary law.name=coupled,saturated`: the saturated row
    keeps the fixed gains (it used to fall back silently to the saturated defaults)."""
    from formationlab.catalogue import get_scenario
    from formationlab.compare import compare, parse_vary

    base = get_scenario("line-forward").with_overrides({"integration.duration": 2.0})
    grid = parse_vary(["law.name=coupled,saturated"])
    cmp = compare(base, grid, fixed={"law.kg": 3.0, "law.kf": 2.0})
    laws = [r.scenario["law"] for r in cmp.results]
    assert [law["name"] for law in laws] == ["coupled", "saturated"]
    assert all(law["kg"] == 3.0 and law["kf"] == 2.0 for law in laws)
    # a fixed gain a row's law does not have: refused, naming the row, nothing written
    out = tmp_path / "cmp"
    res = CliRunner().invoke(
        app,
        ["compare", "line-forward", "--set", "law.dg=3", "--vary", "law.name=coupled,saturated",
         "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "law.dg: got 'dg'" in lines[0]
    assert "in the run law.name=saturated" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--port", "99999"], "--port: got 99999, expected a port number from 0 to 65535"),
        (["door-crosing"], "did you mean 'door-crossing'"),
    ],
)
def test_dashboard_bad_input_is_one_line_exit_2_before_serving(args, needle):
    res = CliRunner().invoke(app, ["dashboard", *args, "--no-browser"])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
