"""One tuning run: an observer's search space optimised on the training set, the best
candidate of each method checked on the validation set, everything scored on the test set.

The objective is fixed in the core (``core.metrics``, issue 12): for each case
J = mean over its steady windows of RMS(e) + 0.1·(whole-run max |e|), in rpm, 1000 for a
case that diverged (tripped, failed, stopped early); a candidate's objective is the mean of
J over the training cases. The cases come from sweep specs (``config/sweeps/README.md``)
with their observers replaced by the one tuned: ``expand(spec, overrides=candidate)``, and
each generation's cases run on one sweep :class:`~imdrive_ros.analysis.sweep.engine.Engine`
(``Engine.run``), the cases of a sensored drive run kept together so they share it.

The folder ``DIR``:

- ``.imdrive.lock``: held while the run runs (a second sweep or tuning run on ``DIR`` is
  refused naming its pid: :func:`~imdrive_ros.analysis.sweep.engine.out_lock`);
- ``tune.json``: what the run is (version, observer, methods, budget, population, seed,
  the space, the base overlay, the sets and their case keys) and one entry per invocation
  (trials and cases it ran, wall time);
- ``cases/table/part-*.parquet``: every case run, by its key (the sweep's case key: a hash
  of its full text and the project version), written every few seconds; a case whose key
  is there is never run again;
- ``<method>/trials/gen-NNNNN.parquet``: one file per finished generation (written to a
  hidden file and renamed, so a kill leaves whole generations only): per candidate its
  coordinates, parameter values, status (``ok`` or ``refused`` with the rule), objective,
  the fitness told to the optimiser, the per-case J and its steady RMS / run max;
- ``<method>/params.yaml`` (its best), ``params.yaml`` (the one chosen on validation),
  ``scores.json``, ``scores.md``, ``convergence.png``.

Resume (``resume=True``): the optimiser is rebuilt from its seed by asking again and
telling the recorded fitness of each finished generation (the candidates asked must equal
the recorded ones, or the resume is refused); the generation in flight at the kill is
asked again, and its cases already in ``cases/`` are not run again. So a resumed run ends
with the same trials, in the same order, as an uninterrupted one.

Choice: for each method the training-best candidate; the one with the lower validation
objective is ``params.yaml``; ``beats_default`` says whether it is lower than the
defaults' validation objective. The test set is scored after the choice and never read by
it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from imdrive_ros import __version__
from imdrive_ros.analysis.sweep.table import TUNE_COLUMNS, ResumeRefused, SweepTable, arrow_schema
from imdrive_ros.core.errors import ParameterError
from imdrive_ros.core.metrics import J_DIVERGED
from imdrive_ros.core.params import Params, parse_params_text, read_whole_params_file
from imdrive_ros.files import replace_file, replace_text
from imdrive_ros.progress import Progress

from .optim import METHODS, make_optimizer
from .space import Space, space_for

if TYPE_CHECKING:
    from imdrive_ros.analysis.sweep.engine import SerialEngine
    from imdrive_ros.analysis.sweep.spec import Case

J_REFUSED = 2.0 * J_DIVERGED  # fitness told to the optimiser for a refused candidate
SIG_DIGITS = 6  # candidates' parameter values are rounded to this (the overlay is exact)
DEFAULT_POPSIZE = 10
FLUSH_S = 5.0


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """What ``imdrive tune`` was asked."""

    observer: str
    train: tuple[str, ...]
    validate: tuple[str, ...]
    out: str
    test: tuple[str, ...] = ()
    methods: tuple[str, ...] = ("es-pso",)
    budget: int = 300
    seed: int = 1
    popsize: int = DEFAULT_POPSIZE
    params: str | None = None  # base overlay (the defaults of this run)
    resume: bool = False
    restart: bool = False


def round_sig(x: float, digits: int = SIG_DIGITS) -> float:
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.{digits}g}")


# ----------------------------------------------------------------------------- the sets


@dataclasses.dataclass
class CaseSet:
    """The specs of one set (train, validate, test) for one observer."""

    name: str
    specs: tuple  # SweepSpec, observers replaced by the one tuned
    _protos: dict = dataclasses.field(default_factory=dict, repr=False)

    def expand(self, overrides: dict[str, Any]) -> list[tuple[str, Case]]:
        """(label, Case) of every case of the set with these parameter overrides, by
        ``sweep.spec.expand`` (what :meth:`cases` must equal; tested)."""
        from imdrive_ros.analysis.sweep.spec import expand

        return [(f"{s.name}:{c.index}", c) for s in self.specs for c in expand(s, overrides)]

    def cases(
        self, overrides: dict[str, Any], base: dict[str, Any] | None = None
    ) -> list[tuple[str, Case]]:
        """:meth:`expand` of ``{**base, **overrides}``, fast: the set is expanded once per
        base and a candidate only rebuilds each distinct observer parameter set with its
        overrides on top (the last layer of ``expand`` too), so the texts and case keys
        are the same without parsing the specs' files again (that took 0.2 s a candidate).
        Raises ParameterError for a candidate a rule refuses."""
        from imdrive_ros.analysis.sweep.case import params_of

        base = base or {}
        ck = json.dumps(base, sort_keys=True, default=repr)
        if ck not in self._protos:
            protos = self.expand(base)
            flats = {}
            for _, c in protos:
                if c.kind != "bags" and c.params_text not in flats:
                    flats[c.params_text] = params_of(c.params_text).flat()
            self._protos[ck] = (protos, flats)
        protos, flats = self._protos[ck]
        if not overrides:
            return list(protos)
        if any(c.kind == "bags" for _, c in protos):  # a bag's params text is an overlay
            return self.expand({**base, **overrides})
        texts = {t: Params.from_flat({**f, **overrides}).to_yaml() for t, f in flats.items()}
        return [
            (lab, dataclasses.replace(c, params_text=texts[c.params_text], key=""))
            for lab, c in protos
        ]


def load_set(name: str, paths: Sequence[str], observer: str) -> CaseSet:
    from imdrive_ros.analysis.sweep.spec import load_spec

    specs, seen = [], set()
    for p in paths:
        s = load_spec(p)
        if s.name in seen:
            raise ParameterError(f"--{name} {p}: a second spec named {s.name!r} in this set")
        seen.add(s.name)
        specs.append(dataclasses.replace(s, observers=(observer,)))
    return CaseSet(name, tuple(specs))


# ----------------------------------------------------------------------------- cases


class CaseCache:
    """Every case run, by key, in ``DIR/cases`` (Parquet parts, as the sweep table)."""

    def __init__(self, folder: Path):
        self.table = SweepTable(folder)
        self.rows: dict[str, dict] = {}
        t = self.table.read()
        if t is not None:
            for r in t.to_pylist():
                self.rows[r["key"]] = r
        self.pending: list[dict] = []
        self.ran = 0
        self._last = time.perf_counter()

    def add(self, rows: list[dict]) -> None:
        for r in rows:
            row = {k: r[k] for k in TUNE_COLUMNS}
            if row["key"] not in self.rows:
                self.rows[row["key"]] = row
                self.pending.append(row)
            self.ran += 1
        if time.perf_counter() - self._last >= FLUSH_S:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.table.write_part(self.pending, arrow_schema(TUNE_COLUMNS))
            self.pending = []
        self._last = time.perf_counter()


def set_score(labelled_rows: list[tuple[str, Case, dict]]) -> dict:
    """Mean J of a set, and what makes it up: the steady RMS and run max of the cases that
    finished (J = (n_ok·(rms + 0.1·max) + 1000·n_bad)/n), per case the details; beside
    them ``steady_mean``, the mean over the cases that finished of |signed mean of e| over
    their steady windows (the bias, which J does not see apart from the RMS); ``n_no_run``
    of the ``n_bad`` cases have no run at all (status refused or failed: 1000 in J as a
    penalty, never an observer's result)."""
    J = [r["J"] for _, _, r in labelled_rows]
    ok = [r for _, _, r in labelled_rows if r["J"] < J_DIVERGED]

    def mean(v):
        v = [x for x in v if x is not None and math.isfinite(x)]
        return float(np.mean(v)) if v else math.nan

    return {
        "J": mean(J) if J else math.nan,
        "n": len(J),
        "n_bad": len(J) - len(ok),
        "n_no_run": sum(r["status"] in ("refused", "failed") for _, _, r in labelled_rows),
        "steady_mean": mean([abs(r["e_mean"]) for r in ok if r["e_mean"] is not None]),
        "steady_rms": mean([r["e_rms"] for r in ok]),
        "run_max": mean([r["run_max"] for r in ok]),
        "cases": [
            {
                "label": lab,
                "axes": {k: v for k, v in c.axes},
                "status": r["status"],
                "J": r["J"],
                "e_mean": r["e_mean"],
                "e_rms": r["e_rms"],
                "run_max": r["run_max"],
                "f_e_hz": r["f_e_hz"],
                "win_names": list(r["win_names"] or []),
                "win_rms": list(r["win_rms"] or []),
                "win_mean": list(r["win_mean"] or []),
                "win_f_e_hz": list(r["win_f_e_hz"] or []),
                "error": r["error"],
            }
            for lab, c, r in labelled_rows
        ],
    }


class Evaluator:
    """Runs candidates' cases on the engine, through the case cache."""

    def __init__(self, engine: SerialEngine, cache: CaseCache, base: dict[str, Any]):
        self.engine = engine
        self.cache = cache
        self.base = base
        self._warm = False

    def expand(self, cset: CaseSet, overrides: dict[str, Any]) -> list[tuple[str, Case]]:
        return cset.cases(overrides, self.base)

    def run(self, cases: Iterable[Case], on_case: Callable[[int], None] | None = None) -> None:
        """Run the cases not yet in the cache (each key once), a sensored drive's cases
        together."""
        from imdrive_ros.analysis.sweep.case import warm_params

        todo: dict[str, Any] = {}
        for c in cases:
            if c.key not in self.cache.rows and c.key not in todo:
                todo[c.key] = c
        if not todo:
            return
        ordered = sorted(todo.values(), key=lambda c: (c.group, c.index, c.key))
        if not self._warm:
            self.engine.warm(warm_params(ordered))
            self._warm = True

        def on_rows(rows):
            self.cache.add(rows)
            if on_case is not None:
                on_case(len(rows))

        self.engine.run(ordered, on_rows)

    def score(self, cset: CaseSet, overrides: dict[str, Any]) -> dict:
        """The set's score for one parameter overlay (runs what is missing)."""
        lc = self.expand(cset, overrides)
        self.run([c for _, c in lc])
        return set_score([(lab, c, self.cache.rows[c.key]) for lab, c in lc])


# ----------------------------------------------------------------------------- trials


def _trial_schema(space: Space) -> Any:

    f64, s, i64 = pa.float64(), pa.string(), pa.int64()
    cols = [
        ("trial", i64),
        ("gen", i64),
        ("index", i64),
        ("stage", s),
        ("status", s),
        ("rule", s),
        ("objective", f64),
        ("fitness", f64),
        ("n_cases", i64),
        ("n_bad", i64),
        ("steady_rms", f64),
        ("run_max", f64),
        ("J", pa.list_(f64)),
        ("u", pa.list_(f64)),
    ]
    cols += [(n, f64) for n in space.names]
    cols += [("overrides", s)]
    return pa.schema(cols)


def read_trials(folder: Path) -> list[list[dict]]:
    """The recorded generations of one method, in order (each a list of trial rows)."""
    parts = sorted(folder.glob("gen-*.parquet")) if folder.is_dir() else []
    gens = []
    for i, p in enumerate(parts):
        if p.stem != f"gen-{i:05d}":
            raise ResumeRefused(f"{folder}: generation files are not contiguous at {p.name}")
        gens.append(pq.read_table(p).to_pylist())
    return gens


def _write_gen(folder: Path, gen: int, rows: list[dict], schema: Any) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"gen-{gen:05d}.parquet"
    table = pa.Table.from_pylist(rows, schema=schema)
    replace_file(path, lambda tmp: pq.write_table(table, tmp))


class TuneProgress(Progress):
    """One line: method, generation and stage, trials, refused, best, rate, ETA."""

    def update(self, method, gen, n_gen, stage, trials, budget, refused, best, default, new):
        if not self.enabled:
            return
        now = time.perf_counter()
        el = now - self.t0
        rate = new / el if el > 0 else 0.0
        left = budget - trials
        eta = f"{left / rate / 60:.1f} min" if rate > 0 and left > 0 else "-"
        sys.stderr.write(
            f"\r{self.label} {method}: gen {gen}/{n_gen} {stage}, {trials}/{budget} trials "
            f"({refused} refused), best J {best:.4g} (defaults {default:.4g}), "
            f"{rate:.2f} trials/s, ETA {eta}   "
        )
        if trials >= budget:
            sys.stderr.write("\n")
        sys.stderr.flush()


# ----------------------------------------------------------------------------- the run


def _digest_texts(paths: Sequence[str]) -> list[dict]:
    return [
        {"path": str(p), "sha256": hashlib.sha256(Path(p).read_bytes()).hexdigest()} for p in paths
    ]


class Tuner:
    """A tuning run (see the module docstring); :meth:`run` does everything."""

    def __init__(
        self,
        cfg: TuneConfig,
        engine: SerialEngine | None,
        log: Callable[[str], None] | None = None,
        progress: bool | None = None,
    ):
        self.cfg = cfg
        self.engine = engine
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        self.progress = progress
        for m in cfg.methods:
            if m not in METHODS:
                raise ParameterError(f"--method = {m!r}: must be es-pso, cmaes or both")
        if cfg.budget < cfg.popsize:
            raise ParameterError(
                f"--budget = {cfg.budget}: must be >= the population ({cfg.popsize})"
            )
        self.space = space_for(cfg.observer)
        self.out = Path(cfg.out)
        self.base = read_whole_params_file(cfg.params, "--params") if cfg.params else {}
        self.sets = {
            "train": load_set("train", cfg.train, cfg.observer),
            "validate": load_set("validate", cfg.validate, cfg.observer),
        }
        if cfg.test:
            self.sets["test"] = load_set("test", cfg.test, cfg.observer)
        default_train = self.sets["train"].cases({}, self.base)
        if not default_train:
            raise ParameterError("--train: the specs give no cases")
        self.labels = [lab for lab, _ in default_train]
        from imdrive_ros.analysis.sweep.case import params_of

        texts = dict.fromkeys(c.params_text for _, c in default_train)
        self.bases: list[Params] = [params_of(t) for t in texts]
        self.x0 = self.space.start(self.bases[0])
        self.identity = {
            "version": __version__,
            "observer": cfg.observer,
            "methods": list(cfg.methods),
            "budget": cfg.budget,
            "popsize": cfg.popsize,
            "seed": cfg.seed,
            "space": [
                {"name": d.name, "param": d.param, "lo": d.lo, "hi": d.hi, "log": d.log}
                for d in self.space.dims
            ],
            "base": self.base,
            "sets": {k: _digest_texts(getattr(cfg, k)) for k in ("train", "validate", "test")},
            "train_keys": [c.key for _, c in default_train],
        }

    # -- folder ------------------------------------------------------------------------

    def _open(self) -> dict:
        man_path = self.out / "tune.json"
        if man_path.exists() and not self.cfg.restart:
            if not self.cfg.resume:
                raise ResumeRefused(
                    f"--out {self.out}: already holds a tuning run; --resume to continue it "
                    "or --restart to start over (deletes it)"
                )
            try:
                man = json.loads(man_path.read_text())
            except (OSError, ValueError) as exc:
                raise ResumeRefused(f"{man_path}: unreadable ({exc}); --restart") from None
            diff = [k for k, v in self.identity.items() if man.get("identity", {}).get(k) != v]
            if diff:
                raise ResumeRefused(
                    f"--out {self.out}: holds another tuning run ({', '.join(diff)} differ"
                    f"{'; written by ' + str(man['identity'].get('version')) if 'version' in diff else ''}"
                    "); --restart to start over"
                )
            return man
        if self.cfg.restart and self.out.exists():
            for sub in ("cases", *METHODS):
                if (self.out / sub).is_dir():
                    shutil.rmtree(self.out / sub)
            for f in ("tune.json", "params.yaml", "scores.json", "scores.md", "convergence.png"):
                if (self.out / f).exists():
                    (self.out / f).unlink()
        self.out.mkdir(parents=True, exist_ok=True)
        return {"identity": self.identity, "runs": [], "labels": self.labels}

    def _save_manifest(self, man: dict) -> None:
        replace_text(self.out / "tune.json", json.dumps(man, indent=1))

    # -- candidates ----------------------------------------------------------------------

    def candidate(self, u: Sequence[float]) -> dict[str, Any]:
        ov = self.space.overrides(u, self.bases[0])
        return {k: round_sig(v) for k, v in ov.items()}

    def evaluate_generation(self, X: np.ndarray) -> list[dict]:
        """Rule check, cases and objective of each candidate of one generation."""
        out: list[dict] = []
        runs: list[Case] = []
        for x in X:
            ov = self.candidate(x)
            rule = self.space.check(ov, self.bases)
            lc = None
            if rule is None:
                try:
                    lc = self.ev.expand(self.sets["train"], ov)
                except ParameterError as exc:
                    rule = f"parameter rule: {exc}"
            out.append({"overrides": ov, "rule": rule, "cases": lc})
            if lc is not None:
                runs.extend(c for _, c in lc)
        self.ev.run(runs)
        for r in out:
            if r["cases"] is None:
                r.update(status="refused", objective=math.nan, fitness=J_REFUSED, score=None)
                continue
            sc = set_score([(lab, c, self.ev.cache.rows[c.key]) for lab, c in r["cases"]])
            r.update(status="ok", objective=sc["J"], fitness=sc["J"], score=sc)
        return out

    # -- one method ---------------------------------------------------------------------

    def optimise(self, method: str, default_J: float, counters: dict) -> list[dict]:
        """Run (or resume) one method; its trials in order."""
        folder = self.out / method / "trials"
        opt = make_optimizer(
            method, len(self.space.dims), self.cfg.budget, self.cfg.popsize, self.cfg.seed, self.x0
        )
        trials: list[dict] = []
        for g, rows in enumerate(read_trials(folder)):
            if opt.done:
                raise ResumeRefused(f"{folder}: more generations than the budget; --restart")
            X = opt.ask()
            rec = np.array([r["u"] for r in rows], dtype=float)
            if rec.shape != X.shape or not np.array_equal(rec, X):
                raise ResumeRefused(
                    f"{folder}: generation {g} differs from what seed {self.cfg.seed} proposes "
                    "(code or space changed since); --restart to start over"
                )
            opt.tell([r["fitness"] for r in rows])
            trials.extend(rows)
        if trials:
            self.log(f"{method}: resumed after {opt.gen} generations ({len(trials)} trials)")
        schema = _trial_schema(self.space)
        bar = TuneProgress(f"tune {self.cfg.observer}", self.progress)
        new = 0
        refused = sum(r["status"] == "refused" for r in trials)
        while not opt.done:
            stage, gen = opt.stage(), opt.gen
            X = opt.ask()
            res = self.evaluate_generation(X)
            rows = []
            for i, (x, r) in enumerate(zip(X, res)):
                sc = r["score"] or {}
                row = {
                    "trial": len(trials) + i,
                    "gen": gen,
                    "index": i,
                    "stage": stage,
                    "status": r["status"],
                    "rule": r["rule"],
                    "objective": r["objective"],
                    "fitness": r["fitness"],
                    "n_cases": sc.get("n", 0),
                    "n_bad": sc.get("n_bad", 0),
                    "steady_rms": sc.get("steady_rms", math.nan),
                    "run_max": sc.get("run_max", math.nan),
                    "J": [c["J"] for c in sc.get("cases", [])],
                    "u": [float(v) for v in x],
                    "overrides": json.dumps(r["overrides"]),
                }
                row.update(self.space.values(x))
                rows.append(row)
            self.ev.cache.flush()
            _write_gen(folder, gen, rows, schema)
            opt.tell([r["fitness"] for r in rows])
            trials.extend(rows)
            new += len(rows)
            refused += sum(r["status"] == "refused" for r in rows)
            counters["trials"] += len(rows)
            best = min((r["objective"] for r in trials if r["status"] == "ok"), default=math.nan)
            bar.update(
                method, opt.gen, opt.n_gen, stage, len(trials), opt.n_gen * opt.popsize,
                refused, best, default_J, new,
            )  # fmt: skip
        return trials

    # -- everything ---------------------------------------------------------------------

    def run(self) -> dict:
        """Everything, holding ``--out``'s lock (a second sweep or tuning run on the
        folder is refused: :func:`~imdrive_ros.analysis.sweep.engine.out_lock`)."""
        from imdrive_ros.analysis.sweep.engine import out_lock

        with out_lock(self.out, "tune"):
            return self._run()

    def _run(self) -> dict:
        from imdrive_ros.analysis.sweep.engine import SerialEngine

        t0 = time.perf_counter()
        man = self._open()
        self.ev = Evaluator(
            self.engine or SerialEngine(self.log), CaseCache(self.out / "cases"), self.base
        )
        cached0 = len(self.ev.cache.rows)
        run_rec = {"started_unix": time.time(), "finished": False}
        man["runs"].append(run_rec)
        self._save_manifest(man)
        counters = {"trials": 0}
        self.log(
            f"tune {self.cfg.observer}: {len(self.space.dims)} coordinates "
            f"({', '.join(self.space.names)}), {len(self.labels)} training cases, "
            f"methods {', '.join(self.cfg.methods)}, budget {self.cfg.budget} "
            f"(population {self.cfg.popsize}), seed {self.cfg.seed}; {cached0} cases cached"
        )
        scores: dict[str, Any] = {"observer": self.cfg.observer, "labels": self.labels}
        default = {"overrides": {}, "train": self.ev.score(self.sets["train"], {})}
        dJ = default["train"]["J"]
        self.log(f"defaults: train J {dJ:.4g}")
        methods: dict[str, dict] = {}
        for m in self.cfg.methods:
            trials = self.optimise(m, dJ, counters)
            ok = [t for t in trials if t["status"] == "ok"]
            best = min(ok, key=lambda t: (t["objective"], t["trial"])) if ok else None
            methods[m] = {
                "trials": len(trials),
                "evaluations": len(ok),
                "refused": len(trials) - len(ok),
                "refused_rules": sorted({t["rule"] for t in trials if t["rule"]}),
                "best_trial": None if best is None else best["trial"],
                "overrides": {} if best is None else json.loads(best["overrides"]),
                "curve": _best_curve(trials),
            }
        # validation: picks the method (and says whether it beats the defaults)
        default["validate"] = self.ev.score(self.sets["validate"], {})
        for r in methods.values():
            r["train"] = self.ev.score(self.sets["train"], r["overrides"])
            r["validate"] = self.ev.score(self.sets["validate"], r["overrides"])
        chosen = min(methods, key=lambda m: (methods[m]["validate"]["J"], m))
        beats = methods[chosen]["validate"]["J"] < default["validate"]["J"]
        # test: scored after the choice, never read by it
        if "test" in self.sets:
            default["test"] = self.ev.score(self.sets["test"], {})
            for r in methods.values():
                r["test"] = self.ev.score(self.sets["test"], r["overrides"])
        self.ev.cache.flush()
        scores.update(
            default=default,
            methods=methods,
            chosen=chosen,
            beats_default=bool(beats),
            space=self.identity["space"],
            default_values={d: self.bases[0].flat()[d] for d in self.space.params},
            budget=self.cfg.budget,
            popsize=self.cfg.popsize,
            seed=self.cfg.seed,
            version=__version__,
        )
        from .outputs import write_outputs

        scores["outputs"] = write_outputs(self.out, scores, self.cfg.train, self.cfg.validate)
        run_rec.update(
            finished=True,
            trials_run=counters["trials"],
            cases_run=self.ev.cache.ran,
            wall_s=time.perf_counter() - t0,
        )
        self._save_manifest(man)
        scores["run"] = run_rec
        return scores


def _best_curve(trials: list[dict]) -> list[float]:
    """Best objective so far after each trial (nan until the first that ran)."""
    best, out = math.inf, []
    for t in trials:
        if t["status"] == "ok" and t["objective"] < best:
            best = t["objective"]
        out.append(best if math.isfinite(best) else math.nan)
    return out


def tune(
    cfg: TuneConfig,
    engine: SerialEngine | None = None,
    log: Callable[[str], None] | None = None,
    progress: bool | None = None,
) -> dict:
    """Run (or resume) a tuning run; the scores (``DIR/scores.json``)."""
    return Tuner(cfg, engine, log, progress).run()


def params_overlay(path: str | Path) -> dict[str, Any]:
    """The flat overrides of an overlay written by a tuning run."""
    return parse_params_text(Path(path).read_text(encoding="utf-8"), str(path))
