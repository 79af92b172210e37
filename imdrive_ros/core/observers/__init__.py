"""Observers (estimators) behind one interface: :class:`base.Estimator`."""

from .base import AdaptationGate, Estimate, Estimator
from .current_model import CurrentModelObserver, make_estimator

__all__ = ["AdaptationGate", "Estimate", "Estimator", "CurrentModelObserver", "make_estimator"]
