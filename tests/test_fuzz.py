"""The fuzz suite (issue 14): a seeded few hundred corrupted copies of tiny bags (0.1 s,
written by the project's writer, and by rosbags with and without zstd: no CRC) through
the readers behind ``imdrive bag info`` (also ``--accept-partial``), ``imdrive compare``
(ASMO) and ``imdrive replay`` (its input path), each read under a time limit.

The machinery — the bags, the corruptions (truncation, zeroed ranges, bit flips in
chunks, header, the rest of the data section, summary, ``metadata.yaml``,
``imdrive.yaml``, non-finite or huge floats in the payloads of the uncompressed bag) and
the classification of outcomes — is ``scripts/fuzz_campaign.py`` (which runs the longer
campaign of the README's table). Every outcome must be a clean error (one line), the
pristine result bit for bit, or a flagged result; "success with different data",
tracebacks and hangs fail. What no check can see in a bag without CRCs is stated there
and counted apart (payload values that stay plausible; a stamp changed the way a real
bag's reordered message looks, repaired and noted in the result) — never in a bag of our
writer.
"""

from __future__ import annotations

import importlib.util
import time
from collections import Counter
from pathlib import Path

import pytest

CASES = 300  # 25 (bag, kind) pairs x 12; ~35 s here
SEED = 14


@pytest.fixture(scope="module")
def fz():
    path = Path(__file__).resolve().parents[1] / "scripts" / "fuzz_campaign.py"
    spec = importlib.util.spec_from_file_location("fuzz_campaign", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def rows(fz, tmp_path_factory):
    t0 = time.perf_counter()
    out = fz.campaign(CASES, SEED, tmp_path_factory.mktemp("fuzz"))
    print(f"\nfuzz: {CASES} cases, {len(out)} reads in {time.perf_counter() - t0:.1f} s")
    print(fz.table(out, ("bag", "reader")))
    return out


def test_no_traceback_no_hang_no_silent_wrong_data(fz, rows):
    bad = fz.failures(rows)
    assert not bad, "\n".join(
        f"case {r['case']} {r['bag']} {r['kind']} ({r['mutation']}) {r['reader']}: "
        f"{r['outcome']}: {r['detail']}"
        for r in bad[:20]
    )
    assert max(r["seconds"] for r in rows) < fz.TIME_LIMIT_S


def test_every_kind_on_every_bag_was_tried_and_mostly_caught(fz, rows):
    """The suite exercises what it claims: every (bag, kind) pair, every reader; and the
    corruptions are real (most are refused, not all harmless)."""
    pairs = {(r["bag"], r["kind"]) for r in rows}
    assert pairs == {
        (b, k) for b in fz.BAGS for k in fz.KINDS if k != "value" or b == "rosbags-plain"
    }
    per = Counter((r["bag"], r["reader"], r["outcome"]) for r in rows)
    for b in fz.BAGS:
        for reader in fz.READERS:
            n = sum(v for (bb, rr, _), v in per.items() if (bb, rr) == (b, reader))
            assert n == CASES // len(pairs) * sum(1 for p in pairs if p[0] == b)
            assert per[b, reader, "error"] > n // 3, (b, reader)
    # our writer's CRCs: every corruption of the .mcap is refused without --accept-partial
    ours = [r for r in rows if r["bag"] == "ours" and r["reader"] != "partial"]
    assert all(r["outcome"] in ("error", "same") for r in ours)
    mcap = [r for r in ours if not r["kind"].endswith("yaml") and r["kind"] != "flip_data"]
    assert all(r["outcome"] == "error" for r in mcap), Counter(r["outcome"] for r in mcap)
    # --accept-partial turns some refusals into flagged results, never into silent ones
    assert per["ours", "partial", "flagged"] > 0
    # the plausibility path: non-finite or huge values in a bag without CRCs never score
    value = [r for r in rows if r["kind"] == "value" and r["reader"] in ("compare", "replay")]
    assert value and all(
        r["outcome"] == "error" and "implausible input" in r["detail"] for r in value
    )


def test_errors_are_one_line_and_name_the_file_or_bag(rows):
    errs = [r for r in rows if r["outcome"] == "error"]
    assert errs
    for r in errs:
        assert "\n" not in r["detail"] and "Traceback" not in r["detail"]
        assert "/case/" in r["detail"], r["detail"]  # the path of the bag or its file
