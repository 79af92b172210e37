"""The case-result store of the sweep and the tuner, defined once: the columns of a case's
row (:data:`HEAD`, :data:`METRICS`), their Arrow types (:func:`arrow_type`,
:func:`arrow_schema`), the Parquet folder that holds the rows (:class:`SweepTable`), and
:class:`ResumeRefused` for a folder that holds another run.

The sweep writes every column, with one column per axis after ``observer``
(:func:`sweep_schema`); the tuner's case cache (``tune/run.py``) keeps the score columns
:data:`TUNE_COLUMNS` of the same rows, with the same types.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imdrive_ros.core.errors import ParameterError
from imdrive_ros.files import replace_file, replace_text

if TYPE_CHECKING:
    import pyarrow as pa

    from .spec import SweepSpec

# Columns of every row, in table order; the axis columns go after "observer".
HEAD = ("key", "index", "kind", "observer")
METRICS = (
    "scenario_name",
    "seed",
    "status",
    "failed",
    "error",
    "tripped",
    "diverged",
    "lost_control",
    "recovered",
    "e_mean",
    "e_rms",
    "e_max",
    "run_max",
    "J",
    "f_e_hz",
    "win_names",
    "win_mean",
    "win_rms",
    "win_max",
    "win_f_e_hz",
    "t_end",
    "n_samples",
    "cost_s",
    "cpu_s",
    "version",
    "params_text",
    "scenario_text",
)
# The columns of a row the tuner keeps (its case cache), in its table order.
TUNE_COLUMNS = (
    "key",
    "status",
    "error",
    "J",
    "e_mean",
    "e_rms",
    "e_max",
    "run_max",
    "f_e_hz",
    "win_names",
    "win_mean",
    "win_rms",
    "win_max",
    "win_f_e_hz",
    "cost_s",
    "cpu_s",
)
_STRING: tuple[str, ...] = ("key", "kind", "observer", "scenario_name", "status", "error")
_STRING += ("version", "params_text", "scenario_text")
_INT = ("index", "seed", "n_samples")
_BOOL = ("failed", "tripped", "diverged", "lost_control", "recovered")
_FLOAT_LISTS = ("win_mean", "win_rms", "win_max", "win_f_e_hz")


def arrow_type(column: str) -> Any:
    """The Arrow type of a row column (float64 unless the column is text, an integer, a
    flag or a list)."""
    import pyarrow as pa

    if column in _STRING:
        return pa.string()
    if column in _INT:
        return pa.int64()
    if column in _BOOL:
        return pa.bool_()
    if column == "win_names":
        return pa.list_(pa.string())
    if column in _FLOAT_LISTS:
        return pa.list_(pa.float64())
    return pa.float64()


def arrow_schema(columns: Iterable[str], extra: Iterable[tuple[str, Any]] = ()) -> Any:
    """The schema of ``columns`` (row columns, typed by :func:`arrow_type`) followed by
    ``extra`` ((name, Arrow type) pairs)."""
    import pyarrow as pa

    return pa.schema([(n, arrow_type(n)) for n in columns] + list(extra))


def sweep_schema(spec: SweepSpec) -> Any:
    """The sweep table's columns: head, one per axis (its type), the metrics (``seed``
    once: an axis when the spec sweeps it)."""
    import pyarrow as pa

    kinds = {float: pa.float64(), int: pa.int64(), bool: pa.bool_(), str: pa.string()}
    axes = [(a.name, kinds[a.kind]) for a in spec.axes]
    metrics = [n for n in METRICS if n != "seed" or "seed" not in spec.axis_names]
    return pa.schema(
        [(n, arrow_type(n)) for n in HEAD] + axes + [(n, arrow_type(n)) for n in metrics]
    )


class ResumeRefused(ParameterError):
    """The output folder holds another run (a sweep or tuning run whose version or cases
    differ, or one this code no longer reproduces): ``--restart`` replaces it."""


class SweepTable:
    """The sweep folder: ``table/`` (Parquet parts), ``sweep.json``, outputs."""

    def __init__(self, out):
        self.out = Path(out)
        self.dir = self.out / "table"
        self.manifest_path = self.out / "sweep.json"

    def parts(self) -> list[Path]:
        return sorted(self.dir.glob("part-*.parquet")) if self.dir.is_dir() else []

    def manifest(self) -> dict | None:
        if not self.manifest_path.is_file():
            return None
        try:
            return json.loads(self.manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise ParameterError(f"{self.manifest_path}: unreadable ({exc})") from None

    def read(self, columns=None):
        """The whole table (pyarrow.Table) or None when empty."""
        import pyarrow.parquet as pq

        parts = self.parts()
        if not parts:
            return None
        return pq.ParquetDataset([str(p) for p in parts]).read(columns=columns)

    def keys(self) -> list[str]:
        t = self.read(columns=["key"])
        return [] if t is None else t.column("key").to_pylist()

    def clear(self) -> None:
        """Remove what a sweep writes (parts, manifest, outputs); nothing else."""
        for p in self.parts():
            p.unlink()
        for p in [self.manifest_path, self.out / "summary.md", self.out / "spec.yaml"]:
            if p.exists():
                p.unlink()
        for p in self.out.glob("heatmap_*.png"):
            p.unlink()
        for p in self.out.glob("scatter_*.png"):
            p.unlink()

    def write_manifest(self, m: dict) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        replace_text(self.manifest_path, json.dumps(m, indent=1))

    def write_part(self, rows: list[dict[str, Any]], schema: pa.Schema) -> Path:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.dir.mkdir(parents=True, exist_ok=True)
        parts = self.parts()
        n = int(parts[-1].stem.split("-")[1]) + 1 if parts else 0
        path = self.dir / f"part-{n:05d}.parquet"
        table = pa.Table.from_pylist(rows, schema=schema)
        replace_file(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
        return path
