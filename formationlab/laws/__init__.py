"""The decentralized formation control laws, registered by name in :data:`LAWS`."""

from formationlab.laws import coupled, passivity, saturated  # noqa: F401  (register the laws)
from formationlab.laws.base import (
    LAW_SIGNATURE,
    LAWS,
    GainSpec,
    Law,
    LinearLaw,
    as_matrix,
    get_law,
    law_names,
    register_law,
)

__all__ = [
    "LAWS",
    "LAW_SIGNATURE",
    "GainSpec",
    "Law",
    "LinearLaw",
    "as_matrix",
    "get_law",
    "law_names",
    "register_law",
]
