"""``imdrive sweep``: many runs at once on Dask distributed, a table of scores per case.

- :mod:`.spec`: the spec format (``config/sweeps/README.md``), validation, expansion into
  :class:`~.spec.Case` objects defined by text alone, and their keys;
- :mod:`.case`: :func:`~.case.run_case` (one pure call per case) and the §5.4 scores;
- :mod:`.engine`: the Dask engine, ``--resume``;
- :mod:`.table`: the case-result store (columns, Arrow types, the Parquet folder) that the
  sweep and the tuner share;
- :mod:`.outputs`: ``summary.md`` and the heatmaps;
- :mod:`.cli`: :func:`add_sweep_parser` / :func:`cmd_sweep` for ``imdrive sweep``.

For tuning (issue 12): ``expand(spec, overrides=candidate)`` gives a candidate's cases,
and one :class:`~.engine.Engine` (started once, ``Engine.warm(warm_params(cases))``) runs
each generation through ``Engine.run(cases, on_rows)``; the rows' ``J`` is the objective.
"""

from .case import run_case, warm_kernels, warm_params
from .cli import add_sweep_parser, cmd_sweep
from .spec import Case, SweepSpec, expand, load_spec, parse_spec

__all__ = [
    "Case",
    "SweepSpec",
    "add_sweep_parser",
    "cmd_sweep",
    "expand",
    "load_spec",
    "parse_spec",
    "run_case",
    "warm_kernels",
    "warm_params",
]
