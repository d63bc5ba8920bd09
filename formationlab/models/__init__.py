"""Robot models, registered by name in :data:`MODELS` (see :mod:`formationlab.models.base`)."""

# register the built-in models (diff_drive imports unicycle, so the default comes first)
from formationlab.models import diff_drive, double_integrator, unicycle  # noqa: F401
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    HAND_SIGNATURE,
    MODELS,
    VIEW_SIGNATURE,
    RobotModel,
    get_model,
    model_names,
    register_model,
)

__all__ = [
    "ACTUATE_SIGNATURE",
    "ADVANCE_SIGNATURE",
    "HAND_SIGNATURE",
    "MODELS",
    "VIEW_SIGNATURE",
    "RobotModel",
    "get_model",
    "model_names",
    "register_model",
]
