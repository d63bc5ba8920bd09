"""Analysis tools: closed-form stability bounds per ring mode (more to come: sweeps, tuning)."""

from formationlab.analysis.stability import (
    ModeBounds,
    delay_margin,
    mode_gains,
    sampling_bound,
    stability_report,
)

__all__ = ["ModeBounds", "delay_margin", "mode_gains", "sampling_bound", "stability_report"]
