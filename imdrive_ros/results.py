"""The record of one offline run (:func:`imdrive_ros.sim.simulate`), apart from the simulator:
numpy and the core's parameter and scenario records only, so that a process that plots or
stores a run (the forked plotting child of ``imdrive simulate``) can unpickle it without
loading the simulator and numba (measured: 0.5 s of that child's time, the last thing
``imdrive simulate`` waited for)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .core.params import Params
from .core.scenario import Scenario


@dataclass
class SimResult:
    """Per-sample arrays (index k), the inputs of the run and its wall time."""

    params: Params
    scenario: Scenario
    sensored: bool
    t_ns: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    health: list[tuple[int, bool, str]] = field(
        default_factory=list
    )  # (k, gate_open, reason) on change
    wall_s: float = 0.0
    error: str | None = None  # set when the run stopped early (data kept up to there)

    @property
    def t(self) -> np.ndarray:
        return self.t_ns * 1e-9

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def n(self) -> int:
        return len(self.t_ns)
