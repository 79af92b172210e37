"""Observers (estimators) behind one interface: :class:`base.Estimator`."""

from ..registry import ESTIMATORS, EstimatorInfo, estimator_info, make_estimator
from .base import AdaptationGate, Estimate, Estimator
from .current_model import CurrentModelObserver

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
