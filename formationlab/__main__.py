"""``python -m formationlab`` runs the command line."""

from formationlab.cli import main

main()
