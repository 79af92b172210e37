"""The estimators of the project in one table: name, label, whether it needs the measured
speed, and where its class lives. The CLI, the nodes, ``imdrive compare`` and the
parameter rules all read it; nothing else names an estimator.

Classes are imported on first use, so reading the table loads no observer module.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class EstimatorInfo:
    name: str  # estimator.type
    label: str  # how tables and plots name it
    needs_speed: bool  # true: runs on the measured speed (sensored drives only)
    module: str  # module under imdrive_ros.core.observers
    cls: str
    compared: bool  # one of the observers `imdrive compare` runs by default

    def make(self, params):
        """A new estimator of this kind for ``params``."""
        mod = importlib.import_module(f".observers.{self.module}", __package__)
        return getattr(mod, self.cls)(params)


ESTIMATORS: dict[str, EstimatorInfo] = {
    e.name: e
    for e in (
        EstimatorInfo("asmo", "ASMO (§3)", False, "asmo", "ASMO", True),
        EstimatorInfo(
            "current_model",
            "current model (sensored)",
            True,
            "current_model",
            "CurrentModelObserver",
            False,
        ),
        EstimatorInfo("mras", "MRAS (Schauder)", False, "mras", "MRAS", True),
        EstimatorInfo(
            "luenberger", "Luenberger (Kubota, mod.)", False, "luenberger", "Luenberger", True
        ),
        EstimatorInfo("ekf", "EKF", False, "ekf", "EKF", True),
        EstimatorInfo("smo", "textbook SMO", False, "smo_textbook", "TextbookSMO", True),
    )
}
COMPARED = tuple(n for n, e in ESTIMATORS.items() if e.compared)


def estimator_info(name: str) -> EstimatorInfo:
    """The table row of ``name``; ValueError naming the known ones otherwise."""
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ValueError(
            f"estimator.type = {name!r}: no such estimator; known: {', '.join(ESTIMATORS)}"
        ) from None


def make_estimator(params):
    """The estimator named by ``estimator.type``."""
    return estimator_info(params.estimator.type).make(params)
