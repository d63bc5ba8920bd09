"""Analysis: closed-form bounds per ring mode, and a linear predictor of any setting."""

from formationlab.analysis.predict import Prediction, predict
from formationlab.analysis.stability import (
    ModeBounds,
    delay_margin,
    mode_gains,
    sampling_bound,
    stability_report,
)

__all__ = [
    "ModeBounds",
    "Prediction",
    "delay_margin",
    "mode_gains",
    "predict",
    "sampling_bound",
    "stability_report",
]
