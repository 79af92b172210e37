"""Observers (estimators) behind one interface: :class:`base.Estimator`.

The package loads lazily: importing it (or :mod:`.spec`, the light declaration of an
observer) loads no kernels; the classes below are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ..registry import ESTIMATORS, EstimatorInfo, estimator_info, make_estimator

if TYPE_CHECKING:
    from .base import AdaptationGate, Estimate, Estimator
    from .current_model import CurrentModelObserver

_LAZY = {
    "AdaptationGate": ".base",
    "Estimate": ".base",
    "Estimator": ".base",
    "CurrentModelObserver": ".current_model",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ESTIMATORS",
    "AdaptationGate",
    "CurrentModelObserver",
    "Estimate",
    "Estimator",
    "EstimatorInfo",
    "estimator_info",
    "make_estimator",
]
