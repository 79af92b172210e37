"""Bad input files (issue 19): every refusal is one line naming the field (or the line of
the YAML), exit status 2 from the CLI, no traceback, no file outside the output folder, and
the input files never changed.

First the findings one by one (scenario names that are paths, duplicate YAML keys, sizes
over the documented caps, numbers beyond a float, files that are not UTF-8, unclear
messages, ``--domain-id``), then a generated-input suite (hypothesis, derandomised):
params, scenario and sweep-spec files built from the schemas and mutated (types,
magnitudes, duplicate keys, encodings, path characters), through the loaders in process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imdrive_ros.analysis.sweep.spec import MAX_CASES, parse_spec
from imdrive_ros.cli.options import check_domain_id
from imdrive_ros.core.config import safe_yaml
from imdrive_ros.core.errors import ImdriveError, ParameterError
from imdrive_ros.core.params import SPECS, load_params, read_params_file
from imdrive_ros.core.scenario import MAX_SAMPLES, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
RATED = dict(n_rated_rpm=1440.0, T_rated=7.2)
SCENARIO = """\
scenario:
  name: T
  t_end: 0.2
  speed_reference: [[0.0, 0.0], [0.05, 0.0], [0.1, 100.0]]
  load_torque: [[0.0, 0.0], [0.15, 0.0], [0.15, 2.0]]
  plant_events: [{t: 0.05, param: R_r, scale: 1.5, ramp: 0.1}]
  sensor: {noise_std: 0.0, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 1}
  windows: [{name: w, t0: 0.15, t1: 0.2}]
"""


def ros(body: str) -> str:
    return "/**:\n  ros__parameters:\n" + textwrap.indent(textwrap.dedent(body), "    ")


def spec(body: str) -> str:
    return "sweep:\n" + textwrap.indent(textwrap.dedent(body), "  ")


def refused(call, *words):
    """``call()`` raises a ParameterError of one line holding every word; its text."""
    with pytest.raises(ParameterError) as ei:
        call()
    msg = str(ei.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def run_cli(*args, cwd):
    """``imdrive ARGS`` in a subprocess: (exit status, stdout, stderr)."""
    env = {**os.environ, "IMDRIVE_TRACEBACK": ""}
    p = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    return p.returncode, p.stdout, p.stderr


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ------------------------------------------------------------------ 1: names that are paths


@pytest.mark.parametrize(
    "name",
    ["../victim/important", "../../../../tmp/x", "sub/dir", "a\\0b", "", "x" * 65, "a b", "é"],
)
def test_a_scenario_name_outside_the_rule_is_refused_at_load(name):
    text = SCENARIO.replace("name: T", f'name: "{name}"')
    msg = refused(lambda: parse_scenario(text, **RATED), "scenario.name", "[A-Za-z0-9_.-]{1,64}")
    assert repr(yaml.safe_load(f'x: "{name}"')["x"])[:40] in msg


def test_a_scenario_without_a_name_takes_its_file_stem_made_to_fit(tmp_path):
    f = tmp_path / "my scenario (v2).yaml"
    f.write_text(SCENARIO.replace("  name: T\n", ""))
    assert load_scenario(f, **RATED).name == "my_scenario__v2_"
    assert parse_scenario(SCENARIO.replace("  name: T\n", ""), **RATED).name == "_string_"


def test_simulate_with_a_path_for_a_name_writes_nothing_and_exits_2(tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "important.png").write_bytes(b"keep")
    f = tmp_path / "evil.yaml"
    f.write_text(SCENARIO.replace("name: T", 'name: "../victim/important"'))
    before = snapshot(tmp_path)
    rc, out, err = run_cli(
        "simulate", "--scenario", f, "--out", tmp_path / "out" / "run", cwd=tmp_path
    )
    assert rc == 2 and err.count("\n") == 1 and "scenario.name" in err, err
    assert snapshot(tmp_path) == before  # nothing written, the input unchanged


# ------------------------------------------------------------------ 4: duplicate keys


def test_a_duplicate_key_in_a_params_file_is_refused_naming_key_and_line(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(ros("motor:\n  R_s: 1.54\n  R_s: 15.4\n"))
    refused(lambda: load_params(f), str(f), "duplicate key 'R_s' at line 5", "first at line 4")
    # a nested and a dotted key naming one parameter in one section are a duplicate too
    f.write_text(ros("motor:\n  R_s: 1.54\nmotor.R_s: 15.4\n"))
    refused(lambda: load_params(f), "motor.R_s", "given twice")
    # one parameter in two sections (/** and a node's) is an overlay, not a duplicate
    f.write_text(ros("motor: {R_s: 1.6}\n") + "/plant:\n  ros__parameters:\n    motor.R_s: 1.7\n")
    assert read_params_file(f)["motor.R_s"] == 1.7


def test_a_duplicate_key_in_a_scenario_or_a_sweep_spec_is_refused():
    text = SCENARIO.replace("  t_end: 0.2\n", "  t_end: 0.2\n  t_end: 0.3\n")
    refused(lambda: parse_scenario(text, **RATED), "duplicate key 't_end' at line 4")
    s = spec("observers: [asmo]\naxes:\n  speed_rpm: [100.0]\n  speed_rpm: [200.0]\n")
    refused(lambda: parse_spec(s, "s.yaml"), "s.yaml", "duplicate key 'speed_rpm' at line 5")


def test_the_loader_still_reads_what_yaml_allows():
    assert safe_yaml("a: &x {c: 1}\nb:\n  <<: *x\n  c: 2\n") == {"a": {"c": 1}, "b": {"c": 2}}
    assert safe_yaml("a: {b: 1}\nc: {b: 2}\n") == {"a": {"b": 1}, "c": {"b": 2}}
    for f in [ROOT / "config" / "seed_motor.yaml", *sorted((ROOT / "config").rglob("*.yaml"))]:
        text = f.read_text(encoding="utf-8")
        assert safe_yaml(text) == yaml.safe_load(text), f


# ------------------------------------------------------------------ 9: caps before allocating


def test_a_run_over_the_sample_cap_is_refused_before_any_array():
    sc = parse_scenario(SCENARIO.replace("t_end: 0.2", "t_end: 1.0e+4"), **RATED)
    msg = refused(lambda: sc.n_samples(1.0e-4), "scenario.t_end", str(MAX_SAMPLES), "100000001")
    assert "cap" in msg
    refused(lambda: sc.speed_reference_samples(1.0e-4), str(MAX_SAMPLES))


@pytest.mark.parametrize(
    "axis, size",
    [
        ("{from: 0.0, to: 1000.0, step: 1.0e-12}", "1e+15"),
        ("{from: 0.0, to: 1000.0, num: 100000000000}", "1e+11"),
        ("{from: -1.0e+308, to: 1.0e+308, step: 1.0}", "too many to count"),
    ],
)
def test_a_range_over_the_case_cap_is_refused_without_generating_it(axis, size):
    s = spec(f"observers: [asmo]\naxes:\n  speed_rpm: {axis}\n")
    t0 = time.perf_counter()
    refused(lambda: parse_spec(s, "s.yaml"), "sweep.axes.speed_rpm", size, str(MAX_CASES))
    assert time.perf_counter() - t0 < 1.0


def test_a_sweep_over_the_case_cap_is_refused():
    s = spec(
        "observers: [asmo, mras]\naxes:\n  speed_rpm: {from: 0.0, to: 1000.0, num: 1000}\n"
        "  load_Nm: {from: 0.0, to: 1.0, num: 100}\n"
    )
    refused(lambda: parse_spec(s, "s.yaml"), "200000 cases", str(MAX_CASES))
    s = spec(
        "observers: [asmo]\nsampling: {mode: monte_carlo, n: 1000000000}\n"
        "axes:\n  speed_rpm: {from: 0.0, to: 1.0}\n"
    )
    refused(lambda: parse_spec(s, "s.yaml"), "sweep.sampling.n", str(MAX_CASES))
    s = spec("observers: [asmo]\naxes:\n  speed_rpm: [1.0]\n  seed: {from: 0, to: 1000000000000}\n")
    refused(lambda: parse_spec(s, "s.yaml"), "sweep.axes.seed", str(MAX_CASES))


# ------------------------------------------------------------------ 10: overflow, encodings


def test_numbers_beyond_a_float_are_one_line():
    big = "9" * 400
    for name in ("motor.R_s", "motor.n_p"):
        msg = refused(lambda n=name: load_params({n: int(big)}), name, "400 digits", "too large")
        assert big not in msg
    # longer than Python converts (4300 digits): the loader refuses it
    refused(lambda: load_params(read_params_file_text(ros(f"motor: {{R_s: {'9' * 5000}}}\n"))))
    bp = SCENARIO.replace("[0.1, 100.0]]", "[1.0e+300, 100.0]]")
    refused(lambda: parse_scenario(bp, **RATED), "scenario.speed_reference[2]", "1e+300")
    ramp = SCENARIO.replace("ramp: 0.1", "ramp: 1.0e+300")
    refused(lambda: parse_scenario(ramp, **RATED), "scenario.plant_events[0].ramp", "1e+300")
    t_end = SCENARIO.replace("t_end: 0.2", f"t_end: {big}")
    refused(lambda: parse_scenario(t_end, **RATED), "scenario.t_end", "400 digits")


def read_params_file_text(text: str) -> dict:
    from imdrive_ros.core.params import parse_params_text

    return parse_params_text(text, "<p>")


@pytest.mark.parametrize("encoding", ["latin-1", "utf-16", "cp1252"])
def test_a_file_that_is_not_utf8_is_one_line_naming_it(tmp_path, encoding):
    p = tmp_path / "p.yaml"
    p.write_bytes(ros("# café\nmotor: {R_s: 1.5}\n").encode(encoding))
    refused(lambda: load_params(p), str(p), "UTF-8")
    s = tmp_path / "s.yaml"
    s.write_bytes(SCENARIO.replace("name: T", "name: T  # café").encode(encoding))
    refused(lambda: load_scenario(s, **RATED), str(s), "UTF-8")
    w = tmp_path / "w.yaml"
    w.write_bytes(spec("observers: [asmo]  # café\naxes: {speed_rpm: [1.0]}\n").encode(encoding))
    from imdrive_ros.analysis.sweep.spec import load_spec

    refused(lambda: load_spec(w), str(w), "UTF-8")


# ------------------------------------------------------------------ 12: messages


def test_a_float_yaml_reads_as_a_string_is_told_how_to_write_it():
    refused(lambda: load_params({"controller.I_max": "1.0e12"}), "controller.I_max", "1.0e+12")
    refused(lambda: load_params({"drive.T_s": "1e-4"}), "drive.T_s", "1.0e-4", "YAML 1.1")
    msg = refused(lambda: load_params({"motor.R_s": "abc"}), "motor.R_s")
    assert "dot" not in msg  # no hint where none applies


def test_an_unknown_sweep_parameter_says_so():
    s = spec("observers: [asmo]\naxes:\n  speed_rpm: [1.0]\n  motor.R_zz: [1.0, 2.0]\n")
    msg = refused(lambda: parse_spec(s, "s.yaml"), "sweep.axes.motor.R_zz", "unknown parameter")
    assert "None" not in msg


def test_domain_id_is_checked(capsys):
    for bad in (-1, 233, 300):
        assert not check_domain_id("launch", bad)
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--domain-id = {bad}" in err and "0..232" in err
    for warned in (102, 150, 214):  # their ports in Linux's ephemeral range
        assert check_domain_id("launch", warned) and "warning" in capsys.readouterr().err
    for safe in (0, 101, 215, 232):  # the ROS 2 documentation's Linux-safe ranges
        assert check_domain_id("launch", safe) and capsys.readouterr().err == ""
    assert check_domain_id("launch", None) and capsys.readouterr().err == ""


# ------------------------------------------------------------------ the CLI: exit 2, one line


def test_every_refusal_is_one_line_and_exit_2_from_the_cli(tmp_path):
    files = {
        "dup.yaml": ros("motor:\n  R_s: 1.54\n  R_s: 15.4\n").encode(),
        "imax.yaml": ros("controller: {I_max: 1.0e12}\n").encode(),
        "big.yaml": ros(f"motor: {{n_p: {'9' * 400}}}\n").encode(),
        "latin.yaml": ros("# café\nmotor: {R_s: 1.5}\n").encode("latin-1"),
        "long.yaml": SCENARIO.replace("t_end: 0.2", "t_end: 1.0e+4").encode(),
        "step.yaml": spec(
            "observers: [asmo]\naxes:\n  speed_rpm: {from: 0.0, to: 1.0, step: 1.0e-12}\n"
        ).encode(),
        "rzz.yaml": spec(
            "observers: [asmo]\naxes:\n  speed_rpm: [1.0]\n  motor.R_zz: [1.0]\n"
        ).encode(),
    }
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    before = snapshot(tmp_path)
    runs = [
        (["simulate", "--params", "dup.yaml", "--out", "o"], "line 5"),
        (["simulate", "--params", "imax.yaml", "--out", "o"], "1.0e+12"),
        (["simulate", "--params", "big.yaml", "--out", "o"], "motor.n_p"),
        (["simulate", "--params", "latin.yaml", "--out", "o"], "UTF-8"),
        (["simulate", "--scenario", "long.yaml", "--out", "o"], str(MAX_SAMPLES)),
        (["sweep", "step.yaml", "--dry-run"], str(MAX_CASES)),
        (["sweep", "rzz.yaml", "--dry-run"], "unknown parameter"),
        (["launch", "--domain-id", "300"], "0..232"),
        (["launch", "--domain-id", "-1"], "0..232"),
    ]
    for args, word in runs:
        rc, out, err = run_cli(*args, cwd=tmp_path)
        assert rc == 2, (args, rc, err)
        assert err.count("\n") == 1 and word in err and "Traceback" not in err, (args, err)
    assert snapshot(tmp_path) == before  # inputs unchanged, no output


# ------------------------------------------------------------------ generated inputs

# Values that break a rule in every way a YAML text can: types, magnitudes, spellings.
TOKENS = [
    "1.0e12",
    "1e-4",
    "'1.5'",
    "9" * 400,
    "-" + "9" * 30,
    "1.0e+300",
    "-1.0e+300",
    ".inf",
    "-.inf",
    ".nan",
    "0",
    "-1",
    "0.0",
    "true",
    "~",
    "''",
    "[]",
    "{}",
    "[1.0, 2.0]",
    "{a: 1}",
    "!!binary aGk=",
    "2001-12-14",
    "0x1F",
    "0o17",
    "1_000.5",
    "'../x/y'",
    '"a\\0b"',
    "&a 1.0",
    "*nope",
    "!!python/object:os.system {}",
    "'" + "x" * 300 + "'",
    "é",
    "[[[[1]]]]",
]
FLOATS = st.floats(allow_nan=True, allow_infinity=True).map(repr)
BIG = st.integers(min_value=-(10**500), max_value=10**500).map(str)
TOKEN = st.one_of(st.sampled_from(TOKENS), FLOATS, BIG)
SETTINGS = settings(
    derandomize=True,
    max_examples=120,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
SEED_TEXT = (ROOT / "config" / "seed_motor.yaml").read_text(encoding="utf-8")
SCENARIO_FIELDS = [
    "name",
    "t_end",
    "speed_reference[1][0]",
    "speed_reference[2][1]",
    "load_torque[2][1]",
    "plant_events[0].t",
    "plant_events[0].scale",
    "plant_events[0].ramp",
    "plant_events[0].param",
    "sensor.noise_std",
    "sensor.offset[1]",
    "sensor.quantum",
    "sensor.seed",
    "windows[0].t0",
    "windows[0].name",
    "units",
    "description",
]


def mutate_bytes(data: bytes, how: str, where: int) -> bytes:
    """The text's bytes with a mutation of its encoding or its lines."""
    lines = data.split(b"\n")
    i = where % max(1, len(lines) - 1)
    if how == "latin-1":
        return data.decode("utf-8").replace("#", "# é", 1).encode("latin-1", "replace")
    if how == "utf-16":
        return data.decode("utf-8").encode("utf-16")
    if how == "bad byte":
        return data[: where % len(data)] + b"\xff" + data[where % len(data) :]
    if how == "nul":
        return data[: where % len(data)] + b"\x00" + data[where % len(data) :]
    if how == "duplicate line":
        return b"\n".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])
    if how == "drop line":
        return b"\n".join(lines[:i] + lines[i + 1 :])
    if how == "cut":
        return data[: where % len(data)]
    return data


def set_token(text: str, key: str, token: str) -> str:
    """``text`` (a params file in the seed's layout) with the value of the leaf ``key``
    (group.field) replaced by the raw YAML ``token``."""
    group, field = key.split(".", 1)
    out, in_group = [], False
    for line in text.split("\n"):
        stripped = line.split("#")[0].strip()
        if line.startswith("    ") and not line.startswith("     ") and stripped.endswith(":"):
            in_group = stripped[:-1] == group
        if in_group and stripped.startswith(field + ":"):
            indent = line[: len(line) - len(line.lstrip())]
            line = f"{indent}{field}: {token}"
        out.append(line)
    return "\n".join(out)


def check_outcome(call):
    """``call()`` returns, or raises an ImdriveError of one line (nothing else)."""
    try:
        call()
    except ImdriveError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)
        assert "Traceback" not in msg


@SETTINGS
@given(
    key=st.sampled_from(sorted(SPECS)),
    token=TOKEN,
    how=st.sampled_from(
        [
            "none",
            "none",
            "latin-1",
            "utf-16",
            "bad byte",
            "nul",
            "duplicate line",
            "drop line",
            "cut",
        ]
    ),
    where=st.integers(0, 10**6),
)
def test_generated_params_files_raise_only_one_line_project_errors(
    tmp_path, key, token, how, where
):
    f = tmp_path / "p.yaml"
    data = mutate_bytes(set_token(SEED_TEXT, key, token).encode("utf-8"), how, where)
    f.write_bytes(data)
    check_outcome(lambda: load_params(f))
    assert f.read_bytes() == data  # never changed


def scenario_with(field: str, token: str) -> str:
    doc = yaml.safe_load(SCENARIO)["scenario"]
    doc["units"] = {"speed": "rpm", "torque": "N*m"}
    doc["description"] = "d"
    parts = field.replace("]", "").replace("[", ".").split(".")
    node = doc
    for p in parts[:-1]:
        node = node[int(p)] if p.isdigit() else node[p]
    last = parts[-1]
    node[int(last) if last.isdigit() else last] = "__TOKEN__"
    text = yaml.safe_dump({"scenario": doc}, default_flow_style=None, sort_keys=False)
    return text.replace("__TOKEN__", token)


@SETTINGS
@given(
    field=st.sampled_from(SCENARIO_FIELDS),
    token=TOKEN,
    how=st.sampled_from(
        [
            "none",
            "none",
            "latin-1",
            "utf-16",
            "bad byte",
            "nul",
            "duplicate line",
            "drop line",
            "cut",
        ]
    ),
    where=st.integers(0, 10**6),
    stem=st.text(
        st.characters(blacklist_characters="/\\\x00\n\r", blacklist_categories=("Cs",)),
        min_size=1,
        max_size=20,
    ),
)
def test_generated_scenario_files_raise_only_one_line_project_errors(
    tmp_path, field, token, how, where, stem
):
    try:
        f = tmp_path / f"{stem}.yaml"
        f.write_bytes(b"")
    except OSError:  # a name the file system refuses
        f = tmp_path / "s.yaml"
    data = mutate_bytes(scenario_with(field, token).encode("utf-8"), how, where)
    f.write_bytes(data)

    def load():
        sc = load_scenario(f, **RATED)
        assert sc.name and len(sc.name) <= 64 and "/" not in sc.name and sc.name not in (".", "..")
        sc.n_samples(1.0e-4)

    check_outcome(load)
    assert f.read_bytes() == data


@SETTINGS
@given(
    token=TOKEN,
    slot=st.sampled_from(
        [
            "speed_rpm: {from: 0.0, to: 100.0, step: X}",
            "speed_rpm: {from: 0.0, to: X, num: 3}",
            "speed_rpm: {from: 0.0, to: 100.0, num: X}",
            "speed_rpm: [X]",
            "motor.R_s: [X]",
            "seed: {from: 0, to: X}",
            "noise_std: [X]",
        ]
    ),
    how=st.sampled_from(["none", "none", "duplicate line", "bad byte", "cut"]),
    where=st.integers(0, 10**6),
)
def test_generated_sweep_specs_raise_only_one_line_project_errors(token, slot, how, where):
    extra = "" if slot.startswith("speed_rpm") else "  speed_rpm: [100.0]\n"
    text = spec(f"observers: [asmo]\naxes:\n{extra}  {slot.replace('X', token)}\n")
    data = mutate_bytes(text.encode("utf-8"), how, where)
    t0 = time.perf_counter()
    check_outcome(lambda: parse_spec(data.decode("utf-8", "replace"), "s.yaml"))
    assert time.perf_counter() - t0 < 2.0


# ------------------------------------------------------------------ on demand: through the CLI

CAMPAIGN = int(os.environ.get("IMDRIVE_INPUT_CAMPAIGN", "0") or 0)


@pytest.mark.skipif(
    not CAMPAIGN, reason="the CLI campaign runs on demand: IMDRIVE_INPUT_CAMPAIGN=2000"
)
def test_generated_files_through_the_cli(tmp_path):
    """``IMDRIVE_INPUT_CAMPAIGN=N`` files (params, scenarios, sweep specs in turn, built and
    mutated as above, seeded by their index) through the command line: ``imdrive scenarios
    --params``, ``imdrive simulate --scenario`` and ``imdrive sweep --dry-run``. Every run
    ends in exit 0, 1 or 2 within its time limit (no 3, no hang), a refusal is one line on
    stderr, nothing prints a traceback, and the input file is never changed. Prints the
    counts of each outcome."""
    import random

    tokens = [*TOKENS, "1.0e+3", "0.5", "2"]
    hows = ["none", "none", "latin-1", "utf-16", "bad byte", "nul", "duplicate line", "cut"]
    keys = sorted(SPECS)
    counts: dict[tuple[str, int], int] = {}
    bad: list[str] = []
    for n in range(CAMPAIGN):
        rnd = random.Random(n)
        token, how, where = rnd.choice(tokens), rnd.choice(hows), rnd.randrange(10**6)
        kind = ("params", "scenario", "sweep")[n % 3]
        if kind == "params":
            text = set_token(SEED_TEXT, rnd.choice(keys), token)
            args = ["scenarios", "--params", "in.yaml"]
        elif kind == "scenario":
            text = scenario_with(rnd.choice(SCENARIO_FIELDS), token)
            args = ["simulate", "--scenario", "in.yaml", "--out", f"out{n}"]
        else:
            text = spec(f"observers: [asmo]\naxes:\n  speed_rpm: [{token}]\n")
            args = ["sweep", "in.yaml", "--dry-run"]
        d = tmp_path / str(n)
        d.mkdir()
        data = mutate_bytes(text.encode("utf-8"), how, where)
        (d / "in.yaml").write_bytes(data)
        try:
            rc, _, err = run_cli(*args, cwd=d)
        except subprocess.TimeoutExpired:
            rc, err = -1, "timeout"
        counts[(kind, rc)] = counts.get((kind, rc), 0) + 1
        if rc not in (0, 1, 2) or "Traceback" in err or (rc == 2 and err.count("\n") != 1):
            bad.append(f"#{n} {kind} {token!r} {how}: exit {rc}: {err.strip()[:300]}")
        if (d / "in.yaml").read_bytes() != data:
            bad.append(f"#{n} {kind}: the input file changed")
    print("\n".join(f"{k} exit {rc}: {c}" for (k, rc), c in sorted(counts.items())))
    assert not bad, "\n".join(bad[:20])


def test_a_run_that_trips_at_its_first_sample_is_summarised_not_a_traceback(tmp_path):
    """Found by the CLI campaign: a scenario whose sensor noise (1000.5 A, YAML's
    ``1_000.5``) trips the inverter at sample 0 ended in an IndexError in the summary's
    load-step analysis (a step the run never reached); now exit 1, the trip named."""
    (tmp_path / "s.yaml").write_text(SCENARIO.replace("noise_std: 0.0", "noise_std: 1_000.5"))
    rc, out, err = run_cli("simulate", "--scenario", "s.yaml", "--out", "o", cwd=tmp_path)
    assert rc == 1, (rc, err)
    assert "over-current trip" in out and "Traceback" not in out + err
