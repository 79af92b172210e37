"""Offline simulator: lock-step order, recorded bag against the contract, 2.2 kW motor,
failures that keep data, the CLI."""

from __future__ import annotations

import contextlib
import errno
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from imdrive_ros import topics as T
from imdrive_ros.bag import read_bag
from imdrive_ros.cli import main as cli_main
from imdrive_ros.core.lockstep import Drive
from imdrive_ros.core.params import Params, load_params, parse_params_text
from imdrive_ros.core.scenario import load_scenario, parse_scenario
from imdrive_ros.recording import write_sim_bag
from imdrive_ros.sim import simulate

REPO = Path(__file__).resolve().parents[1]
RPM = 30.0 / math.pi
SHORT = """scenario:
  name: short
  description: "short S1-like run for bag tests"
  t_end: 0.5
  speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.5, 300.0]]
  load_torque: [[0.0, 0.0], [0.45, 0.0], [0.45, 3.0]]
  sensor: {noise_std: 0.02, offset: [0.0, 0.0, 0.0], quantum: 0.0, seed: 7}
  windows:
    - {name: ramp, t0: 0.35, t1: 0.5}
"""


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def short_run(params):
    sc = parse_scenario(SHORT, n_rated_rpm=1440.0, T_rated=7.2, source="short")
    return simulate(params, sc, sensored=True)


@pytest.fixture(scope="module")
def short_bag(short_run, tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "short"
    counts = write_sim_bag(short_run, path)
    return path, counts


LOCKSTEP = [
    T.PHASE_CURRENTS,
    T.MOTOR_JOINT_STATE,
    T.MOTOR_ROTOR_FLUX,
    T.SPEED_REFERENCE,
    T.LOAD_TORQUE,
    T.VOLTAGE_COMMAND,
    T.PHASE_VOLTAGES,
    T.EST_JOINT_STATE,
    T.EST_ROTOR_FLUX,
    T.EST_ROTOR_RESISTANCE,
]


def test_bag_holds_every_sample_with_integer_ns_stamps(short_run, short_bag):
    path, counts = short_bag
    n = short_run.n
    assert n == 5001
    data = read_bag(path)
    want = np.arange(n, dtype=np.int64) * 100_000
    for topic in LOCKSTEP:
        td = data.topics[topic]
        assert counts[topic] == n, topic
        assert np.array_equal(td.t_ns, want), topic
        assert np.array_equal(td.log_ns, want), topic
        assert td.msgtype == T.TYPES[topic]


def test_bag_values_equal_the_simulated_floats_bit_for_bit(short_run, short_bag):
    data = read_bag(short_bag[0])
    s = short_run.signals
    i = data.topics[T.PHASE_CURRENTS].fields
    assert np.array_equal(i["x"], s["i_a"]) and np.array_equal(i["z"], s["i_c"])
    v = data.topics[T.VOLTAGE_COMMAND].fields
    assert np.array_equal(v["y"], s["v_ref_b"])
    js = data.topics[T.MOTOR_JOINT_STATE].fields
    assert np.array_equal(js["velocity"], s["w_m"])
    assert np.array_equal(js["effort"], s["T_e"])
    assert np.array_equal(data.topics[T.SPEED_REFERENCE].fields["velocity"], s["w_m_ref"])
    assert np.array_equal(data.topics[T.LOAD_TORQUE].fields["torque_z"], s["T_L"])
    ef = data.topics[T.EST_ROTOR_FLUX].fields
    assert np.array_equal(ef["x"], s["psi_r_hat_a"])
    assert np.allclose(ef["z"], np.hypot(s["psi_r_hat_a"], s["psi_r_hat_b"]), rtol=1e-15)


def test_bag_carries_the_rotor_current_estimate(short_run, short_bag, params):
    """/estimator/rotor_current = (psi_r_hat - L_m i_s)/L_r from the estimate and the
    measured current (design note §3.1)."""
    s = short_run.signals
    rc = read_bag(short_bag[0]).topics[T.EST_ROTOR_CURRENT]
    assert rc.count == short_run.n
    m = params.motor
    i_ab = (
        (2 / 3) * s["i_a"] - (s["i_b"] + s["i_c"]) / 3 + 1j * (s["i_b"] - s["i_c"]) / math.sqrt(3)
    )
    i_r = (s["psi_r_hat_a"] + 1j * s["psi_r_hat_b"] - m.L_m * i_ab) / m.L_r
    assert np.allclose(rc.fields["x"], i_r.real, atol=1e-12)
    assert np.allclose(rc.fields["y"], i_r.imag, atol=1e-12)


def test_bag_is_self_describing(short_run, short_bag, params):
    path = short_bag[0]
    data = read_bag(path)
    assert Params.from_flat(parse_params_text(data.params_text)) == params
    assert data.scenario_text == SHORT
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    start_copy = yaml.safe_load((path / "imdrive.yaml").read_text())
    assert start_copy["imdrive.params"] == data.params_text
    assert start_copy["imdrive.scenario"] == SHORT


def test_bag_reads_back_with_the_independent_mcap_ros2_reader(short_run, short_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcaps = list(short_bag[0].glob("*.mcap"))
    counts: dict[str, int] = {}
    first_v = None
    with open(mcaps[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == T.PHASE_VOLTAGES and first_v is None and message.log_time > 0:
                first_v = (message.log_time, msg.vector.x, msg.header.stamp.nanosec)
            if channel.topic == T.SPEED_REFERENCE and message.log_time == 0:
                assert list(msg.name) == ["rotor"] and len(msg.position) == 0
    for topic in LOCKSTEP:
        assert counts[topic] == short_run.n
    assert first_v == (100_000, short_run["v_a"][1], 100_000)


def test_check_bag_tool_accepts_the_bag_if_available(short_bag):
    # ../shared beside the repository, or beside the folder of a git worktree
    found = [p / "shared" / "tools" / "check_bag.py" for p in REPO.parents]
    tool = next((f for f in found if f.is_file()), None)
    if tool is None:
        pytest.skip(f"no shared/tools/check_bag.py in a folder above {REPO} (a user's clone)")
    out = subprocess.run(
        [sys.executable, str(tool), str(short_bag[0])], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "ERROR" not in out.stdout


def test_lockstep_timing_one_sample_delay(short_run, params):
    """The command stamped t_0 is zero; the applied voltage stamped t_k is what the plant
    integrated over [t_k, t_k+1): re-integrating the plant with the recorded voltages from
    the start reproduces the recorded speed exactly."""
    s = short_run.signals
    assert s["v_ref_a"][0] == s["v_ref_b"][0] == s["v_ref_c"][0] == 0.0
    from imdrive_ros.core.machine import InductionMachine
    from imdrive_ros.core.transforms import abc_to_ab

    m = InductionMachine(params.motor)
    for k in range(2000):
        assert m.w_m == s["w_m"][k]
        m.step(abc_to_ab(s["v_a"][k], s["v_b"][k], s["v_c"][k]), s["T_L"][k], params.drive.T_s)


def test_sensor_noise_is_seeded_and_reproducible(short_run, params):
    again = simulate(params, short_run.scenario, sensored=True)
    assert np.array_equal(again["i_a"], short_run["i_a"])
    assert np.array_equal(again["w_m"], short_run["w_m"])


def test_2p2kw_motor_per_unit_s1_reaches_rated_speed_and_torque():
    p = load_params(REPO / "config" / "motor_2p2kw.yaml")
    sc = load_scenario("S1pu", n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    r = simulate(p, sc, sensored=True)
    assert r.error is None
    t = r.t
    for w in sc.windows:  # the end of each window: the 2.2 kW motor recovers more slowly
        m = (t >= w.t1 - 0.1) & (t <= w.t1)
        assert np.mean(r["w_m"][m]) * RPM == pytest.approx(p.motor.n_rated, rel=0.005), w.name
    loaded = [w for w in sc.windows if "loaded" in w.name][0]
    m = (t >= loaded.t1 - 0.1) & (t <= loaded.t1)
    expect = p.motor.T_rated + p.motor.B * np.mean(r["w_m"][m])
    assert np.mean(r["T_e"][m]) == pytest.approx(expect, rel=0.01)
    assert np.hypot(r["i_d_ref"], r["i_q_ref"]).max() <= p.controller.I_max * (1 + 1e-12)


def test_a_failing_run_keeps_its_samples_and_names_the_error(params, tmp_path):
    sc = parse_scenario(SHORT, n_rated_rpm=1440.0, T_rated=7.2, source="short")
    drive = Drive(params, sensored=True)
    real = drive.estimator.correct
    calls = {"n": 0}

    def broken(i_abc, w):
        calls["n"] += 1
        if calls["n"] > 1234:
            i_abc = (math.nan, 0.0, 0.0)
        return real(i_abc, w)

    drive.estimator.correct = broken
    r = simulate(params, sc, sensored=True, drive=drive)
    assert r.n == 1234
    assert "sample 1234" in r.error and "i_s_ab" in r.error
    counts = write_sim_bag(r, tmp_path / "partial")
    assert counts[T.PHASE_CURRENTS] == 1234
    assert read_bag(tmp_path / "partial").topics[T.MOTOR_JOINT_STATE].count == 1234


def test_current_model_cannot_run_sensorless():
    with pytest.raises(ValueError, match="needs the measured speed"):
        Drive(load_params({"estimator.type": "current_model"}), sensored=False)


def test_cli_simulate_writes_bag_summary_and_plot(tmp_path, capsys):
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "run"
    assert cli_main(["simulate", "--scenario", str(scen), "--sensored", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ramp" in text and "us/sample" in text
    assert "est mean" in text and "est RMS" in text and "run max |e|" in text and " J " in text
    assert (out / "metadata.yaml").is_file()
    png = out / "short.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # never overwrite a bag
    assert cli_main(["simulate", "--scenario", str(scen), "--sensored", "--out", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert cli_main(["bag", "info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "/motor/phase_currents" in info and "5001" in info and "motor:" in info


def test_cli_refuses_sensorless_with_an_observer_that_needs_the_speed(tmp_path, capsys):
    cm = tmp_path / "cm.yaml"
    cm.write_text("/**:\n  ros__parameters:\n    estimator:\n      type: current_model\n")
    assert (
        cli_main(
            ["simulate", "--scenario", "S1", "--params", str(cm), "--out", str(tmp_path / "x")]
        )
        == 2
    )
    assert "needs the measured speed" in capsys.readouterr().err


def test_cli_bad_params_file_names_the_parameter(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    motor:\n      L_m: 0.2\n")
    assert (
        cli_main(["simulate", "--sensored", "--params", str(bad), "--out", str(tmp_path / "x")])
        == 2
    )
    err = capsys.readouterr().err
    assert "motor.L_m" in err and "0.2" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "extra, want",
    [
        (
            "  plant_events: [{t: 0.0, param: L_m, scale: 1.2}]\n",
            "imdrive simulate: scenario.plant_events: the plant at sample 0 (t = 0.0000 s) is "
            "refused: motor.L_m = 0.1098: must be < motor.L_s = 0.1004",
        ),
        (  # refused mid-run: refused before it too, the input is bad all the same
            "  plant_events: [{t: 0.05, param: L_m, scale: 1.2, ramp: 0.1}]\n",
            "imdrive simulate: scenario.plant_events: the plant at sample 796 (t = 0.0796 s) "
            "is refused: motor.L_m = 0.0969168: must be <= motor.L_r = 0.0969",
        ),
        (
            "  sensor: {offset: [1.0e+300, 0.0, 0.0]}\n",
            "imdrive simulate: scenario bad cannot start, nothing written: sample 0 (t = "
            "0.0000 s): inverter input voltage_command = (nan, nan, nan): must be finite",
        ),
    ],
    ids=["L_m_at_0", "L_m_ramp", "offset_1e300"],
)
def test_cli_a_scenario_refused_before_or_at_its_first_sample_is_exit_2_and_one_line(
    tmp_path, extra, want
):
    """Issue 19, item 8: these ended in `internal error: IndexError: index -1 is out of
    bounds` (exit 3) after writing a bag of no sample."""
    scen = tmp_path / "bad.yaml"
    scen.write_text(
        "scenario:\n  name: bad\n  t_end: 0.2\n  speed_reference: [[0.0, 0.0]]\n" + extra
    )
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", "simulate", "--scenario", str(scen)]
        + ["--sensored", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [r.stderr.strip()] and r.stderr.startswith(want), r.stderr
    assert r.stdout == "" and not out.exists() and list(tmp_path.iterdir()) == [scen]


@contextlib.contextmanager
def read_only_dir(path: Path):
    """A folder nobody may write into: mode 555, or for root (whom modes do not stop) the
    immutable attribute (chattr +i); skipped where neither holds."""
    path.mkdir()
    root = os.geteuid() == 0
    if root:
        r = subprocess.run(["chattr", "+i", str(path)], capture_output=True)
        if r.returncode:
            pytest.skip("root, and chattr +i is refused here: no read-only folder to test")
    else:
        path.chmod(0o555)
    try:
        with pytest.raises(OSError):
            (path / "probe").touch()
        yield path
    finally:
        if root:
            subprocess.run(["chattr", "-i", str(path)], check=True)
        else:
            path.chmod(0o755)


@pytest.mark.parametrize("sub", ["run", "sub/run"])
def test_cli_simulate_into_a_read_only_folder_is_one_line_before_the_run(tmp_path, sub):
    """Issue 19, item 11: three chained tracebacks of the plotting process, then
    `internal error: OSError`, and a 0-byte .tmp.png; now one line, exit 2, before the run
    (nothing simulated), nothing left."""
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    with read_only_dir(tmp_path / "ro") as ro:
        r = subprocess.run(
            [sys.executable, "-m", "imdrive_ros.cli", "simulate", "--scenario", str(scen)]
            + ["--sensored", "--out", str(ro / sub)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert list(ro.iterdir()) == []
    assert r.returncode == 2, r.stderr
    assert r.stdout == "" and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"imdrive simulate: --out {ro / sub}: cannot write there: ")
    named = ro / "sub" if "/" in sub else ro / ".run.tmp.short.png"  # what could not be made
    assert r.stderr.rstrip().endswith(f"({named})"), r.stderr


class _FullDisk:
    """A file whose writes fail with ENOSPC once ``room`` bytes are written (a disk that
    fills during the write)."""

    def __init__(self, fh, room: int):
        self.fh, self.room = fh, room

    def write(self, b) -> int:
        if len(b) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(b)
        return self.fh.write(b)

    def __getattr__(self, name):
        return getattr(self.fh, name)


def test_cli_simulate_on_a_full_disk_is_one_line_and_the_bag_is_recoverable(
    tmp_path, capsys, monkeypatch
):
    """The bag's writes fail with ENOSPC after 300 kB: one line naming it (exit 2), no
    temporary file left (plot, imdrive.yaml, metadata.yaml), the part written kept, and
    `imdrive bag reindex` recovers it once there is room again."""
    import imdrive_ros.bag.writer as W

    real_open = open
    full = lambda f, mode: _FullDisk(real_open(f, mode), 300_000)  # noqa: E731
    monkeypatch.setattr(W, "open", full, raising=False)
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "run"
    assert cli_main(["simulate", "--scenario", str(scen), "--sensored", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == (
        f"imdrive simulate: cannot write the bag {out}: No space left on device; the part "
        f"written is kept (imdrive bag reindex {out} recovers what it can)\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "short.yaml"]
    assert sorted(p.name for p in out.iterdir()) == ["imdrive.yaml", "run.mcap"]
    monkeypatch.undo()
    assert cli_main(["bag", "reindex", str(out)]) == 0
    capsys.readouterr()
    got = read_bag(out).topics[T.PHASE_CURRENTS]
    assert 0 < got.count < 5001  # the complete chunks before the disk filled


def test_a_full_disk_while_the_plot_is_written_is_one_line_and_leaves_no_tmp_png(
    tmp_path, capsys, monkeypatch
):
    """The plot's savefig fails with ENOSPC in the plotting process (after writing part of
    the file): one line, exit 2, the bag complete, no .tmp.png, no traceback of the
    plotting process."""
    import imdrive_ros.analysis.summary as S

    monkeypatch.setattr(S, "plot_run", _plot_on_a_full_disk)
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "run"
    assert cli_main(["simulate", "--scenario", str(scen), "--sensored", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err == (
        f"imdrive simulate: cannot write the plot {out / 'short.png'}: No space left on "
        f"device; the bag {out} is complete\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "short.yaml"]
    assert read_bag(out).topics[T.PHASE_CURRENTS].count == 5001


def _plot_on_a_full_disk(result, png):
    Path(png).write_bytes(b"\x89PNG partial")
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_bag_reindex_on_a_full_disk_names_the_error(tmp_path, capsys, monkeypatch):
    """`bag reindex` said "No space left on device (None)": an OSError without a file name
    is its text alone, one with a file name adds it."""
    import imdrive_ros.bag.reindex as R

    def full(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(R, "reindex", full)
    assert cli_main(["bag", "reindex", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"imdrive bag reindex: {tmp_path}: No space left on device\n"

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path / "x.tmp"))

    monkeypatch.setattr(R, "reindex", denied)
    assert cli_main(["bag", "reindex", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == f"imdrive bag reindex: {tmp_path}: Permission denied ({tmp_path / 'x.tmp'})\n"


def test_core_imports_nothing_of_ros():
    """No ROS (nor bag, nor plotting) import anywhere under imdrive_ros/core."""
    import ast

    forbidden = {
        "rclpy",
        "rosbags",
        "mcap",
        "mcap_ros2",
        "std_msgs",
        "geometry_msgs",
        "sensor_msgs",
        "rosgraph_msgs",
        "builtin_interfaces",
        "diagnostic_msgs",
        "ament_index_python",
        "launch",
        "launch_ros",
        "matplotlib",
    }
    core = REPO / "imdrive_ros" / "core"
    files = list(core.rglob("*.py"))
    assert len(files) >= 8
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            for n in names:
                assert n.split(".")[0] not in forbidden, f"{f.name} imports {n}"
    code = (
        "import sys, imdrive_ros.core.lockstep, imdrive_ros.core.metrics, "
        "imdrive_ros.core.scenario; bad = [m for m in sys.modules if m.split('.')[0] in "
        f"{sorted(forbidden)!r}]; print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_cli_scenarios_lists_them_at_the_motors_rated_point(tmp_path, capsys):
    """Before the fix the rated point was fixed at 1440 rpm / 7.2 N m: the per-unit S1pu
    read the seed motor's values whatever motor --params gave."""
    assert cli_main(["scenarios"]) == 0
    seed = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()}
    assert "1440 rpm" in seed["S1pu"] and "7.20 N*m" in seed["S1pu"] and "S6" in seed
    cfg = Path(__file__).resolve().parents[1] / "config" / "motor_2p2kw.yaml"
    assert cli_main(["scenarios", "--params", str(cfg)]) == 0
    big = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()}
    assert "1439 rpm" in big["S1pu"] and "14.60 N*m" in big["S1pu"]
    assert big["S1"] == seed["S1"]  # a scenario in rpm and N m does not scale
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    motor:\n      L_m: 0.2\n")
    assert cli_main(["scenarios", "--params", str(bad)]) == 2
    assert "motor.L_m" in capsys.readouterr().err


def test_cli_simulate_stepwise_gives_the_same_bag(tmp_path, capsys):
    """--stepwise: the per-sample path; the same samples as the default fused loop."""
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    for name, extra in (("fused", []), ("step", ["--stepwise"])):
        args = ["simulate", "--scenario", str(scen), "--sensored", "--out", str(tmp_path / name)]
        assert cli_main(args + extra) == 0
    capsys.readouterr()
    a, b = read_bag(tmp_path / "fused"), read_bag(tmp_path / "step")
    for topic in LOCKSTEP:
        fa, fb = a.topics[topic].fields, b.topics[topic].fields
        assert fa.keys() == fb.keys()
        for k in fa:
            x, y = np.asarray(fa[k]), np.asarray(fb[k])
            same = x.tobytes() == y.tobytes() if x.dtype.kind == "f" else np.array_equal(x, y)
            assert same, (topic, k)


def test_cli_parsing_imports_no_heavy_package():
    """`imdrive --help` and `imdrive scenarios` import neither numba nor matplotlib nor
    dask nor rclpy (`--help` not even numpy); the sweep's parser is built only for `imdrive sweep`, and the others
    list it with the same one-line help."""
    code = (
        "import sys\n"
        "from imdrive_ros.cli import main\n"
        "for argv in (['--help'], ['scenarios']):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = ('numba', 'matplotlib', 'dask', 'rclpy', 'distributed')\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
    code = code.replace("['--help'], ['scenarios']", "['--help'],").replace(
        "'distributed')", "'distributed', 'numpy', 'yaml')"
    )
    out = subprocess.run(  # --help alone: not even numpy (the bag package loads lazily)
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
    import argparse

    from imdrive_ros.analysis.sweep.cli import add_sweep_parser
    from imdrive_ros.cli import SWEEP_HELP, build_parser

    real = argparse.ArgumentParser().add_subparsers()
    add_sweep_parser(real)
    assert real._choices_actions[0].help == SWEEP_HELP
    full = build_parser()  # the whole parser, the sweep's included
    assert full.parse_args(["sweep", "spec.yaml", "--dry-run"]).dry_run


def test_compile_notice_says_it_once_on_a_cache_miss_only():
    from imdrive_ros.core import _kernels

    if not _kernels.JIT:
        pytest.skip("numba kernels disabled")
    import numba

    said = []

    def fresh(x):  # not cached: compiled on its first call in this process
        return x + 1.0

    f = numba.njit(fresh)
    with _kernels.compile_notice(said.append, "compiling"):
        f(1.0)
        f(2.0)  # compiled already
        numba.njit(fresh)(3.0)  # another compilation: still one line
    assert said == ["compiling"]
    said.clear()
    with _kernels.compile_notice(said.append, "compiling"):
        _kernels.clarke(1.0, 2.0, 3.0)  # from the on-disk cache
    assert said == []


@pytest.mark.parametrize("t, ramp, sample", [(0.0, 0.0, 0), (0.05, 0.1, 796)])
def test_cli_launch_refuses_a_scenario_the_plant_would_refuse_before_any_node(
    tmp_path, t, ramp, sample
):
    """`launch` checked the sample cap but not the plant events, so the network started and
    the plant node failed mid-run; now it refuses the scenario with simulate's line, before
    any node starts (no domain taken, nothing written)."""
    scen = tmp_path / "bad.yaml"
    scen.write_text(
        "scenario:\n  name: bad\n  t_end: 0.2\n  speed_reference: [[0.0, 0.0]]\n"
        f"  plant_events: [{{t: {t}, param: L_m, scale: 1.2, ramp: {ramp}}}]\n"
    )
    r = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", "launch", "--scenario", str(scen)]
        + ["--sensored", "--record", str(tmp_path / "bag")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    want = f"imdrive launch: scenario.plant_events: the plant at sample {sample} "
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [r.stderr.strip()] and r.stderr.startswith(want), r.stderr
    assert "is refused: motor.L_m = " in r.stderr
    assert r.stdout == "" and list(tmp_path.iterdir()) == [scen]


def test_cli_simulate_decimates_the_telemetry_as_the_network_does(tmp_path, capsys):
    """`simulate --telemetry-every 10` records the five topics that feed nothing in the
    loop at k = 0, 10, 20, ... as `launch --telemetry-every 10` publishes them (the network
    = offline test compares those bags), the lock-step topics at every sample; 0 refused."""
    from imdrive_ros import topics as T

    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "run"
    args = ["simulate", "--scenario", str(scen), "--sensored", "--out", str(out)]
    assert cli_main([*args, "--telemetry-every", "10"]) == 0
    capsys.readouterr()
    topics = read_bag(out).topics
    n = topics[T.PHASE_CURRENTS].count
    for t in T.TELEMETRY:
        assert topics[t].count == (n + 9) // 10, t
        assert (
            np.diff(topics[t].t_ns)
            == 10 * (topics[T.PHASE_CURRENTS].t_ns[1] - topics[T.PHASE_CURRENTS].t_ns[0])
        ).all(), t
    assert cli_main([*args[:-1], str(tmp_path / "r0"), "--telemetry-every", "0"]) == 2
    assert capsys.readouterr().err == (
        "imdrive simulate: --telemetry-every = 0: must be an integer >= 1\n"
    )
    assert not (tmp_path / "r0").exists()
