"""Generated documentation stays in step with the code; the README's example runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_scenario_reference_is_up_to_date():
    from formationlab.schema_docs import scenario_reference

    committed = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert committed == scenario_reference(), "run: python scripts/make_scenario_docs.py"


def test_scenario_reference_documents_every_field():
    from formationlab.scenario import Scenario, inner_model

    text = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")

    def walk(model, prefix):
        for name, field in model.model_fields.items():
            path = prefix + name
            assert f"`{path}`" in text or f"`{path.replace('[k]', '')}`" in text, path
            sub = inner_model(field.annotation)
            if sub is not None and sub is not model:
                is_list = "list" in str(field.annotation)
                walk(sub, path + ("[k]." if is_list else "."))

    walk(Scenario, "")


def test_readme_starts_with_the_two_commands():
    head = (ROOT / "README.md").read_text(encoding="utf-8").split("\n## ")[0]
    commands = re.findall(r"^make (\w+)", head, flags=re.M)
    assert commands == ["demo", "test"]


def test_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = re.search(r"## Use it from Python\n\n```python\n(.*?)```", text, flags=re.S).group(1)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "line-saturated" / "trajectory.parquet").is_file()
