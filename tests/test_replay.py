"""``imdrive replay``: a bag played through a live estimator node equals the offline core
estimate bit for bit; a bag from elsewhere (written with ``mcap`` + ros2 schemas, only
currents + one voltage topic + a minimal imdrive.params, another flux level) replays.

Each test runs in a ROS domain of its own (200..229, apart from test_nodes' and
test_recorder's), LOCALHOST discovery, logs under tmp_path, bounded wall time.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from imdrive_ros import topics as T  # noqa: E402
from imdrive_ros.analysis.replay import ReplayError, offline, plan, replay  # noqa: E402
from imdrive_ros.bag import read_bag  # noqa: E402
from imdrive_ros.cli import main  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import parse_scenario  # noqa: E402
from imdrive_ros.recording import write_sim_bag  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

RPM = 30.0 / math.pi
WALL = 60.0
SCENARIO = """scenario:
  name: replay_short
  description: "short sensorless run for the replay test"
  t_end: 0.25
  speed_reference: [[0.0, 0.0], [0.05, 0.0], [0.15, 300.0]]
  load_torque: [[0.0, 0.0], [0.2, 0.0], [0.2, 3.6]]
"""
FAST = {"controller.t_magnetise": 0.02, "controller.psi_ramp": 0.01, "estimator.gate_hold": 0.005}
FOREIGN = """scenario:
  name: foreign
  description: "another drive: magnetise, ramp to 300 rpm, load step"
  t_end: 0.7
  speed_reference: [[0.0, 0.0], [0.35, 0.0], [0.5, 300.0]]
  load_torque: [[0.0, 0.0], [0.6, 0.0], [0.6, 3.6]]
"""
_ids = itertools.count()


@pytest.fixture
def domain(tmp_path, monkeypatch):
    d = 200 + (os.getpid() + next(_ids)) % 30
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)
    return d


def _sim(extra=None):
    p = load_params({"estimator.type": "asmo", **FAST, **(extra or {})})
    sc = parse_scenario(SCENARIO, n_rated_rpm=1440.0, T_rated=7.2, source="replay")
    r = simulate(p, sc, sensored=False)
    assert r.error is None
    return r


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "short"
    write_sim_bag(_sim(), path)
    return path


def _replayed(out):
    return read_bag(out, topics=[T.EST_JOINT_STATE, T.EST_ROTOR_FLUX]).topics


def test_replay_equals_the_offline_estimate_bit_for_bit(sim_bag, tmp_path, domain):
    out = tmp_path / "out"
    before = {f.name: f.read_bytes() for f in sim_bag.iterdir()}
    stat = {f.name: f.stat().st_mtime_ns for f in sim_bag.iterdir()}
    res = replay(sim_bag, out, wall_limit=WALL)
    assert {f.name: f.read_bytes() for f in sim_bag.iterdir()} == before  # never changed
    assert {f.name: f.stat().st_mtime_ns for f in sim_bag.iterdir()} == stat
    p = plan(sim_bag)
    off = offline(p)
    got = _replayed(out)
    js = got[T.EST_JOINT_STATE]
    assert res["error"] is None and res["samples"] == p.inp.n == js.count
    assert np.array_equal(js.t_ns, p.inp.t_ns)  # original stamps
    assert np.array_equal(js.fields["velocity"], off.w_m)  # same bits, every sample
    fl = got[T.EST_ROTOR_FLUX]
    assert np.array_equal(np.hypot(fl.fields["x"], fl.fields["y"]), off.psi_abs)
    # ... and the simulator's own recorded estimate (the same ASMO in the drive loop)
    rec = read_bag(sim_bag, topics=[T.EST_JOINT_STATE]).topics[T.EST_JOINT_STATE]
    assert np.array_equal(js.fields["velocity"], rec.fields["velocity"])
    # OUTBAG is a bag of its own: inputs, truth, outputs and the parameters used
    data = read_bag(out)
    assert data.params_text and data.topics[T.PHASE_CURRENTS].count == p.inp.n
    assert data.topics[T.MOTOR_JOINT_STATE].count == p.inp.n
    print(
        f"replay: {res['samples']} samples in {res['wall_s']:.2f} s "
        f"({res['steps_per_s']:.0f} steps/s)"
    )


def test_replay_of_a_window_with_another_estimator_and_a_rate(sim_bag, tmp_path, domain):
    out = tmp_path / "win"
    res = main(
        [
            "replay",
            str(sim_bag),
            "--estimator",
            "mras",
            "--window",
            "0.1:0.18",
            "--rate",
            "20",
            "--out",
            str(out),
            "--timeout",
            str(WALL),
        ]
    )
    assert res == 0
    p = plan(sim_bag, "mras", window=(0.1, 0.18))
    assert p.k0 == 1000 and p.inp.n == 801
    js = _replayed(out)[T.EST_JOINT_STATE]
    assert np.array_equal(js.t_ns, p.inp.t_ns)
    assert np.array_equal(js.fields["velocity"], offline(p).w_m)
    from imdrive_ros.cli.options import lock_domain

    fd = lock_domain(domain, "test")  # the replay held its domain and let it go at its end
    assert fd is not None
    os.close(fd)


def test_replay_refuses_a_domain_held_by_another_run(sim_bag, tmp_path, domain, capfd):
    """The replay's default domain (ROS_DOMAIN_ID here) was taken unlocked: a replay could
    join a launch's network. Now it is held as launch holds its own; one held by another
    run is refused, naming the holder, before any node starts."""
    from imdrive_ros.cli.options import lock_domain

    fd = lock_domain(domain, "imdrive launch --scenario S1")
    assert fd is not None
    try:
        for extra in ([], ["--domain-id", str(domain)]):
            assert main(["replay", str(sim_bag), *extra, "--out", str(tmp_path / "o")]) == 2
            err = capfd.readouterr().err
            last = err.splitlines()[-1]  # after the warning for an id in 102..214, if given
            assert f"= {domain} is held by another run" in last, err
            assert "imdrive launch --scenario S1" in last and not (tmp_path / "o").exists()
    finally:
        os.close(fd)


def test_replay_refuses_an_existing_outbag_and_bad_options(sim_bag, tmp_path, capsys):
    (tmp_path / "exists").mkdir()
    assert main(["replay", str(sim_bag), "--out", str(tmp_path / "exists")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["replay", str(sim_bag), "--rate", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "real-time factor" in capsys.readouterr().err
    assert main(["replay", str(sim_bag), "--window", "0.5:0.5", "--out", str(tmp_path / "x")]) == 2
    with pytest.raises(ReplayError, match="holds 0 sample"):
        plan(sim_bag, window=(5.0, 6.0))
    assert not (tmp_path / "x").exists()


def test_accept_partial_replays_a_damaged_bag_flagged_in_the_output(
    sim_bag, tmp_path, domain, capfd
):
    """A count in metadata.yaml that disagrees with the .mcap: refused; with
    --accept-partial replayed (equal to the offline estimate), the problem printed, in the
    output bag's custom_data (imdrive.input_problems), and exit status 1."""
    import shutil

    import yaml

    bag = tmp_path / "damaged"
    shutil.copytree(sim_bag, bag)
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    for t in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == T.MOTOR_ROTOR_FLUX:
            t["message_count"] += 1
    meta.write_text(yaml.safe_dump(doc))
    assert main(["replay", str(bag), "--out", str(tmp_path / "no")]) == 2
    assert "--accept-partial" in capfd.readouterr().err and not (tmp_path / "no").exists()
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--accept-partial", "--out", str(out)]) == 1
    err = capfd.readouterr().err
    want = f"{T.MOTOR_ROTOR_FLUX}: 2501 messages in the .mcap files, metadata.yaml says 2502"
    assert f"FLAGGED: {bag / 'metadata.yaml'}: {want}" in err
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    text = info["custom_data"]["imdrive.input_problems"]
    assert text.startswith(f"FLAGGED: replayed from {bag}") and want in text
    assert "imdrive.input_problems" in (out / "imdrive.yaml").read_text()
    js = _replayed(out)[T.EST_JOINT_STATE]
    assert np.array_equal(js.fields["velocity"], offline(plan(bag, accept_partial=True)).w_m)


MINIMAL = """/**:
  ros__parameters:
    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2, J: 0.015, B: 0.002}
    drive: {T_s: 1.0e-4}
    inverter: {V_dc: 320.0}
"""


SEP = "=" * 80
VECTOR3_STAMPED_MSGDEF = f"""std_msgs/Header header
geometry_msgs/Vector3 vector
{SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
{SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""


def write_foreign_bag(path: Path, sim, k_offset: int) -> Path:
    """A bag as another tool would write it: mcap + mcap_ros2 (ros2msg schemas, CDR, zstd),
    a hand-written metadata.yaml with only imdrive.params, currents + applied voltage only,
    stamps starting at k_offset·T_s."""
    import yaml
    from mcap_ros2.writer import Writer

    path.mkdir()
    dt = 100_000
    s = sim.signals
    with open(path / "foreign_0.mcap", "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(T.VECTOR3_STAMPED, VECTOR3_STAMPED_MSGDEF)
        for k in range(sim.t_ns.size):
            t = (k + k_offset) * dt
            hdr = {
                "stamp": {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000},
                "frame_id": "abc",
            }
            w.write_message(
                T.PHASE_CURRENTS,
                schema,
                {"header": hdr, "vector": {"x": s["i_a"][k], "y": s["i_b"][k], "z": s["i_c"][k]}},
                log_time=t,
                publish_time=t,
            )
            w.write_message(
                T.PHASE_VOLTAGES,
                schema,
                {"header": hdr, "vector": {"x": s["v_a"][k], "y": s["v_b"][k], "z": s["v_c"][k]}},
                log_time=t,
                publish_time=t,
            )
        w.finish()
    n = int(sim.t_ns.size)
    meta = {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": ["foreign_0.mcap"],
            "duration": {"nanoseconds": (n - 1) * dt},
            "starting_time": {"nanoseconds_since_epoch": k_offset * dt},
            "message_count": 2 * n,
            "topics_with_message_count": [],
            "compression_format": "",
            "compression_mode": "",
            "files": [],
            "custom_data": {"imdrive.params": MINIMAL},
        }
    }
    (path / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return path


def test_a_bag_from_elsewhere_at_another_flux_level_replays(tmp_path, domain):
    # another drive: our controller, sensored, at psi_s = 0.45 Wb (not 0.55), its own
    # scenario; the bag carries none of that, only motor.*, drive.T_s, inverter.V_dc
    p = load_params({"controller.psi_s_nom": 0.45})
    sim = simulate(
        p, parse_scenario(FOREIGN, n_rated_rpm=1440.0, T_rated=7.2, source="f"), sensored=True
    )
    assert sim.error is None
    bag = write_foreign_bag(tmp_path / "foreign", sim, k_offset=50_000)
    out = tmp_path / "out"
    res = replay(bag, out, wall_limit=WALL)
    p = plan(bag)
    assert p.inp.voltage_topic == T.PHASE_VOLTAGES and p.k0 == 50_000
    assert any("used /inverter/phase_voltages" in n for n in res["notes"])
    js = _replayed(out)[T.EST_JOINT_STATE]
    assert js.count == sim.t_ns.size and js.t_ns[0] == 50_000 * 100_000
    w_off = offline(p).w_m
    assert np.array_equal(js.fields["velocity"], w_off)
    # the replayed ASMO (defaults, psi_s_nom 0.55 assumed) follows that drive's true speed
    err = (js.fields["velocity"] - sim.signals["w_m"]) * RPM
    assert np.all(np.isfinite(err))
    assert abs(float(err[-500:].mean())) < 3.0 and float(np.abs(err[-1000:]).max()) < 10.0


def test_replay_synthesises_missing_voltages_as_compare_holds_them(sim_bag, tmp_path, domain):
    """A bag whose voltage misses some stamps: the player sends the held value (counted),
    and the replayed estimate still equals the offline one."""
    from imdrive_ros.bag import BagWriter

    src = read_bag(sim_bag, topics=[T.PHASE_CURRENTS, T.VOLTAGE_COMMAND]).topics
    cur, vol = src[T.PHASE_CURRENTS], src[T.VOLTAGE_COMMAND]
    from imdrive_ros.wire import cdr_vector3_stamped

    bag = tmp_path / "vgap"
    with BagWriter(bag, MINIMAL) as w:
        for k, t in enumerate(cur.t_ns.tolist()):
            w.write(
                T.PHASE_CURRENTS,
                t,
                cdr_vector3_stamped(t, T.FRAME_ABC, *(cur.fields[a][k] for a in "xyz")),
            )
            if k % 97 != 5:
                w.write(
                    T.VOLTAGE_COMMAND,
                    t,
                    cdr_vector3_stamped(t, T.FRAME_ABC, *(vol.fields[a][k] for a in "xyz")),
                )
    res = replay(bag, tmp_path / "out", wall_limit=WALL)
    p = plan(bag)
    assert res["synthesised_voltages"] == p.synthesised == len(range(5, cur.count, 97))
    js = _replayed(tmp_path / "out")[T.EST_JOINT_STATE]
    assert np.array_equal(js.fields["velocity"], offline(p).w_m)


# ------------------------------------------------------------------ the shipped sample bags
# (their golden metrics: tests/test_compare.py)
BAGS = Path(__file__).resolve().parents[1] / "bags"


@pytest.mark.skipif(
    not (BAGS / "S4short" / "metadata.yaml").is_file(),
    reason="sample bags not made (scripts/make_sample_bags.py)",
)
def test_a_shipped_bag_replays_equal_to_the_network_recording(tmp_path, domain):
    """A window of S4short (from 0.9 s, the load on): the replayed estimate equals the
    offline one from the same window; the bag's inputs are those the network recorded."""
    bag = BAGS / "S4short"
    p = plan(bag, window=(0.9, 1.2))
    res = replay(bag, tmp_path / "out", window=(0.9, 1.2), wall_limit=WALL, prepared=p)
    js = _replayed(tmp_path / "out")[T.EST_JOINT_STATE]
    assert res["samples"] == p.inp.n == js.count == 3001 and p.k0 == 9000
    assert np.array_equal(js.fields["velocity"], offline(p).w_m)
    assert np.array_equal(js.t_ns, np.arange(9000, 12001) * 100_000)
