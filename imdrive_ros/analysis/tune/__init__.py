"""``imdrive tune``: an observer's normalised gains tuned on sweep cases (issue 12).

- :mod:`.space`: the search space of each observer (normalised coordinates, their boxes
  inside the parameter rules) and the rules a candidate must keep before it runs;
- :mod:`.optim`: the optimisers on the unit cube with one ask/tell interface: ES-PSO
  (Eagle Strategy: Lévy flights by Mantegna's algorithm, then a PSO local search) and
  CMA-ES (the ``cma`` package), deterministic for a seed;
- :mod:`.run`: the run (training, validation, test; the case cache, the trial table,
  resume);
- :mod:`.outputs`: the overlays, ``scores.json``/``scores.md``, ``convergence.png``.

The objective is fixed in the core (``core.metrics``): the mean over the training cases
of J = mean steady RMS(e) + 0.1·run max |e| (1000 for a diverged case). The method,
the sets and the budget of the fair comparison are in ``docs/tuning.md``.
"""

from .optim import CMAES, ESPSO, levy_steps, make_optimizer, mantegna_sigma
from .run import TuneConfig, tune
from .space import SPACES, Space, space_for

__all__ = [
    "CMAES",
    "ESPSO",
    "SPACES",
    "Space",
    "TuneConfig",
    "levy_steps",
    "make_optimizer",
    "mantegna_sigma",
    "space_for",
    "tune",
]
