"""The sample bags judged, not only compared: their golden metrics must meet the goals of
design note §5.4 that apply to them (``scripts/make_sample_bags.py: BOUNDS``, each with
its source), G3's dip is measured against a sensored run, and the bags are identified by
a hash of their content. The regression check (the code reproduces its own earlier
output, 1e-9, on bags whose content hashes are the pinned ones) is
``tests/test_compare.py::test_shipped_bags_reproduce_the_golden_metrics``.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
from pathlib import Path

import pytest

from imdrive_ros import topics as T
from imdrive_ros.bag import BagWriter
from imdrive_ros.wire import cdr_vector3_stamped

BAGS = Path(__file__).resolve().parents[1] / "bags"
SAMPLE = ("S1short", "S2short", "S3short", "S4short")
HAVE_BAGS = all((BAGS / n / "metadata.yaml").is_file() for n in SAMPLE)
needs_bags = pytest.mark.skipif(
    not HAVE_BAGS, reason="sample bags not made (scripts/make_sample_bags.py)"
)


@pytest.fixture(scope="module")
def msb():
    spec = importlib.util.spec_from_file_location(
        "make_sample_bags", BAGS.parent / "scripts" / "make_sample_bags.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def gold():
    return json.loads((BAGS / "golden_metrics.json").read_text())


def test_golden_values_meet_the_goals(msb, gold):
    assert msb.broken_bounds(gold) == []
    # what is bounded: G1 on every steady window of S1short and S2short, G4, G3 (dip ratio,
    # recovery, mean), stability; every observer of every bag has a bound
    g1 = {(b, p) for b, o, p, _, _, s in msb.BOUNDS if s.startswith("G1") and o == "asmo"}
    assert g1 == {
        (b, f"windows.{w}.mean_rpm")
        for b in ("S1short", "S2short")
        for w in gold["bags"][b]["observers"]["asmo"]["windows"]
    }
    goals = {s.split(" ")[0].rstrip(":") for *_, s in msb.BOUNDS}
    assert {"G1", "G3", "G4"} <= goals
    bounded = {(b, o) for b, o, *_ in msb.BOUNDS + msb.BASELINE_BOUNDS}
    assert {(b, o) for b in SAMPLE for o in gold["observers"]} - bounded == set()
    assert ("S3short", "asmo") in bounded and ("S4short", "asmo") in bounded


def test_a_golden_value_beyond_its_goal_is_caught(msb, gold):
    """The check can fail: each bound, pushed just past, is named."""
    for bound in msb.BOUNDS + msb.BASELINE_BOUNDS:
        bag, obs, path, kind, limit, src = bound
        bad = copy.deepcopy(gold)
        node = bad["bags"][bag]["observers"][obs] if obs else bad
        *parents, last = path.split(".")
        for k in parents:
            node = node[k]
        flags = {"false": True, "true": False}
        node[last] = flags[kind] if kind in flags else 1.01 * limit * (-1 if kind == "abs<=" else 1)
        (line,) = msb.broken_bounds(bad, [bound])
        assert path in line and src in line
        node[last] = None if kind in flags else math.nan  # a missing value is no pass
        assert msb.broken_bounds(bad, [bound])


@needs_bags
def test_G3_dip_is_measured_against_a_sensored_run(msb, gold):
    """G3 on S4short: the dip of the recorded (sensorless) run over the dip of a sensored
    offline run of the bag's own scenario and parameters, reproduced."""
    got = msb.goal_measurements(BAGS / "S4short")
    want = gold["goal_measurements"]["S4short"]
    assert set(got) == set(want)
    for k, v in want.items():
        if isinstance(v, float):
            assert math.isclose(got[k], v, rel_tol=1e-9), (k, got[k], v)
        else:
            assert got[k] == v, k
    assert want["dip_rpm"] > 50.0 and want["dip_sensored_rpm"] > 50.0  # a real dip
    assert want["dip_ratio"] == pytest.approx(want["dip_rpm"] / want["dip_sensored_rpm"])


def _bag(path: Path, values) -> Path:
    with BagWriter(path, "/**:\n  ros__parameters: {}\n") as w:
        for k, x in enumerate(values):
            w.write(T.PHASE_CURRENTS, k * 100_000, cdr_vector3_stamped(k * 100_000, "abc", x, 0, 0))
    return path


def test_content_hash_sees_content_not_files(msb, tmp_path):
    a = msb.content_hashes(_bag(tmp_path / "a", [1.0, 2.0, 3.0]))
    b = _bag(tmp_path / "b", [1.0, 2.0, 3.0])
    os.utime(next(b.glob("*.mcap")), ns=(1, 1))  # another time, another name: same content
    assert msb.content_hashes(b)["topics"] == a["topics"]
    c = msb.content_hashes(_bag(tmp_path / "c", [1.0, 2.0, 3.0000000000000004]))  # one bit
    assert c["topics"][T.PHASE_CURRENTS]["sha256"] != a["topics"][T.PHASE_CURRENTS]["sha256"]
    assert c["topics"][T.PHASE_CURRENTS]["count"] == 3


@needs_bags
@pytest.mark.parametrize("name", SAMPLE)
def test_no_lost_track_on_the_nominal_sample_bags(name):
    """Issue 20 part 4: the ASMO's loss-of-track warning (design §3.7 (R10)) never fires on
    the nominal sample bags (open-loop replay, as compare runs it)."""
    from imdrive_ros.analysis.inputs import load_inputs
    from imdrive_ros.analysis.run import run_observer

    run = run_observer("asmo", load_inputs(BAGS / name))
    assert run.error is None
    assert run.recoveries == 0, (name, run.t_first_recovery)
