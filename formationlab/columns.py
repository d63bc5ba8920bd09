"""Column names shared by the engine, the results and the files (defined in :mod:`.layout`)."""

from formationlab.layout import FRAME_COLUMNS, LOG_COLUMNS

__all__ = ["FRAME_COLUMNS", "LOG_COLUMNS"]
