"""The estimators of the project in one table: name, label, whether it needs the measured
speed, and where its class lives. The CLI, the nodes, ``imdrive compare`` and the
parameter rules all read it; nothing else names an estimator.

The table is generated from the observers' specs (each observer module's ``SPEC``,
:mod:`.observers.spec`) by ``python -m imdrive_ros.core.observers.generate``, so that
reading it loads no observer module (no kernels): classes and specs are imported on first
use (:meth:`EstimatorInfo.make`, :meth:`EstimatorInfo.spec`).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

# spec() and make() return Any: the registry sits below the observers and the parameters
# (it imports neither, not even for types: tests/test_layout.py counts every import)


@dataclass(frozen=True)
class EstimatorInfo:
    name: str  # estimator.type
    label: str  # how tables and plots name it
    needs_speed: bool  # true: runs on the measured speed (sensored drives only)
    module: str  # module under imdrive_ros.core.observers
    cls: str
    compared: bool  # one of the observers `imdrive compare` runs by default
    linearised: bool = False  # has a linearised map (`imdrive stability`)
    tunable: bool = False  # has a search space (`imdrive tune`)

    def spec(self) -> Any:
        """The observer's :class:`~.observers.spec.ObserverSpec` (imports its module)."""
        return importlib.import_module(f".observers.{self.module}", __package__).SPEC

    def make(self, params: Any) -> Any:
        """A new estimator of this kind for ``params``."""
        mod = importlib.import_module(f".observers.{self.module}", __package__)
        return getattr(mod, self.cls)(params)


# --- generated from the observer specs (python -m imdrive_ros.core.observers.generate): do not edit
# fmt: off
_ROWS = (
    EstimatorInfo("asmo", "ASMO (§3)", False, "asmo", "ASMO", True, True, True),
    EstimatorInfo("current_model", "current model (sensored)", True, "current_model", "CurrentModelObserver", False, False, False),
    EstimatorInfo("mras", "MRAS (Schauder)", False, "mras", "MRAS", True, True, True),
    EstimatorInfo("luenberger", "Luenberger (Kubota, mod.)", False, "luenberger", "Luenberger", True, True, True),
    EstimatorInfo("ekf", "EKF", False, "ekf", "EKF", True, True, True),
    EstimatorInfo("smo", "textbook SMO", False, "smo_textbook", "TextbookSMO", True, True, True),
)
# fmt: on
# --- end of the generated table
ESTIMATORS: dict[str, EstimatorInfo] = {e.name: e for e in _ROWS}
COMPARED = tuple(n for n, e in ESTIMATORS.items() if e.compared)
LINEARISED = tuple(n for n, e in ESTIMATORS.items() if e.linearised)
TUNABLE = tuple(n for n, e in ESTIMATORS.items() if e.tunable)


def estimator_info(name: str) -> EstimatorInfo:
    """The table row of ``name``; ValueError naming the known ones otherwise."""
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ValueError(
            f"estimator.type = {name!r}: no such estimator; known: {', '.join(ESTIMATORS)}"
        ) from None


def make_estimator(params: Any) -> Any:
    """The estimator named by ``estimator.type``."""
    return estimator_info(params.estimator.type).make(params)
