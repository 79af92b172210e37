"""The sweep engine: cases on Dask distributed workers, rows into a Parquet dataset.

- :class:`Engine`: a ``LocalCluster`` (processes, one thread each; all cores by default) or
  a running scheduler (``scheduler=ADDRESS``). Before fanning out, the parent process runs
  the warm-up (:func:`~.case.warm_kernels`), so a cold numba cache is compiled and
  written by one process; every worker then loads the kernels once in a worker plugin
  (on a remote cluster, first one worker per host, then the rest), so no case pays for
  them. :meth:`Engine.run` submits tasks (a chunk of cases each: the cases of one group
  share a sensored drive run or a bag; sensorless chunks grow until a task holds about
  0.25 s of work) through a sliding window of about two tasks per worker thread, so the
  scheduler never holds more than that. A worker that dies takes its task with it: the
  task's cases are resubmitted one by one (the retry), and a case whose worker dies again
  is a failed row. The scheduler of our LocalCluster runs with ``allowed-failures = 0`` so
  that it hands every death back to us; an outside scheduler retries on its own
  (``distributed.scheduler.allowed-failures``, default 3) before we see it.
- :class:`SerialEngine`: the same interface in this process (``--workers 0``).
- :func:`out_lock`: ``DIR/.imdrive.lock``, held by a sweep (and a tuning run) while it
  runs: a second one on the same ``DIR`` is refused naming the holder's pid.
- :class:`~.table.SweepTable`: ``DIR/table/part-NNNNN.parquet`` (one per batch of finished rows,
  written to a hidden temporary file and renamed, so a kill leaves only whole parts; at
  most the rows of the batch in flight are lost) and ``DIR/sweep.json`` (project version,
  digest of the case list) for ``--resume``.
"""

from __future__ import annotations

import fcntl
import logging
import math
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from itertools import count
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

from distributed import WorkerPlugin

from imdrive_ros import __version__
from imdrive_ros.core.errors import ParameterError
from imdrive_ros.progress import Progress

from .case import failed_row, run_case, warm_kernels, warm_params
from .spec import Case, SweepSpec, cases_digest, digest, expand
from .table import ResumeRefused, SweepTable, sweep_schema

if TYPE_CHECKING:
    from distributed import Client, LocalCluster, Worker

Log = Callable[[str], None]
Row = dict[str, Any]  # one row of the sweep table (:func:`~.case.run_case`)

TARGET_TASK_S = 0.25  # a sensorless task grows to about this much work
MAX_CHUNK = 64
_TASK_IDS = count()


def run_chunk(cases: list[Case]) -> list[Row]:
    """The task a worker runs: its cases, one row each."""
    return [run_case(c) for c in cases]


# ----------------------------------------------------------------------------- engines


class SerialEngine:
    """Cases run one after another in this process (debugging, small tuning budgets)."""

    startup_s = 0.0

    def __init__(self, log: Log | None = None) -> None:
        self.log: Log = log or (lambda s: None)
        self.warmed: set[str] = set()

    @property
    def n_workers(self) -> int:
        return 1

    def warm(self, params_texts: Iterable[str]) -> None:
        """Load the kernels runs with these params call (see :func:`~.case.warm_params`)."""
        new = [t for t in dict.fromkeys(params_texts) if t not in self.warmed]
        if new:
            t = warm_kernels(new)
            self.log(f"kernels loaded in this process ({t:.1f} s; compiles on a cold cache)")
            self.warmed.update(new)

    def run(self, cases: Iterable[Case], on_rows: Callable[[list[Row]], None]) -> None:
        for c in cases:
            on_rows([run_case(c)])

    def map(
        self,
        fn: Callable[..., Any],
        items: Iterable[Sequence[Any]],
        progress: Callable[[int, int], None] | None = None,
    ) -> list[Any]:
        """``[fn(*item) for item in items]`` (picklable ``fn`` and items), in order;
        ``progress(done, total)`` after each. The goal runs of ``imdrive report`` go so."""
        items = list(items)
        out = []
        for item in items:
            out.append(fn(*item))
            if progress is not None:
                progress(len(out), len(items))
        return out

    def close(self) -> None:
        pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Engine(SerialEngine):
    """Dask distributed: our own LocalCluster (``workers`` processes) or ``scheduler``."""

    def __init__(
        self, workers: int | None = None, scheduler: str | None = None, log: Log | None = None
    ) -> None:
        super().__init__(log)
        self.workers = workers or os.cpu_count() or 1
        self.scheduler = scheduler
        self.client: Client | None = None
        self.cluster: LocalCluster | None = None
        self.startup_s = math.nan
        self._plugins: set[str] = set()

    def start(self) -> float:
        """Start (or connect to) the cluster; seconds taken (the warm-up excluded)."""
        self._start()
        return self.startup_s

    def _connected(self) -> Client:
        """The client; the cluster started (or connected to) on first use."""
        return self.client if self.client is not None else self._start()

    def _start(self) -> Client:
        import dask
        from distributed import Client, LocalCluster

        t0 = time.perf_counter()
        if self.scheduler:
            client = self.client = Client(self.scheduler)
        else:
            # allowed-failures 0: every worker death comes back to run() (one retry there);
            # no statistical profiler sampling the case's thread every 10 ms (measured: a
            # quarter of a worker's background CPU)
            cfg = {
                "distributed.scheduler.allowed-failures": 0,
                "distributed.worker.profile.enabled": False,
            }
            with dask.config.set(cfg):
                self.cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # a free port: no clash with another cluster
                    silence_logs=logging.ERROR,
                )
            client = self.client = Client(self.cluster)
        client.wait_for_workers(1 if self.scheduler else self.workers)
        self.startup_s = time.perf_counter() - t0
        return client

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return self.workers
        return max(1, sum(self.client.nthreads().values()))

    def warm(self, params_texts: Iterable[str]) -> None:
        """Kernels compiled in this process first, then loaded once by every worker."""
        texts = tuple(dict.fromkeys(params_texts))
        name = "imdrive-warm-" + digest(*sorted(texts))[:16]
        if name in self._plugins:
            return
        super().warm(texts)
        client = self._connected()
        t0 = time.perf_counter()
        if self.scheduler:  # another host may have a cold cache: one worker per host first
            hosts: dict[str, str] = {}
            for addr, w in client.scheduler_info(n_workers=-1)["workers"].items():
                hosts.setdefault(w.get("host", addr), addr)
            client.run(warm_kernels, texts, workers=list(hosts.values()))
        client.register_plugin(_WarmPlugin(texts), name=name)
        self._plugins.add(name)
        self.log(f"{self.n_workers} workers loaded the kernels ({time.perf_counter() - t0:.1f} s)")

    def run(self, cases: Iterable[Case], on_rows: Callable[[list[Row]], None]) -> None:
        """Run ``cases``; ``on_rows(rows)`` gets each finished task's rows (any order)."""
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        client = self._connected()
        todo = deque(cases)
        retry: deque[Case] = deque()  # cases of a task whose worker died: alone, second attempt
        cost = _Cost()
        ac = as_completed()
        inflight = 0
        limit = 2 * self.n_workers
        meta: dict[object, tuple[list[Case], int]] = {}  # task key -> its cases, attempt

        def submit() -> None:
            nonlocal inflight
            while inflight < limit and (retry or todo):
                if retry:
                    chunk, attempt = [retry.popleft()], 2
                else:
                    chunk, attempt = _take_chunk(todo, cost.chunk(len(todo), self.n_workers)), 1
                fut = client.submit(
                    run_chunk,
                    chunk,
                    key=f"imdrive-sweep-{next(_TASK_IDS)}-{chunk[0].key[:16]}-a{attempt}",
                    pure=False,
                    priority=attempt,
                )
                meta[fut.key] = (chunk, attempt)
                ac.add(fut)
                inflight += 1

        submit()
        for fut in ac:
            inflight -= 1
            chunk, attempt = meta.pop(fut.key)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                if attempt == 1:
                    retry.extend(chunk)
                    rows = []
                else:
                    rows = [
                        failed_row(
                            chunk[0],
                            "worker died twice while running this case (KilledWorker: "
                            f"{exc}); recorded as failed",
                        )
                    ]
            finally:
                fut.release()
            if rows:
                cost.add(rows)
                on_rows(rows)
            submit()

    def map(
        self,
        fn: Callable[..., Any],
        items: Iterable[Sequence[Any]],
        progress: Callable[[int, int], None] | None = None,
    ) -> list[Any]:
        """:meth:`SerialEngine.map` on the workers: one task per item, results in order."""
        from distributed import as_completed

        client = self._connected()
        items = list(items)
        futs = [
            client.submit(fn, *item, key=f"imdrive-map-{next(_TASK_IDS)}", pure=False)
            for item in items
        ]
        for done, _ in enumerate(as_completed(futs), 1):
            if progress is not None:
                progress(done, len(items))
        out = [f.result() for f in futs]
        for f in futs:
            f.release()
        return out

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None


def _take_chunk(todo: deque[Case], size: int) -> list[Case]:
    """Up to ``size`` cases, but a whole group (a shared drive run or bag) at most."""
    first = todo.popleft()
    chunk = [first]
    shared = first.kind != "sensorless"
    while todo and len(chunk) < (MAX_CHUNK if shared else size):
        if shared and todo[0].group != first.group:
            break
        chunk.append(todo.popleft())
    return chunk


class _Cost:
    """Measured cost per case -> chunk size for about TARGET_TASK_S of work per task."""

    def __init__(self) -> None:
        self.n = 0
        self.s = 0.0

    def add(self, rows: Iterable[Row]) -> None:
        for r in rows:
            if math.isfinite(r["cost_s"]):
                self.n += 1
                self.s += r["cost_s"]

    def chunk(self, remaining: int, workers: int) -> int:
        if self.n < 2 * workers:
            return 1
        c = self.s / self.n
        size = int(TARGET_TASK_S / max(c, 1e-6))
        return max(1, min(size, MAX_CHUNK, remaining // (4 * workers) or 1))


class _WarmPlugin(WorkerPlugin):
    """Every worker (also one that joins or is restarted later) loads the kernels once."""

    def __init__(self, params_texts: Iterable[str]) -> None:
        self.params_texts = tuple(params_texts)

    def setup(self, worker: Worker) -> None:
        warm_kernels(self.params_texts)


# ----------------------------------------------------------------------------- progress


class SweepProgress(Progress):
    """One line: cases done (this run / all), refused and failed (no run), diverged, rate,
    ETA."""

    def update(
        self, done: int, total: int, refused: int, failed: int, diverged: int, new: int
    ) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.5 and done < total:
            return
        self.last = now
        el = now - self.t0
        rate = new / el if el > 0 else 0.0
        left = total - done
        eta = f"{_dur(left / rate)}" if rate > 0 and left else ("0 s" if not left else "?")
        sys.stderr.write(
            f"\r{self.label}: {done}/{total} cases, {refused} refused, {failed} failed, "
            f"{diverged} diverged, "
            f"{rate:.2f} cases/s, ETA {eta}   "
        )
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _dur(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


# ----------------------------------------------------------------------------- a sweep


LOCK_NAME = ".imdrive.lock"


class OutLocked(ParameterError):
    """Another sweep or tuning run holds the folder's lock."""


@contextmanager
def out_lock(out: Path, command: str) -> Iterator[None]:
    """Hold ``out``/.imdrive.lock (``fcntl.flock``, exclusive, not waiting) while a sweep or
    a tuning run reads and writes ``out``, so two runs never mix their rows in one table
    (issue 19, item 3): a second run on the same folder is refused (:class:`OutLocked`,
    naming the holder's pid and command, which the holder writes into the file). The lock
    belongs to the open file, so the kernel drops it when the holder ends, however it
    ends (a SIGKILL too); the file stays, harmless. Creates ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
            who = f"pid {holder[0]}, {' '.join(holder[1:])}" if holder else "a starting run"
            raise OutLocked(
                f"--out {out}: in use by another run ({who}; lock {path}); wait for it to "
                "end or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} imdrive {command}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def run_sweep(spec: SweepSpec, out: str | os.PathLike[str], **kw: Any) -> dict[str, Any]:
    """Run a spec into ``out`` (see the module docstring; the keywords of
    :func:`_run_sweep`), holding ``out``'s lock (:func:`out_lock`) from before the resume
    check to the last output. Returns counts and timings."""
    with out_lock(Path(out), "sweep"):
        return _run_sweep(spec, out, **kw)


def _run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    restart: bool = False,
    batch: int = 200,
    flush_s: float = 10.0,
    progress: bool | None = None,
    plots: bool = True,
    log: Log | None = None,
) -> dict[str, Any]:
    """:func:`run_sweep` under the lock."""
    say: Log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    cases = expand(spec)
    table = SweepTable(out)
    done_keys = _open_table(spec, table, out, cases, resume, restart)
    todo = [c for c in cases if c.key not in done_keys]
    say(
        f"sweep {spec.name}: {len(cases)} cases ({spec.n_points} points x "
        f"{len(spec.observers)} observers, {spec.kind}); {len(done_keys)} already in the "
        f"table, {len(todo)} to run"
    )
    stats: dict[str, Any] = {
        "cases": len(cases),
        "skipped": len(done_keys),
        "ran": 0,
        "refused": 0,
        "failed": 0,
        "diverged": 0,
        "startup_s": 0.0,
        "run_s": 0.0,
        "parts": 0,
    }
    if todo:
        eng = SerialEngine(say) if workers == 0 else Engine(workers, scheduler, say)
        try:
            done = (len(done_keys), len(cases))
            _run_cases(spec, eng, table, todo, done, stats, batch, flush_s, progress)
        finally:
            eng.close()
    from .outputs import write_outputs

    stats["outputs"] = write_outputs(spec, table, plots=plots)
    return stats


def _open_table(
    spec: SweepSpec,
    table: SweepTable,
    out: str | os.PathLike[str],
    cases: list[Case],
    resume: bool,
    restart: bool,
) -> set[str]:
    """Check that ``table`` may be resumed (else ResumeRefused), or clear it for
    ``restart``; write its manifest and the spec; return the keys of ``cases`` it holds."""
    digest = cases_digest(cases)
    have = table.manifest()
    if (have is not None or table.parts()) and not restart:
        if not resume:
            raise ResumeRefused(
                f"--out {out}: already holds a sweep table; --resume to continue it or "
                "--restart to start over (deletes the table)"
            )
        if have is None:
            raise ResumeRefused(f"--out {out}: part files without sweep.json; --restart")
        if have.get("version") != __version__:
            raise ResumeRefused(
                f"--out {out}: written by imdrive_ros {have.get('version')}, this is "
                f"{__version__} (case keys include the version); --restart to start over"
            )
        if have.get("cases_digest") != digest:
            raise ResumeRefused(
                f"--out {out}: holds another sweep ({have.get('n_cases')} cases of "
                f"{have.get('spec')}; this spec resolves to {len(cases)} other or changed "
                "cases: spec, params or scenario files differ); --restart to start over"
            )
    if restart:
        table.clear()
    table.write_manifest(
        {
            "version": __version__,
            "cases_digest": digest,
            "n_cases": len(cases),
            "spec": spec.source,
            "name": spec.name,
            "kind": spec.kind,
        }
    )
    (table.out / "spec.yaml").write_text(spec.text)
    wanted = {c.key for c in cases}
    return set(table.keys()) & wanted


def _run_cases(
    spec: SweepSpec,
    eng: SerialEngine,
    table: SweepTable,
    todo: list[Case],
    done: tuple[int, int],
    stats: dict[str, Any],
    batch: int,
    flush_s: float,
    progress: bool | None,
) -> None:
    """Run ``todo`` on ``eng``: the rows go into ``table`` in part files of ``batch`` rows
    (or every ``flush_s`` s, and on the way out, Ctrl-C too); counts and times in
    ``stats``; a progress line over all cases (``done``: (cases already in the table,
    cases of the sweep))."""
    schema = sweep_schema(spec)
    skipped, total = done
    buf: list[Row] = []
    last = [time.perf_counter()]

    def flush() -> None:
        if buf:
            table.write_part(buf, schema)
            stats["parts"] += 1
            buf.clear()
        last[0] = time.perf_counter()

    eng.warm(warm_params(todo))
    stats["startup_s"] = eng.startup_s
    bar = SweepProgress(f"sweep {spec.name}", progress)

    def on_rows(rows: list[Row]) -> None:
        buf.extend(rows)
        stats["ran"] += len(rows)
        for k in ("refused", "failed", "diverged"):  # by status: apart
            stats[k] += sum(r["status"] == k for r in rows)
        if len(buf) >= batch or time.perf_counter() - last[0] >= flush_s:
            flush()
        bar.update(
            skipped + stats["ran"],
            total,
            stats["refused"],
            stats["failed"],
            stats["diverged"],
            stats["ran"],
        )

    t0 = time.perf_counter()
    try:
        eng.run(todo, on_rows)
    finally:
        flush()  # also on Ctrl-C: the finished rows are kept
        stats["run_s"] = time.perf_counter() - t0
    stats["workers"] = eng.n_workers
