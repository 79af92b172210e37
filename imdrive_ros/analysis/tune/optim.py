"""The optimisers of ``imdrive tune``, on the unit cube [0, 1]^d (pure numpy, no I/O).

Both have the same ask/tell interface: :meth:`ask` gives one generation (a ``(popsize, d)``
array of candidates), :meth:`tell` takes their fitness (lower is better) in the same
order. Each is a deterministic function of its seed and the fitness values told, so a run
is rebuilt after a kill by asking again and telling the recorded values (``run.py``); no
optimiser state is ever written to disk.

- :class:`ESPSO`: Eagle Strategy (Yang & Deb, 2010) with a particle swarm as the local
  optimiser. The budget is cut into cycles of ``cycle_gens`` generations; each cycle spends
  ``global_share`` of its generations (30 % by default, at least one) on the **global
  stage**: ``popsize`` walkers start at the best point found so far (the first cycle: at
  ``x0``) and take Lévy-flight steps ``alpha``·L, L drawn per coordinate by Mantegna's
  algorithm with exponent ``beta`` = 1.5 (:func:`levy_steps`), folded back into the cube
  at its faces; every position is evaluated and the best is kept. The rest of the cycle is
  the **local stage**: a constriction-factor PSO (Clerc & Kennedy: chi = 0.7298,
  c1 = c2 = 2.05, |v| <= 0.2) whose swarm starts as a Gaussian cloud (sigma
  ``swarm_sigma``) around the best point and whose social attractor is the global best, so
  the local result is accepted exactly when it improves on the best.
- :class:`CMAES`: ``cma.CMAEvolutionStrategy`` (the anchor), bounds [0, 1] (its
  BoundTransform), start at ``x0`` with step ``sigma0`` = 0.25, the same population; its
  normal draws come from a ``numpy.random.RandomState(seed)`` of its own (option
  ``randn``), so nothing else in the process can disturb them. Its stopping rules are not
  used: a run ends when its budget is spent, like the ES-PSO's.

Budget: ``budget // popsize`` generations of ``popsize`` candidates (the same for both).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

CHI, C1, C2, V_MAX = 0.7298, 2.05, 2.05, 0.2  # constriction PSO (Clerc & Kennedy 2002)


def mantegna_sigma(beta: float) -> float:
    """sigma_u of Mantegna's algorithm: [Gamma(1+b) sin(pi b/2) / (Gamma((1+b)/2) b
    2^((b-1)/2))]^(1/b), which gives u/|v|^(1/b) the tails of the standard symmetric
    Lévy-stable law, P(|L| > t) ~ (2/pi) Gamma(b) sin(pi b/2) t^-b."""
    num = math.gamma(1.0 + beta) * math.sin(math.pi * beta / 2.0)
    den = math.gamma((1.0 + beta) / 2.0) * beta * 2.0 ** ((beta - 1.0) / 2.0)
    return (num / den) ** (1.0 / beta)


def levy_tail(beta: float) -> float:
    """The tail constant C of P(|L| > t) ~ C t^-beta (two-sided), (2/pi) Gamma(b) sin(pi b/2)."""
    return 2.0 / math.pi * math.gamma(beta) * math.sin(math.pi * beta / 2.0)


def levy_steps(rng: np.random.Generator, beta: float, size: int | tuple[int, ...]) -> np.ndarray:
    """Lévy-flight steps by Mantegna's algorithm: u/|v|^(1/beta), u ~ N(0, sigma_u^2),
    v ~ N(0, 1)."""
    u = rng.normal(0.0, mantegna_sigma(beta), size)
    v = np.maximum(np.abs(rng.normal(0.0, 1.0, size)), 1e-12)
    return u / v ** (1.0 / beta)


def fold(x: np.ndarray) -> np.ndarray:
    """Reflect coordinates into [0, 1] at the faces (a walker leaving the cube comes back)."""
    y = np.mod(x, 2.0)
    return np.where(y > 1.0, 2.0 - y, y)


def stage_schedule(n_gen: int, cycle_gens: int, global_share: float) -> list[tuple[str, bool]]:
    """(stage, first generation of its stage) per generation: cycles of about
    ``cycle_gens`` generations, each ``global_share`` Lévy ('levy', at least one) then PSO
    ('pso', at least one when the cycle has two or more)."""
    n_cyc = max(1, round(n_gen / max(cycle_gens, 1)))
    sizes = [n_gen // n_cyc + (1 if c < n_gen % n_cyc else 0) for c in range(n_cyc)]
    out: list[tuple[str, bool]] = []
    for n in sizes:
        if n <= 0:
            continue
        g = min(n, max(1, round(global_share * n)))
        if g == n and n >= 2:
            g = n - 1
        out += [("levy", i == 0) for i in range(g)]
        out += [("pso", i == 0) for i in range(n - g)]
    return out


class _Base:
    name = ""

    def __init__(self, dim: int, budget: int, popsize: int):
        if dim < 1 or popsize < 2 or budget < popsize:
            raise ValueError(
                f"dim = {dim}, popsize = {popsize}, budget = {budget}: need dim >= 1, "
                "popsize >= 2 and budget >= popsize"
            )
        self.dim, self.popsize = dim, popsize
        self.n_gen = budget // popsize
        self.gen = 0
        self.best_x: np.ndarray | None = None
        self.best_f = math.inf

    @property
    def done(self) -> bool:
        return self.gen >= self.n_gen

    def stage(self) -> str:
        """Name of the stage of the next generation."""
        return self.name

    def _keep_best(self, X: np.ndarray, f: np.ndarray) -> None:
        i = int(np.argmin(f))
        if f[i] < self.best_f:
            self.best_f, self.best_x = float(f[i]), X[i].copy()


class Swarm:
    """A constriction-factor particle swarm on the unit cube (the ES-PSO's local stage):
    v <- chi (v + c1 r1 (p - x) + c2 r2 (g - x)), |v| <= V_MAX, x <- x + v, clipped to the
    cube with the velocity zeroed where clipped; p the particles' bests, g the attractor
    (the best known point)."""

    def __init__(self, n: int, dim: int):
        self.n, self.dim = n, dim
        self.X = self.V = self.P = np.empty((0, dim))
        self.P_f = np.empty(0)

    @property
    def started(self) -> bool:
        return self.P_f.size > 0

    def start(self, rng: np.random.Generator, centre: np.ndarray, sigma: float) -> np.ndarray:
        """A Gaussian cloud (sigma) around ``centre``, folded into the cube."""
        self.X = fold(centre + sigma * rng.standard_normal((self.n, self.dim)))
        self.V = 0.5 * sigma * rng.standard_normal((self.n, self.dim))
        self.P, self.P_f = self.X.copy(), np.full(self.n, math.inf)
        return self.X.copy()

    def step(self, rng: np.random.Generator, g: np.ndarray) -> np.ndarray:
        """The next positions (attractor ``g``)."""
        r1, r2 = rng.random((self.n, self.dim)), rng.random((self.n, self.dim))
        V = CHI * (self.V + C1 * r1 * (self.P - self.X) + C2 * r2 * (g - self.X))
        V = np.clip(V, -V_MAX, V_MAX)
        X = self.X + V
        out = (X < 0.0) | (X > 1.0)
        self.V = np.where(out, 0.0, V)
        self.X = np.clip(X, 0.0, 1.0)
        return self.X.copy()

    def update(self, f: np.ndarray) -> None:
        """The fitness of the current positions: the particles' bests."""
        better = f < self.P_f
        self.P[better], self.P_f[better] = self.X[better], f[better]

    def best(self) -> np.ndarray:
        return self.P[int(np.argmin(self.P_f))]


class ESPSO(_Base):
    """Eagle Strategy with a PSO local stage (see the module docstring)."""

    name = "es-pso"

    def __init__(
        self,
        dim: int,
        budget: int,
        popsize: int,
        seed: int,
        x0: ArrayLike | None = None,
        *,
        global_share: float = 0.3,
        cycle_gens: int = 10,
        alpha: float = 0.2,
        beta: float = 1.5,
        swarm_sigma: float = 0.1,
    ):
        super().__init__(dim, budget, popsize)
        self.rng = np.random.default_rng(seed)
        self.x0 = None if x0 is None else np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)
        self.alpha, self.beta, self.swarm_sigma = alpha, beta, swarm_sigma
        self.schedule = stage_schedule(self.n_gen, cycle_gens, global_share)
        self.swarm = Swarm(popsize, dim)
        self._X = np.empty((0, dim))
        self.walkers = np.empty((0, dim))
        self._swarm_best = math.inf  # the best when the swarm last moved

    def stage(self) -> str:
        return self.schedule[self.gen][0] if not self.done else "done"

    def _centre(self) -> np.ndarray:
        if self.best_x is not None:
            return self.best_x
        if self.x0 is not None:
            return self.x0
        return self.rng.random(self.dim)

    def ask(self) -> np.ndarray:
        stage, first = self.schedule[self.gen]
        if stage == "levy":
            if first:
                self.walkers = np.tile(self._centre(), (self.popsize, 1))
            steps = levy_steps(self.rng, self.beta, (self.popsize, self.dim))
            X = fold(self.walkers + self.alpha * steps)
        elif first and not (self.swarm.started and self.best_f >= self._swarm_best):
            # a new swarm around the best, unless the global stage found nothing better
            # than the last swarm did: then that swarm continues
            X = self.swarm.start(self.rng, self._centre(), self.swarm_sigma)
        else:
            self._swarm_best = self.best_f
            g = self.best_x if self.best_x is not None else self.swarm.best()
            X = self.swarm.step(self.rng, g)
        self._X = X
        return X.copy()

    def tell(self, fitness: ArrayLike) -> None:
        f = np.asarray(fitness, dtype=float)
        if self.schedule[self.gen][0] == "levy":
            self.walkers = self._X.copy()
        else:
            self.swarm.update(f)
        self._keep_best(self._X, f)
        self.gen += 1


class CMAES(_Base):
    """``cma.CMAEvolutionStrategy`` behind the same ask/tell (see the module docstring)."""

    name = "cmaes"

    def __init__(
        self,
        dim: int,
        budget: int,
        popsize: int,
        seed: int,
        x0: ArrayLike | None = None,
        sigma0: float = 0.25,
    ):
        import cma  # type: ignore[import-untyped]

        super().__init__(dim, budget, popsize)
        rs = np.random.RandomState(seed)
        start = np.full(dim, 0.5) if x0 is None else np.clip(np.asarray(x0, dtype=float), 0.0, 1.0)
        if dim == 1:  # cma needs two coordinates; the second is a dummy the fitness ignores
            raise ValueError("CMAES: dim = 1 is not supported by cma; search two or more")
        opts = {
            "bounds": [0.0, 1.0],
            "popsize": popsize,
            "randn": lambda *shape: rs.standard_normal(shape),
            "seed": np.nan,  # cma does not touch numpy's global generator
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxfevals": math.inf,
            "tolfun": 0.0,
            "tolfunhist": 0.0,
            "tolx": 0.0,
            "tolstagnation": 10**9,
            "tolflatfitness": 10**9,
        }
        self.es = cma.CMAEvolutionStrategy(list(start), sigma0, opts)
        self._X: list = []

    def ask(self) -> np.ndarray:
        self._X = self.es.ask()
        return np.clip(np.array(self._X, dtype=float), 0.0, 1.0)

    def tell(self, fitness: ArrayLike) -> None:
        f = np.asarray(fitness, dtype=float)
        self.es.tell(self._X, list(f))
        self._keep_best(np.clip(np.array(self._X, dtype=float), 0.0, 1.0), f)
        self.gen += 1


METHODS = {"es-pso": ESPSO, "cmaes": CMAES}


def make_optimizer(
    method: str, dim: int, budget: int, popsize: int, seed: int, x0: ArrayLike | None = None
) -> ESPSO | CMAES:
    """The optimiser ``method`` ('es-pso' or 'cmaes') for a ``dim``-dimensional unit cube."""
    if method not in METHODS:
        raise ValueError(f"method = {method!r}: must be one of {', '.join(METHODS)}")
    return METHODS[method](dim, budget, popsize, seed, x0)
