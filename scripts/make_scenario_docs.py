"""Write docs/scenarios.md from the scenario schema (run after changing the schema)."""

from pathlib import Path

from formationlab.schema_docs import scenario_reference

if __name__ == "__main__":
    target = Path(__file__).resolve().parent.parent / "docs" / "scenarios.md"
    target.write_text(scenario_reference(), encoding="utf-8")
    print(f"wrote {target}")
