"""Adding an observer is one module plus what the generator writes (issue 17, "done when").

A copy of the package gets one new file, ``core/observers/toy.py`` (the Luenberger
observer's equations under another name, with block kernels and a parameter group of its
own), the generator
runs there, and the toy then runs through ``imdrive simulate`` (the fused loop with the
generated dispatch, compiled in a fresh ``NUMBA_CACHE_DIR``), ``imdrive compare``,
``imdrive stability`` (these two on the kernels' Python source, ``IMDRIVE_NO_JIT=1``: the
same code, without compiling their own loops again) and one generation of ``imdrive tune``
(compiled, on the cache simulate left), each a process of its own. No other file is edited.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

TOY = '''"""A toy observer (tests/test_new_observer.py): the Luenberger observer's equations
under another name, with block kernels of its own, declared in this one file."""

from __future__ import annotations

from dataclasses import dataclass, replace

from .. import _kernels
from ..groups import Group, par
from .luenberger import (
    LUENBERGER_CONST,
    LUENBERGER_STATE,
    Luenberger,
    luenberger_correct_block,
    luenberger_dynamic_fields,
    luenberger_predict_block,
    luenberger_tune_rule,
)
from .spec import ObserverSpec, dim


def toy_correct_block_py(st, c, g, gc, i_re, i_im, w_m_meas, o):
    return luenberger_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)


def toy_predict_block_py(st, c, g, gc, v_re, v_im):
    luenberger_predict_block(st, c, g, gc, v_re, v_im)


toy_correct_block = _kernels.jit(toy_correct_block_py)
toy_predict_block = _kernels.jit(toy_predict_block_py)


@dataclass(frozen=True)
class ToyParams(Group):
    """The toy's own parameter: its observer poles (what the Luenberger observer calls k)."""

    prefix = "estimator.toy_"
    k: float = par("toy: observer poles at k times the motor poles", lo=1.0, hi=1.85, seed=1.5)


def as_luenberger(params):
    """The parameter set with the toy's k as the Luenberger observer's."""
    return replace(params, luenberger=replace(params.luenberger, k=params.toy.k))


def toy_tune_rule(params):
    return luenberger_tune_rule(as_luenberger(params))

SPEC = ObserverSpec(
    name="toy",
    label="toy (Luenberger)",
    needs_speed=False,
    compared=True,
    cls="Toy",
    state_layout=LUENBERGER_STATE,
    const_layout=LUENBERGER_CONST,
    correct_block=toy_correct_block,
    predict_block=toy_predict_block,
    dynamic_fields=luenberger_dynamic_fields,
    tune=(dim("toy_k", 1.05, 1.85, "observer poles at k x the motor's (L4)"),),
    tune_rule=toy_tune_rule,
    params=ToyParams,
)


class Toy(Luenberger, spec=SPEC):
    """The Luenberger observer's class on the toy's spec, with the toy's own k."""

    def __init__(self, params):
        super().__init__(as_luenberger(params))
'''

TINY = """\
scenario:
  name: tiny
  t_end: 0.45
  units: {speed: rpm, torque: N*m}
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.33, 150.0]]
  load_torque: [[0.0, 0.0], [0.36, 0.0], [0.36, 3.6]]
  sensor: {noise_std: 0.05, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 3}
  windows:
    - {name: steady, t0: 0.38, t1: 0.45}
"""


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    """The package and its config copied (no caches), the toy added, the generator run."""
    d = tmp_path_factory.mktemp("new_observer")
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    shutil.copytree(ROOT / "imdrive_ros", d / "imdrive_ros", ignore=ignore)
    shutil.copytree(ROOT / "config", d / "config", ignore=ignore)
    (d / "imdrive_ros" / "core" / "observers" / "toy.py").write_text(TOY)
    (d / "tiny.yaml").write_text(TINY)
    (d / "train.yaml").write_text("sweep:\n  observers: [toy]\n  axes: {scenario: [tiny.yaml]}\n")
    (d / "val.yaml").write_text(
        "sweep:\n  kind: sensored\n  observers: [toy]\n  axes: {scenario: [tiny.yaml]}\n"
    )
    (d / "toy.yaml").write_text("/**:\n  ros__parameters:\n    estimator: {type: toy}\n")
    env = dict(os.environ, PYTHONPATH=str(d), NUMBA_CACHE_DIR=str(d / "numba_cache"))
    env.pop("IMDRIVE_NO_JIT", None)
    r = _run(d, env, "-m", "imdrive_ros.core.observers.generate")
    assert "registry.py" in r and "blocks.py" in r and "seed_motor.yaml" in r, r
    return d, env


def _run(d: Path, env: dict, *args: str, timeout: float = 300) -> str:
    r = subprocess.run(
        [sys.executable, *args], cwd=d, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-3000:])
    return r.stdout + r.stderr


def test_the_generator_writes_the_toys_rows(copy):
    d, env = copy
    obs = d / "imdrive_ros" / "core" / "observers"
    assert (
        'EstimatorInfo("toy", "toy (Luenberger)"'
        in (d / "imdrive_ros/core/registry.py").read_text()
    )
    blocks = (obs / "blocks.py").read_text()
    assert "K_TOY = " in blocks and "return toy_correct_block(" in blocks
    seed = (d / "config" / "seed_motor.yaml").read_text()
    assert "| smo | toy" in seed
    # its parameter group: copied into the light module params reads, a field of Params,
    # and its value (the declaration's seed) in the defaults file, under estimator
    assert "class ToyParams(Group):" in (d / "imdrive_ros/core/observer_params.py").read_text()
    assert "    toy: obs.ToyParams\n" in (d / "imdrive_ros/core/params.py").read_text()
    assert "      toy_k: 1.5  # toy\n" in seed
    out = _run(d, env, "-m", "imdrive_ros.core.observers.generate", "--check")
    assert out == ""  # current now
    # the copy's own files: the package imported is the copy's, not the worktree's
    out = _run(d, env, "-c", "import imdrive_ros; print(imdrive_ros.__file__)")
    assert out.strip() == str(d / "imdrive_ros" / "__init__.py")


def test_the_toy_runs_through_simulate_compare_stability_and_tune(copy):
    d, env = copy
    cli = ("-m", "imdrive_ros.cli")
    # simulate: the fused loop with the toy's kernels compiled in the fresh cache
    _run(d, env, *cli, "simulate", "--scenario", "tiny.yaml", "--params", "toy.yaml",
         "--out", "bag")  # fmt: skip
    bag_params = (d / "bag" / "imdrive.yaml").read_text()
    assert "type: toy" in bag_params and "toy_k: 1.5" in bag_params  # its parameters
    # its parameter is validated by its own rule
    (d / "bad.yaml").write_text("/**:\n  ros__parameters:\n    estimator: {toy_k: 3.0}\n")
    r = subprocess.run(
        [sys.executable, *cli, "simulate", "--scenario", "tiny.yaml", "--params", "bad.yaml",
         "--out", "bad"], cwd=d, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2 and "estimator.toy_k = 3.0: must be" in r.stderr, r.stderr
    py = dict(env, IMDRIVE_NO_JIT="1")
    # compare: the toy replayed over the bag beside the Luenberger observer, equal
    _run(d, py, *cli, "compare", "bag", "--observers", "toy,luenberger", "--out", "cmp")
    m = json.loads((d / "cmp" / "metrics.json").read_text())
    assert m["observers"] == ["toy", "luenberger"] and m["failed"] == []
    o = m["bags"][0]["observers"]
    assert o["toy"]["status"] == "ok" and o["toy"]["label"] == "toy (Luenberger)"
    # the same equations on the same inputs: the same speed error (mean, RMS, max), to the bit
    assert o["toy"]["speed"] == o["luenberger"]["speed"] and o["toy"]["speed"]["n"] > 4000
    # stability: the linearised map of the toy at one point
    _run(d, py, *cli, "stability", "--observer", "toy", "--speeds", "300", "--loads", "3.6",
         "--out", "stab")  # fmt: skip
    st = json.loads((d / "stab" / "stability.json").read_text())
    assert st["observer"] == "toy" and st["label"] == "toy (Luenberger)"
    assert st["speeds_rpm"] == [300.0] and st["loads_Nm"] == [3.6]
    # tune: one generation of two candidates on the tiny set
    _run(d, env, *cli, "tune", "--observer", "toy", "--train", "train.yaml", "--validate",
         "val.yaml", "--budget", "2", "--popsize", "2", "--workers", "0", "--out", "tune")  # fmt: skip
    assert "toy_k" in (d / "tune" / "params.yaml").read_text()  # its own coordinate
