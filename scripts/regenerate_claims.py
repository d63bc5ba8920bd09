"""Put the claims table of a ``formationlab reproduce`` run into docs/analysis.md.

Usage: ``formationlab reproduce --out runs/reproduce`` then
``.venv/bin/python scripts/regenerate_claims.py runs/reproduce``: the table between the
``<!-- reproduce:claims -->`` markers is replaced by the run's ``claims.md``, and the line
after the start marker records when and with how many seeds it was measured.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "analysis.md"
BEGIN, END = "<!-- reproduce:claims -->", "<!-- /reproduce:claims -->"


def main(run_dir: str) -> None:
    run = Path(run_dir)
    table = (run / "claims.md").read_text(encoding="utf-8")
    rows = list(csv.DictReader((run / "results.csv").open(encoding="utf-8")))
    seeds = len({r["seed"] for r in rows})
    stamp = (f"Measured {time.strftime('%Y-%m-%d', time.gmtime())}: {len(rows)} runs, "
             f"{seeds} seeds per cell.")  # fmt: skip
    text = DOC.read_text(encoding="utf-8")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(f"{head}{BEGIN}\n{stamp}\n\n{table}{END}{tail}", encoding="utf-8")
    print(f"{DOC}: {len(table.splitlines()) - 2} claims")


if __name__ == "__main__":
    main(sys.argv[1])
