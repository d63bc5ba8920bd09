"""Analysis: closed-form bounds per mode, a linear predictor of any setting, tuning."""

from formationlab.analysis.bounds import CriticalValues, critical_values
from formationlab.analysis.explain import explanation
from formationlab.analysis.predict import Prediction, predict
from formationlab.analysis.stability import (
    ModeBounds,
    closed_form,
    delay_margin,
    mode_gains,
    sampling_bound,
    stability_report,
)
from formationlab.analysis.tune import TuneResult, tune

__all__ = [
    "CriticalValues",
    "ModeBounds",
    "Prediction",
    "TuneResult",
    "closed_form",
    "critical_values",
    "delay_margin",
    "explanation",
    "mode_gains",
    "predict",
    "sampling_bound",
    "stability_report",
    "tune",
]
