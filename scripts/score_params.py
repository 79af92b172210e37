"""Score parameter overlays of one observer on the tuning sets, on demand (issue 12).

    .venv/bin/python scripts/score_params.py --observer ekf [--params FILE] \
        [--override estimator.ekf_v_noise=4.3 ...] [--workers N] [--sets train,val,test]

Prints the mean J of each set (config/tune/<set>_*.yaml) and what makes it up, exactly as
``imdrive tune`` scores a candidate (``analysis.tune.run.Evaluator``, the same cases and
keys), for the defaults (or ``--params``) and for them with the ``--override`` values on
top. Used to check that rounding tuned values to readable defaults keeps the validation
score within 1 % (docs/tuning.md).
"""

from __future__ import annotations

import argparse
import glob
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--observer", required=True)
    ap.add_argument("--params", help="base overlay (default: the shipped defaults)")
    ap.add_argument("--override", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--workers", type=int, default=0, help="0 = this process (default)")
    ap.add_argument("--sets", default="train,val,test")
    a = ap.parse_args()

    from imdrive_ros.analysis.sweep.engine import Engine, SerialEngine
    from imdrive_ros.analysis.tune.outputs import score_cell
    from imdrive_ros.analysis.tune.run import CaseCache, Evaluator, load_set
    from imdrive_ros.core.errors import ParameterError
    from imdrive_ros.core.params import read_params_file

    try:
        base = read_params_file(a.params) if a.params else {}
        over = {}
        for kv in a.override:
            k, sep, v = kv.partition("=")
            if not sep:
                raise ParameterError(f"--override {kv!r}: expected NAME=VALUE")
            over[k] = float(v)
        sets = {
            s: load_set(s, sorted(glob.glob(str(ROOT / "config" / "tune" / f"{s}_*.yaml"))), a.observer)
            for s in a.sets.split(",")
        }  # fmt: skip
    except ParameterError as exc:
        print(f"score_params: {exc}", file=sys.stderr)
        return 2
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    eng = SerialEngine(log) if a.workers == 0 else Engine(a.workers, None, log)
    with eng, tempfile.TemporaryDirectory() as tmp:
        ev = Evaluator(eng, CaseCache(Path(tmp) / "cases"), base)
        rows = [("base", {})] + ([("with overrides", over)] if over else [])
        print(f"| {a.observer} | " + " | ".join(sets) + " |")
        print("|---|" + "---|" * len(sets))
        for name, ov in rows:
            cells = [score_cell(ev.score(cs, ov)) for cs in sets.values()]
            print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
