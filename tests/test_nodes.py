"""The rclpy node network: lock-step by stamp, bit for bit against the offline simulator
(in one process and one process per node), parameters refused at start, faults.

Every ROS test runs in a ROS domain no other process uses meanwhile (``ros_domain`` of
conftest.py), LOCALHOST discovery, ``ROS_LOG_DIR`` under tmp_path, short scenarios and hard
wall-time limits (executor loops bounded in time, ``subprocess`` timeouts).
"""

from __future__ import annotations

import ast
import dataclasses
import glob
import itertools
import math
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from imdrive_ros import topics as T  # noqa: E402
from imdrive_ros.bag import read_bag  # noqa: E402
from imdrive_ros.core.errors import ParameterError  # noqa: E402
from imdrive_ros.core.params import BLOCKS, load_node_params, load_params, run_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario  # noqa: E402
from imdrive_ros.nodes import run_protocol as rp  # noqa: E402
from imdrive_ros.nodes.base import DONE, FAILED, DriveNode  # noqa: E402
from imdrive_ros.nodes.container import NODE_CLASSES  # noqa: E402
from imdrive_ros.nodes.plant import PlantNode  # noqa: E402
from imdrive_ros.nodes.ports import MSG_CLASSES, lockstep_qos  # noqa: E402
from imdrive_ros.nodes.run_protocol import ReadyReporter  # noqa: E402
from imdrive_ros.nodes.runtime import make_executor, spin_nodes  # noqa: E402
from imdrive_ros.recording import write_sim_bag  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402
from imdrive_ros.wire import (  # noqa: E402
    cdr_vector3_stamped,
    uncdr_joint_state,
    uncdr_vector3_stamped,
    uncdr_wrench_stamped,
)

REPO = Path(__file__).resolve().parents[1]
NS = 1_000_000_000
DT = 100_000
SHORT = """scenario:
  name: net_short
  description: "short run of the node network tests: start-up, speed ramp, load step, R_r drift,
    L_m -10 % with L_s and L_r (each alone an invalid motor: applied together)"
  t_end: 0.05
  speed_reference: [[0.0, 0.0], [0.01, 0.0], [0.05, 300.0]]
  load_torque: [[0.0, 0.0], [0.03, 0.0], [0.03, 2.0]]
  plant_events:
    - {t: 0.02, param: R_r, scale: 1.2, ramp: 0.01}
    - {t: 0.04, param: L_s, scale: 0.91}
    - {t: 0.04, param: L_r, scale: 0.906}
    - {t: 0.04, param: L_m, scale: 0.9}
  sensor: {noise_std: 0.02, offset: [0.01, 0.0, -0.01], quantum: 0.0, seed: 3}
"""
# Short magnetisation so the 50 ms run has torque, speed, and gate (health) changes.
FAST = """/**:
  ros__parameters:
    controller: {t_magnetise: 0.01, psi_ramp: 0.005}
    estimator: {gate_hold: 0.005}
"""
N = 501
WAIT = "-p", "lockstep.nodes:=[plant,inverter,controller,estimator,collector]"


@pytest.fixture
def files(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT)
    (tmp_path / "fast.yaml").write_text(FAST)
    return tmp_path / "short.yaml", tmp_path / "fast.yaml"


def ros_args(files, *extra):
    scen, fast = files
    return ["--ros-args", "--params-file", str(fast), "-p", f"scenario:={scen}", *WAIT, *extra]


class Collector(rclpy.node.Node):
    """Test subscriber: the raw CDR of every contract topic, in arrival order."""

    def __init__(self, context):
        super().__init__("collector", context=context)
        self.msgs = {t: [] for t in T.TYPES}
        subs = {
            t: self.create_subscription(
                MSG_CLASSES[ty], t, self.msgs[t].append, lockstep_qos(), raw=True
            )
            for t, ty in T.TYPES.items()
        }
        self.ready = ReadyReporter(self, subs, {})
        self.t0 = time.monotonic()

    def poll(self, now):
        self.ready.poll()

    def drain(self, executor, n, wall=5.0, every=1):
        """Spin until every lock-step topic has n messages, a telemetry topic (``every``)
        those of samples 0, every, 2 every, ... (or ``wall`` s passed)."""
        t_end = time.monotonic() + wall
        want = {t: -(-n // every) if t in T.TELEMETRY else n for t in self.msgs}
        while time.monotonic() < t_end and any(
            len(m) < want[t] for t, m in self.msgs.items() if t != T.EST_HEALTH
        ):
            executor.spin_once(timeout_sec=0.01)
            self.poll(0)


class Network:
    """All drive nodes in one process (one executor) plus the collector, in a context."""

    def __init__(self, args, ros_domain, executor="events"):
        self.ctx = rclpy.Context()
        rclpy.init(args=["test", *args], context=self.ctx, domain_id=ros_domain)
        self.nodes = {cls.NAME: cls(context=self.ctx) for cls in NODE_CLASSES}
        self.col = Collector(self.ctx)
        self.ex = make_executor(executor, self.ctx)

    def run(self, wall=60.0):
        code = spin_nodes(list(self.nodes.values()), self.ex, wall_limit=wall, extra=[self.col])
        if code == 0:
            every = self.nodes["estimator"].every
            self.col.drain(self.ex, self.nodes["scenario"].run_samples, every=every)
        return code

    def close(self):
        self.ex.shutdown()
        for n in (*self.nodes.values(), self.col):
            n.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def network(ros_domain):
    made = []

    def make(args, executor="events"):
        made.append(Network(args, ros_domain, executor))
        return made[-1]

    yield make
    for n in made:
        n.close()


def offline_raw(tmp_path, params_files, scenario, sensored, n=N, per_node=False, every=1):
    """The offline run as the bag holds it (telemetry every ``every``-th sample):
    {topic: [CDR bytes per message]}; ``per_node``: each block with its node's parameters
    (as ``imdrive simulate``)."""
    from mcap.reader import make_reader

    blocks = load_node_params(BLOCKS, *params_files) if per_node else None
    p = run_params(blocks) if per_node else load_params(*params_files)
    sc = load_scenario(scenario, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    res = simulate(p, sc, sensored=sensored, blocks=blocks)
    assert res.error is None and res.n == n
    bag = tmp_path / f"offline_{len(list(tmp_path.glob('offline_*')))}"
    write_sim_bag(res, bag, telemetry_every=every)
    out: dict[str, list[bytes]] = {}
    for f in sorted(glob.glob(str(bag / "*.mcap"))):
        with open(f, "rb") as fh:
            for _, ch, m in make_reader(fh).iter_messages(log_time_order=True):
                out.setdefault(ch.topic, []).append(bytes(m.data))
    return res, out


def _same_cdr(net: bytes, off: bytes) -> bool:
    """Equal bytes; across processes DDS pads a payload to 4 bytes (the health message ends
    with a string), so up to 3 trailing zero bytes after the offline bytes are allowed."""
    return net == off or (
        net[: len(off)] == off
        and len(net) - len(off) < 4
        and not any(net[len(off) :])
        and len(net) % 4 == 0
    )


def assert_same_messages(got: dict, want: dict, n: int = N):
    for topic, msgs in want.items():
        net = [bytes(b) for b in got[topic]]
        diff = next((k for k, (a, b) in enumerate(zip(net, msgs)) if not _same_cdr(a, b)), None)
        assert len(net) == len(msgs) and diff is None, (
            f"{topic}: {len(net)} network messages, {len(msgs)} offline, first difference "
            f"at message {diff}"
        )
    clock = [
        sec * NS + nsec for sec, nsec in (struct.unpack_from("<iI", b, 4) for b in got[T.CLOCK])
    ]
    assert clock == [k * DT for k in range(n)]


# ------------------------------------------------------------------ bit for bit
@pytest.mark.parametrize(
    "mode,executor,extra",
    [
        ("sensorless", "events", ()),
        ("sensored", "single", ()),
        # zero-delay controller, applied voltage to the estimator, the controller's own flux
        (
            "sensored",
            "events",
            (
                "-p",
                "controller.delay:=0",
                "-p",
                "estimator.voltage_source:=applied",
                "-p",
                "controller.flux_source:=internal",
            ),
        ),
    ],
)
def test_one_process_network_reproduces_the_offline_bag_bit_for_bit(
    network, files, tmp_path, mode, executor, extra
):
    net = network(ros_args(files, "-p", f"mode:={mode}", *extra), executor)
    t0 = time.monotonic()
    assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
    wall = time.monotonic() - t0
    overrides = {a.split(":=")[0]: a.split(":=")[1] for a in extra if ":=" in a}
    overrides = {k: int(v) if v.isdigit() else v for k, v in overrides.items()}
    _, want = offline_raw(tmp_path, [files[1], overrides], files[0], mode == "sensored")
    assert_same_messages(net.col.msgs, want)
    assert len(want[T.EST_HEALTH]) >= 2  # the gate opened during the run
    s = net.nodes["scenario"]
    print(
        f"\n{mode}/{executor}: {N} samples, {N / (s.t_end - s.t_go):.0f} steps/s "
        f"(wall {wall:.2f} s with start-up)"
    )
    assert all(p.rejected == 0 and p.dropped == 0 for x in net.nodes.values() for p in x.ports)


def test_a_node_section_gives_the_network_and_simulate_the_same_run(network, files, tmp_path):
    """A ``/controller:`` section (motor.R_s = 3.0: the controller's model only): the
    one-process network equals the offline run built per block, bit for bit (issue 19
    item 5: simulate gave it to every block)."""
    ctl = tmp_path / "ctl.yaml"
    ctl.write_text("/controller:\n  ros__parameters:\n    motor.R_s: 3.0\n")
    net = network(ros_args(files, "--params-file", str(ctl)))
    assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
    assert net.nodes["controller"].params.motor.R_s == 3.0
    assert net.nodes["plant"].params.motor.R_s != 3.0
    _, want = offline_raw(tmp_path, [files[1], ctl], files[0], False, per_node=True)
    assert_same_messages(net.col.msgs, want)
    _, merged = offline_raw(tmp_path, [files[1], ctl], files[0], False)  # the old merge
    assert merged[T.PHASE_VOLTAGES] != want[T.PHASE_VOLTAGES]


def test_decimated_telemetry_on_the_network_equals_the_offline_bag_at_every_10(
    network, files, tmp_path
):
    """telemetry.every = 10: the five topics that feed nothing in the loop at samples
    0, 10, 20, ... on the network and in the offline bag alike, bit for bit; the loop's
    topics every sample and unchanged; the bag check scores the decimated true flux at its
    own stamps only."""
    from imdrive_ros.analysis.inputs import load_inputs

    net = network(ros_args(files, "-p", "mode:=sensorless", "-p", "telemetry.every:=10"))
    assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
    res, want = offline_raw(tmp_path, [files[1]], files[0], False, every=10)
    assert_same_messages(net.col.msgs, want)
    for t in T.TELEMETRY:
        stamps = [uncdr_vector3_stamped(b)[0] for b in want[t]]
        assert stamps == [k * DT for k in range(0, N, 10)], t
    _, full = offline_raw(tmp_path, [files[1]], files[0], False)
    assert all(want[t] == full[t] for t in full if t not in T.TELEMETRY)
    bag = sorted(tmp_path.glob("offline_*"))[0]
    inp = load_inputs(bag)
    psi = np.hypot(res["psi_r_a"], res["psi_r_b"])
    k = np.arange(N)
    assert np.array_equal(inp.psi_abs[k % 10 == 0], psi[k % 10 == 0])
    assert np.isnan(inp.psi_abs[k % 10 != 0]).all()
    assert any("telemetry.every = 10" in note for note in inp.notes), inp.notes


@pytest.mark.parametrize("scenario", ["S1", "S3"])
@pytest.mark.parametrize("mode", ["sensorless", "sensored"])
def test_full_s1_and_s3_on_the_network_equal_the_offline_runs(network, tmp_path, scenario, mode):
    """The shipped scenarios with the default parameters, all 30001 samples (one process)."""
    net = network(["--ros-args", "-p", f"scenario:={scenario}", *WAIT, "-p", f"mode:={mode}"])
    assert net.run(wall=240) == 0, {n: x.error for n, x in net.nodes.items()}
    res, want = offline_raw(tmp_path, [], scenario, mode == "sensored", n=30001)
    assert_same_messages(net.col.msgs, want, n=30001)
    e = (res["w_m_hat"] - res["w_m"]) * 30.0 / math.pi
    assert abs(e[-5000:].mean()) < 7.0  # and the run itself is a good one (G1 bound)


def _node_cmd(name, args, executor="events"):
    return [sys.executable, "-m", f"imdrive_ros.nodes.{name}", "--executor", executor, *args]


def _start(names, args, tmp_path):
    procs = {}
    for name in names:
        err = open(tmp_path / f"{name}.err", "w")
        procs[name] = subprocess.Popen(
            _node_cmd(name, args), stdout=subprocess.DEVNULL, stderr=err, start_new_session=True
        )
    return procs


def _kill(procs):
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)


NODES = ("scenario", "plant", "inverter", "controller", "estimator")


def test_one_process_per_node_reproduces_the_offline_bag_bit_for_bit(ros_domain, files, tmp_path):
    procs = _start(NODES, ros_args(files, "-p", "mode:=sensorless"), tmp_path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    col = Collector(ctx)
    ex = make_executor("events", ctx)
    ex.add_node(col)
    try:
        t_end = time.monotonic() + 90
        while time.monotonic() < t_end and any(p.poll() is None for p in procs.values()):
            ex.spin_once(timeout_sec=0.01)
            col.poll(0)
        col.drain(ex, N)
        codes = {n: p.poll() for n, p in procs.items()}
    finally:
        _kill(procs)
        ex.shutdown()
        col.destroy_node()
        rclpy.try_shutdown(context=ctx)
    errs = {n: (tmp_path / f"{n}.err").read_text() for n in NODES}
    assert codes == dict.fromkeys(NODES, 0), errs
    _, want = offline_raw(tmp_path, [files[1]], files[0], False)
    assert_same_messages(col.msgs, want)
    print("\n" + next(line for line in errs["scenario"].splitlines() if "ended" in line))


def test_launch_records_a_bag_equal_to_the_offline_bag(ros_domain, files, tmp_path):
    pytest.importorskip("imdrive_ros.nodes.recorder")
    bag = tmp_path / "net_bag"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "imdrive_ros.cli",
            "launch",
            "--scenario",
            str(files[0]),
            "--params",
            str(files[1]),
            "--sensored",
            "--single-process",
            "--record",
            str(bag),
            "--domain-id",
            str(ros_domain),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-4000:]
    assert "all nodes exited cleanly" in out.stderr
    res, _ = offline_raw(tmp_path, [files[1]], files[0], True)
    off = tmp_path / "off_bag"
    write_sim_bag(res, off)
    a, b = read_bag(bag), read_bag(off)
    assert a.params_text == b.params_text and a.scenario_text == b.scenario_text
    for topic, want in b.topics.items():
        got = a.topics[topic]
        assert np.array_equal(got.t_ns, want.t_ns) and np.array_equal(got.log_ns, want.log_ns)
        for f, v in want.fields.items():  # same bits (NaN of empty JointState arrays too)
            assert np.array_equal(got.fields[f].view(np.int64), v.view(np.int64)), (topic, f)


# -------------------------------------------------------------- lock-step matching
class _Pair(DriveNode):
    """Two inputs, one of them stamped a sample ahead (like the inverter's command)."""

    NAME = "pair"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.a = self.input("/test/a", "xyz", 100.0)
        self.b = self.input("/test/b", "xyz", 100.0, offset=1)
        self.steps = []

    def step(self, k, a, b):
        self.steps.append((k, a[0], b[0]))


@pytest.fixture
def ctx(ros_domain):
    c = rclpy.Context()
    rclpy.init(args=["test"], context=c, domain_id=ros_domain)
    yield c
    rclpy.try_shutdown(context=c)


def test_samples_are_matched_by_stamp_never_by_arrival_order(ctx):
    node = _Pair(context=ctx)
    try:
        msg = lambda k, x: cdr_vector3_stamped(k * node.dt, "abc", x, 0.0, 0.0)  # noqa: E731
        node.begin(4)
        # b of sample k is stamped t_{k+1}; deliver out of order, across topics and samples
        for port, k, x in [
            ("b", 2, 20.0),
            ("a", 1, 1.0),
            ("b", 3, 30.0),
            ("a", 2, 2.0),
            ("a", 0, 0.5),
            ("b", 1, 10.0),
        ]:
            node._on_msg(node.a if port == "a" else node.b, msg(k, x))
        assert node.steps == [(0, 0.5, 10.0), (1, 1.0, 20.0), (2, 2.0, 30.0)]
        # (a second message for sample 1 would abort the run: tests/test_mixing.py)
        node._on_msg(node.a, cdr_vector3_stamped(3 * node.dt + 1, "abc", 3.0, 0, 0))
        assert node.a.dropped == 1  # off the T_s grid
        node._on_msg(node.a, msg(3, math.nan))  # rejected: held, counted
        node._on_msg(node.b, msg(4, 40.0))
        assert node.steps[-1] == (3, 2.0, 40.0) and node.a.rejected == 1
        assert node.state is DONE
    finally:
        node.destroy_node()


def test_a_stalled_sample_stops_the_node_naming_the_missing_topic_and_sample(ctx):
    node = _Pair(
        context=ctx, parameter_overrides=[rclpy.parameter.Parameter("lockstep.timeout", value=0.2)]
    )
    try:
        node.begin(10)
        node._on_msg(node.a, cdr_vector3_stamped(0, "abc", 1.0, 0.0, 0.0))
        t0 = time.monotonic()
        while node.state is not FAILED and time.monotonic() - t0 < 5:
            node.poll(time.monotonic())
            time.sleep(0.01)
        assert node.state is FAILED and 0.15 < time.monotonic() - t0 < 1.0
        assert "/test/b of sample 0" in node.error and "/test/a" not in node.error
    finally:
        node.destroy_node()


def test_a_node_started_alone_says_what_it_waits_for(ros_domain, files, tmp_path):
    """``python -m imdrive_ros.nodes.estimator`` alone: one line soon after the start
    saying it waits for the run owner's /drive/run and the ready handshake (it waited in
    silence until lockstep.start_timeout)."""
    proc = subprocess.Popen(
        _node_cmd("estimator", ros_args(files)), stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )
    try:
        time.sleep(4.0)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    lines = [ln for ln in err.splitlines() if "waiting for the start of the run" in ln]
    assert len(lines) == 1, err
    assert "/drive/run" in lines[0] and "/drive/ready" in lines[0] and "scenario" in lines[0]
    assert "lockstep.start_timeout = 60.0 s" in lines[0]


# ----------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "text,words",
    [
        ("motor: {R_s: -1.0}", ["motor.R_s", "-1.0", "> 0"]),
        ("motor: {n_p: 100}", ["motor.n_p", "100", "<= 64"]),
        ("drive: {T_s: 0.5}", ["drive.T_s", "0.5", "<= 0.01"]),
        ("inverter: {trip_ratio: 1.0}", ["inverter.trip_ratio", "1.0", "> 1"]),
        ("estimator: {type: foo}", ["estimator.type", "foo", "asmo"]),
        ("inverter: {V_dc: 320}", ["inverter.V_dc", "320", "write floats with a dot"]),
        ("motor: {L_m: 0.2}", ["motor.L_m", "0.2", "< motor.L_s"]),
        ("lockstep: {timeout: 0.0}", ["lockstep.timeout", "0.0", "> 0"]),
    ],
)
def test_out_of_range_parameter_is_refused_at_start_with_name_value_and_range(
    ros_domain, files, tmp_path, text, words
):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    " + text + "\n")
    c = rclpy.Context()
    rclpy.init(
        args=["test", "--ros-args", "--params-file", str(bad), "-p", f"scenario:={files[0]}"],
        context=c,
        domain_id=ros_domain,
    )
    try:
        with pytest.raises(ParameterError) as exc:
            PlantNode(context=c)
        for w in words:
            assert w in str(exc.value), str(exc.value)
    finally:
        rclpy.try_shutdown(context=c)


def test_a_node_process_refuses_a_bad_params_file_with_exit_code_2(ros_domain, files, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    motor: {R_s: -1.0}\n")
    out = subprocess.run(
        _node_cmd("controller", ["--ros-args", "--params-file", str(bad)]),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert "motor.R_s = -1.0: " in out.stderr and "> 0" in out.stderr, out.stderr


@pytest.mark.parametrize("extra", [[], ["motor_2p2kw.yaml"]])
def test_node_parameters_equal_the_offline_loader(ros_domain, extra):
    files = [str(REPO / "config" / f) for f in ["seed_motor.yaml", *extra]]
    c = rclpy.Context()
    rclpy.init(
        args=["test", "--ros-args", *sum((["--params-file", f] for f in files), [])],
        context=c,
        domain_id=ros_domain,
    )
    try:
        node = NODE_CLASSES[3](context=c)  # the controller: no scenario needed
        assert node.params == load_params(*files[1:])
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


def test_parameters_carry_descriptors_and_runtime_changes_are_validated(ctx, files):
    node = PlantNode(
        context=ctx,
        parameter_overrides=[rclpy.parameter.Parameter("scenario", value=str(files[0]))],
    )
    try:
        d = node.describe_parameter("motor.R_s")
        assert "stator resistance" in d.description and "> 0" in d.additional_constraints
        assert d.floating_point_range[0].from_value == 5e-324
        assert node.describe_parameter("motor.n_p").integer_range[0].to_value == 64
        assert node.get_parameter("motor.R_s").value == 1.54  # seed_motor.yaml default
        node.poll(time.monotonic())
        bad = node.set_parameters([rclpy.parameter.Parameter("motor.R_s", value=-1.0)])[0]
        assert not bad.successful and "motor.R_s" in bad.reason
        ok = node.set_parameters([rclpy.parameter.Parameter("estimator.K1", value=9000.0)])[0]
        assert not ok.successful and "not applied" in ok.reason
    finally:
        node.destroy_node()


# --------------------------------------------------------------------------- faults
def _corrupt_plant_currents(network, samples, value):
    plant = network.nodes["plant"]
    output, calls = plant.block.output, itertools.count()

    def bad_output():
        out = output()
        if next(calls) in samples:
            return dataclasses.replace(out, i_meas_abc=(value, 0.0, -value))
        return out

    plant.block.output = bad_output


@pytest.mark.parametrize("value", [math.nan, math.inf, 1e9])
def test_invalid_values_are_rejected_counted_held_and_never_propagated(network, files, value):
    net = network(ros_args(files, "-p", "mode:=sensorless"))
    _corrupt_plant_currents(net, {120}, value)
    assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
    for name in ("inverter", "controller", "estimator", "scenario"):
        assert net.nodes[name].rejected[T.PHASE_CURRENTS] == 1, name
    sent = uncdr_vector3_stamped(net.col.msgs[T.PHASE_CURRENTS][120])
    assert not abs(sent[1]) <= 1e6  # the plant did send the bad value
    for topic, msgs in net.col.msgs.items():
        if topic in (T.PHASE_CURRENTS, T.CLOCK, T.EST_HEALTH):
            continue
        for raw in msgs:
            vals = (
                uncdr_joint_state(raw)
                if T.TYPES[topic] == T.JOINT_STATE
                else uncdr_wrench_stamped(raw)
                if T.TYPES[topic] == T.WRENCH_STAMPED
                else uncdr_vector3_stamped(raw)
            )[1:]
            assert all(
                math.isfinite(v) or (math.isnan(v) and topic == T.SPEED_REFERENCE) for v in vals
            ), topic


def test_controller_goes_to_zero_voltage_while_measurements_stay_invalid(network, files):
    net = network(ros_args(files, "-p", "mode:=sensorless", "-p", "lockstep.max_invalid:=5"))
    _corrupt_plant_currents(net, set(range(50, 70)), math.nan)
    assert net.run() == 0, {n: x.error for n, x in net.nodes.items()}
    cmd = [uncdr_vector3_stamped(b)[1:] for b in net.col.msgs[T.VOLTAGE_COMMAND]]
    # held values for samples 50..53, zero commands from sample 54 (stamped t_55) to 69
    assert all(v == (0.0, 0.0, 0.0) for v in cmd[55:71])
    assert cmd[54] != (0.0, 0.0, 0.0) and cmd[71] != (0.0, 0.0, 0.0)
    assert net.nodes["controller"].rejected[T.PHASE_CURRENTS] == 20


def test_a_node_that_stops_publishing_stops_the_others_within_the_timeout(network, files):
    net = network(ros_args(files, "-p", "mode:=sensorless", "-p", "lockstep.timeout:=0.5"))
    scen = net.nodes["scenario"]
    publish = scen.publish
    scen.publish = lambda k: publish(k) if k <= 100 else None  # silent from sample 101
    t0 = time.monotonic()
    assert net.run(wall=30) == 1
    assert time.monotonic() - t0 < 10
    err = {n: x.error for n, x in net.nodes.items()}
    assert all(x.state is FAILED for x in net.nodes.values()), err
    assert re.search(r"waiting for [^\n]*/drive/load_torque[^\n]* of sample 101", err["plant"]), err
    assert re.search(
        r"waiting for [^\n]*/drive/speed_reference[^\n]* of sample 101", err["controller"]
    ), err


def test_a_stopped_node_process_is_noticed_and_named_by_the_others(ros_domain, files, tmp_path):
    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 5.0"))
    args = ros_args(
        (long, files[1]),
        "-p",
        "mode:=sensored",
        "-p",
        "lockstep.timeout:=1.0",
        "-p",
        "lockstep.nodes:=[plant,inverter,controller,estimator]",
    )
    procs = _start(NODES, args, tmp_path)
    try:
        err = tmp_path / "scenario.err"
        t_end = time.monotonic() + 60
        while "run net_short" not in err.read_text() and time.monotonic() < t_end:
            time.sleep(0.05)
        time.sleep(0.3)
        os.kill(procs["scenario"].pid, signal.SIGSTOP)  # alive, but publishes nothing
        t_stop = time.monotonic()
        for name in ("plant", "controller"):
            assert procs[name].wait(timeout=30) == 1, name
        assert time.monotonic() - t_stop < 1.0 + 3.0
    finally:
        _kill(procs)
    # the error names the silent node's topic among what the node was waiting for (under
    # load other inputs of that sample may still be missing too, e.g. the plant's current)
    assert re.search(
        r"waiting for [^\n]*/drive/load_torque[^\n]* of sample",
        (tmp_path / "plant.err").read_text(),
    )
    assert re.search(
        r"waiting for [^\n]*/drive/speed_reference[^\n]* of sample",
        (tmp_path / "controller.err").read_text(),
    )


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(x) for x in fh.read().split()]
    except FileNotFoundError:
        return []


def test_launcher_reports_the_node_that_died_and_leaves_no_orphans(ros_domain, files, tmp_path):
    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 5.0"))
    cmd = [
        sys.executable,
        "-m",
        "imdrive_ros.cli",
        "launch",
        "--scenario",
        str(long),
        "--params",
        str(files[1]),
        "--timeout",
        "1.0",
        "--domain-id",
        str(ros_domain),
    ]
    err = tmp_path / "launch.err"
    with open(err, "w") as fh:
        launcher = subprocess.Popen(cmd, stderr=fh, stdout=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 60
        while "run net_short:" not in err.read_text() and time.monotonic() < t_end:
            time.sleep(0.05)
        kids = _children(launcher.pid)
        assert len(kids) == 5
        victim = next(
            k
            for k in kids
            if "nodes.estimator" in Path(f"/proc/{k}/cmdline").read_text().replace("\0", " ")
        )
        os.kill(victim, signal.SIGKILL)
        assert launcher.wait(timeout=30) == 1
    finally:
        if launcher.poll() is None:
            launcher.kill()
    text = err.read_text()
    assert "node estimator was killed by SIGKILL" in text, text
    # the controller names what it misses: the dead estimator's topics (joint_state or
    # rotor_flux, whichever of the sample it checks first)
    assert re.search(r"controller: waiting for [^\n]*/estimator/(joint_state|rotor_flux)", text), (
        text
    )
    assert all(not Path(f"/proc/{k}").exists() for k in kids)


def test_interrupted_launch_stops_every_node(ros_domain, files, tmp_path):
    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 5.0"))
    cmd = [
        sys.executable,
        "-m",
        "imdrive_ros.cli",
        "launch",
        "--scenario",
        str(long),
        "--params",
        str(files[1]),
        "--single-process",
        "--domain-id",
        str(ros_domain),
    ]
    err = tmp_path / "launch.err"
    with open(err, "w") as fh:
        launcher = subprocess.Popen(cmd, stderr=fh, stdout=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 60
        while "run net_short:" not in err.read_text() and time.monotonic() < t_end:
            time.sleep(0.05)
        kids = _children(launcher.pid)
        launcher.send_signal(signal.SIGINT)
        assert launcher.wait(timeout=30) == 130
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert "interrupted" in err.read_text()
    assert kids and all(not Path(f"/proc/{k}").exists() for k in kids)


# ---------------------------------------------------------------- the run protocol
def _over_the_wire(msg):
    from rclpy.serialization import deserialize_message, serialize_message

    return deserialize_message(serialize_message(msg), type(msg))


@pytest.mark.parametrize(
    "state,reason,level",
    [("running", "", "OK"), ("ended", "", "OK"), ("aborted", "inverter: trip", "ERROR")],
)
def test_run_messages_carry_the_byte_levels_and_read_back_as_sent(state, reason, level):
    """docs/design.md §7.2: levels are the message's byte constants (an int in the byte field
    came out of serialization as an arbitrary byte)."""
    from diagnostic_msgs.msg import DiagnosticStatus

    msg = _over_the_wire(rp.run_message(state, N, DT, "net_short", reason, by="inverter"))
    assert msg.status[0].level == getattr(DiagnosticStatus, level)
    assert rp.parse_run(msg) == rp.Run(state, N, DT, "net_short", reason, "inverter")
    assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == (N - 1) * DT


@pytest.mark.parametrize(
    "report",
    [
        rp.Report(True, "", {T.PHASE_CURRENTS: 1}, {T.VOLTAGE_COMMAND: 2}),
        rp.Report(False, f"no publisher on {T.PHASE_CURRENTS}", {T.PHASE_CURRENTS: 0}, {}),
    ],
)
def test_ready_reports_read_back_as_sent(report):
    from diagnostic_msgs.msg import DiagnosticStatus

    (st,) = _over_the_wire(rp.report_message("plant", report)).status
    assert st.level == (DiagnosticStatus.OK if report.ready else DiagnosticStatus.WARN)
    assert st.name == "plant" and rp.parse_report(st) == report


# ----------------------------------------------------------------- decoding inputs
def test_the_vector3_port_decoders_read_what_the_wire_reads():
    """The ports' one-unpack Vector3Stamped reader = wire.uncdr_vector3_stamped, for any
    frame id (alignment), and refuses what the wire refuses."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    from imdrive_ros.nodes.ports import KINDS

    for frame in ("", "a", "abc", "alpha_beta", "a_longer_frame_id"):
        m = Vector3Stamped()
        m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = frame, 7, 123_400
        m.vector.x, m.vector.y, m.vector.z = 1.5, -2.25, math.nan
        b = serialize_message(m)
        t, x, y, z = uncdr_vector3_stamped(b)
        (t1, v1), (t2, v2) = KINDS["xyz"].decode(b), KINDS["xy"].decode(b)
        assert t1 == t2 == t == 7 * NS + 123_400 and v1[:2] == v2 == (x, y) == (1.5, -2.25)
        assert math.isnan(v1[2]) and math.isnan(z)
    for bad in (b"\x00\x00" + b[2:], b[:10]):  # big-endian, truncated
        with pytest.raises(Exception) as want:
            uncdr_vector3_stamped(bad)
        with pytest.raises(type(want.value)):
            KINDS["xyz"].decode(bad)


def test_the_joint_velocity_fast_path_reads_what_the_full_parse_reads():
    """Our two JointState layouts are read at fixed offsets; every other layout (other
    names, frame ids, several joints, empty arrays) falls back to the full parse."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from imdrive_ros.wire import cdr_joint_state, cdr_joint_velocity, uncdr_joint_velocity

    def foreign(frame, names, vel, pos=None):
        m = JointState(name=names, velocity=vel, position=pos or [], effort=[])
        m.header.frame_id = frame
        m.header.stamp.sec, m.header.stamp.nanosec = 3, 400_000
        return serialize_message(m)

    msgs = [
        cdr_joint_state(7 * DT, "rotor", 0.5, -12.25, 3.0),
        cdr_joint_velocity(DT, "rotor", 9.5),
    ]
    msgs += [
        foreign("", ["rotor"], [1.5], [0.5]),
        foreign("", ["rotoR"], [2.5]),  # the size of the velocity-only layout, other name
        foreign("x", ["roto"], [3.5], [0.1]),
        foreign("base", ["a", "b"], [4.5, 5.5]),
        foreign("", ["rotor"], []),
    ]
    for b in msgs:
        t, v = uncdr_joint_velocity(b)
        t_full, _, v_full, _ = uncdr_joint_state(b)
        assert t == t_full and (v == v_full or math.isnan(v) and math.isnan(v_full)), b.hex()
    assert uncdr_joint_velocity(msgs[0]) == (7 * DT, -12.25)
    assert uncdr_joint_velocity(msgs[-2])[1] == 4.5 and math.isnan(
        uncdr_joint_velocity(msgs[-1])[1]
    )


# ------------------------------------------------------------------- import rules
FORBIDDEN = ("sim", "recording", "compare", "report", "replay", "experiments", "cli", "summary")


def _import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (top level and inside functions)."""
    pkg = REPO / "imdrive_ros"
    mods = {}
    for f in pkg.rglob("*.py"):
        parts = f.relative_to(REPO).with_suffix("").parts
        mods[".".join(parts[:-1] if f.name == "__init__.py" else parts)] = f
    graph = {}
    for m, f in mods.items():
        here = m.split(".") if f.name == "__init__.py" else m.split(".")[:-1]
        out = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m and not m.startswith(t + "."):  # not its own package
                    out.add(t)
        graph[m] = out
    return graph


def test_nodes_reach_neither_the_simulator_nor_the_analysis_nor_the_cli_and_have_no_cycle():
    graph = _import_graph()
    nodes = [m for m in graph if m.startswith("imdrive_ros.nodes.")]
    assert len(nodes) >= 10
    for m in nodes:
        seen, todo = set(), [m]
        while todo:
            for t in graph[todo.pop()] - seen:
                seen.add(t)
                todo.append(t)
        bad = sorted(t for t in seen if t.split(".")[1] in FORBIDDEN)
        assert not bad, f"{m} reaches {bad}"
        assert m not in seen, f"{m} is on an import cycle"


# -------------------------------------------------------- estimator gains, no ASMO
def test_an_estimator_without_run_time_gains_refuses_a_change_while_running(ctx):
    from imdrive_ros.nodes.estimator import EstimatorNode

    node = EstimatorNode(
        context=ctx,
        parameter_overrides=[rclpy.parameter.Parameter("estimator.type", value="mras")],
    )
    try:
        node.poll(time.monotonic())  # started: parameters are fixed
        (r,) = node.set_parameters([rclpy.parameter.Parameter("estimator.K1", value=9000.0)])
        assert not r.successful and "estimator.type = 'mras'" in r.reason, r.reason
        assert "while running" in r.reason and not node.tunable
    finally:
        node.destroy_node()


# ------------------------------------------------------------------ over-current trip
HARD_STEP = SHORT.replace(
    "speed_reference: [[0.0, 0.0], [0.01, 0.0], [0.05, 300.0]]",
    "speed_reference: [[0.0, 0.0], [0.015, 0.0], [0.015, 1440.0]]",
)


def test_an_inverter_trip_ends_the_launched_run_with_the_fault(ros_domain, files, tmp_path):
    """trip_ratio just above 1 and a hard speed step: the inverter trips at the sample the
    offline simulator trips, aborts the run for every node, launch names the fault."""
    step = tmp_path / "step.yaml"
    step.write_text(HARD_STEP)
    trip = tmp_path / "trip.yaml"
    trip.write_text("/**:\n  ros__parameters:\n    inverter: {trip_ratio: 1.02}\n")
    p = load_params(files[1], trip)
    res = simulate(
        p, load_scenario(step, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated), sensored=False
    )
    assert res.error and "over-current trip" in res.error
    t0 = time.monotonic()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "imdrive_ros.cli",
            "launch",
            "--scenario",
            str(step),
            "--params",
            str(files[1]),
            "--params",
            str(trip),
            "--single-process",
            "--timeout",
            "5.0",
            "--domain-id",
            str(ros_domain),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    wall = time.monotonic() - t0
    assert out.returncode == 1, out.stderr[-4000:]
    err = out.stderr
    assert f"inverter: {res.error}" in err, (res.error, err[-4000:])
    assert "failed: drive fault in node drive_container" in err, err[-4000:]
    for node in ("plant", "controller", "estimator", "scenario"):
        assert f"{node}: run aborted by node inverter (inverter: sample" in err, (node, err[-3000:])
    print(f"\nlaunch with a trip: {wall:.2f} s wall")
    assert wall < 5.0 + 10.0  # stopped by the abort, not by the input timeout


# --------------------------------------------------------- estimator gains while running
class _Tuner(rclpy.node.Node):
    """Sets estimator parameters through the parameter services once sample ``at`` is done;
    the scenario's sample ``at + 50`` waits for the answers (so they come while running)."""

    def __init__(self, context, scenario, estimator, at, requests):
        from rclpy.parameter_client import AsyncParameterClient

        super().__init__("tuner", context=context)
        self.client = AsyncParameterClient(self, "estimator")
        self.estimator, self.at, self.requests = estimator, at, requests
        self.futures = []
        self.held = None
        publish = scenario.publish

        def gated(k):
            if k == at + 50 and not self.answered():
                self.held = lambda: publish(k)
            else:
                publish(k)

        scenario.publish = gated

    def answered(self):
        return bool(self.futures) and all(f.done() for f in self.futures)

    def poll(self, now):
        if not self.futures and self.estimator.k > self.at and self.client.services_are_ready():
            self.futures = [
                self.client.set_parameters([rclpy.parameter.Parameter(n, value=v) for n, v in req])
                for req in self.requests
            ]
        if self.held is not None and self.answered():
            self.held, held = None, self.held
            held()


def test_estimator_gains_change_while_running_at_a_sample_boundary(network, files, tmp_path):
    from imdrive_ros.core.inverter import CurrentSensor
    from imdrive_ros.core.lockstep import Drive, EstimatorBlock

    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 0.1"))
    net = network(ros_args((long, files[1]), "-p", "mode:=sensorless"))
    est = net.nodes["estimator"]
    requests = [
        [("estimator.K1", 25000.0)],  # K1/Phi*T_s = 1.25: gain condition 2
        [("estimator.tau_noise", 5.0e-5)],  # < drive.T_s: the cross rule
        [("estimator.K1", -1.0)],  # the SPECS range
        [("estimator.type", "mras")],  # structure: not at run time
        [("estimator.K1", 6000.0), ("estimator.ripple_rpm", 0.8)],
    ]
    tuner = _Tuner(net.ctx, net.nodes["scenario"], est, 150, requests)
    try:
        code = spin_nodes(list(net.nodes.values()), net.ex, wall_limit=60, extra=[net.col, tuner])
        assert code == 0, {n: x.error for n, x in net.nodes.items()}
        t_end = time.monotonic() + 5
        while not all(f.done() for f in tuner.futures) and time.monotonic() < t_end:
            net.ex.spin_once(timeout_sec=0.01)
        assert tuner.futures and all(f.done() for f in tuner.futures)
        res = [[(r.successful, r.reason) for r in f.result().results] for f in tuner.futures]
    finally:
        tuner.destroy_node()
    (c2,), (sched,), (rng,), (typ,), ok = res
    assert not c2[0] and "gain condition 2" in c2[1] and "estimator.K1 = 25000.0" in c2[1], c2
    assert not sched[0] and "estimator.tau_noise = 5e-05: must be >= drive.T_s" in sched[1]
    assert not rng[0] and "estimator.K1" in rng[1], rng
    assert not typ[0] and "not applied" in typ[1], typ
    assert ok == [(True, ""), (True, "")], ok
    assert est.get_parameter("estimator.K1").value == 6000.0
    # applied once, at one sample boundary, after the request
    ((k, changes),) = est.gain_changes
    assert changes == {"estimator.K1": 6000.0, "estimator.ripple_rpm": 0.8} and 150 < k <= 201
    assert est.params.asmo.K1 == 6000.0
    # offline: the same run with the gains changed before the correction of sample k
    p = load_params(files[1])
    sc = load_scenario(long, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
    new = load_params(files[1], changes)

    class Switch(EstimatorBlock):
        calls = 0

        def correct(self, i, w):
            if self.calls == k:
                self.set_params(new)
            self.calls += 1
            return super().correct(i, w)

    drive = Drive(p, False, CurrentSensor.from_spec(sc.sensor))
    drive.estimator = Switch(p)
    want = simulate(p, sc, sensored=False, drive=drive)["w_m_hat"]
    plain = simulate(p, sc, sensored=False)["w_m_hat"]
    net.col.drain(net.ex, len(want))
    got = [uncdr_joint_state(b)[2] for b in net.col.msgs[T.EST_JOINT_STATE]]
    assert len(got) == len(want) and all(a == b for a, b in zip(got, want))  # bit for bit
    # the same up to k, the new gains from k on (with the states kept: bit for bit above)
    assert (plain[:k] == want[:k]).all() and (plain[k:] != want[k:]).any()


# --------------------------------------------------------------------- /diagnostics
class DiagCollector(rclpy.node.Node):
    """Every /diagnostics array with the wall (monotonic) time it came."""

    def __init__(self, context):
        from diagnostic_msgs.msg import DiagnosticArray

        from imdrive_ros.nodes import diagnostics as D

        super().__init__("diag_collector", context=context)
        self.got = []  # (monotonic time, DiagnosticArray)
        self.create_subscription(
            DiagnosticArray, D.TOPIC, lambda m: self.got.append((time.monotonic(), m)), D.QOS
        )


def _statuses(got, node):
    return [(t, m, st) for t, m in got for st in m.status if st.name == f"{node}: lock-step"]


@pytest.mark.parametrize("sim_time", [False, True])
def test_every_node_publishes_diagnostics_on_a_steady_clock_and_honours_use_sim_time(
    network, files, tmp_path, sim_time
):
    """/diagnostics every diagnostic_updater.period s of wall time whatever use_sim_time
    says, in diagnostic_updater's form; with use_sim_time a node's clock (and the header
    stamps) follow /clock, i.e. the sample stamps of the run; without it, the wall clock."""
    from diagnostic_msgs.msg import DiagnosticStatus

    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 1.0"))
    n = 10001
    net = network(
        ros_args(
            (long, files[1]),
            "-p",
            "mode:=sensorless",
            "-p",
            "diagnostic_updater.period:=0.2",
            "-p",
            f"use_sim_time:={'true' if sim_time else 'false'}",
        )
    )
    diag = DiagCollector(net.ctx)
    clocks = {}  # node -> [(k, now ns)] read in its steps
    for name, node in net.nodes.items():
        step, clocks[name] = node.step, []

        def probe(k, *vals, _node=node, _step=step, _out=clocks[name]):
            _out.append((k, _node.get_clock().now().nanoseconds))
            return _step(k, *vals)

        node.step = probe
    try:
        t0 = time.time_ns()
        code = spin_nodes(list(net.nodes.values()), net.ex, wall_limit=120, extra=[net.col, diag])
        t1 = time.time_ns()
        assert code == 0, {k: x.error for k, x in net.nodes.items()}
    finally:
        diag.destroy_node()
    s = net.nodes["scenario"]
    run_wall = s.t_end - s.t_go
    for name in NODES:
        sts = _statuses(diag.got, name)
        # a tick a period through the run; a loaded machine delays some (seen: 18 in 4.02 s
        # with the suite beside it), and rclpy's timer does not catch up: the median gap
        # below checks the period itself
        assert len(sts) >= max(3, 0.75 * run_wall / 0.2 - 2), (name, len(sts), run_wall)
        for _, m, st in sts:
            assert st.hardware_id == "imdrive_ros" and st.level in (
                DiagnosticStatus.OK,
                DiagnosticStatus.WARN,
            ), (name, st)
            v = {kv.key: kv.value for kv in st.values}
            assert {
                "state",
                "sample",
                "samples",
                "samples done",
                "steps/s",
                "inputs rejected",
                "inputs dropped",
                "timeouts",
            } <= set(v), v
            stamp = m.header.stamp.sec * NS + m.header.stamp.nanosec
            if sim_time:
                assert 0 <= stamp <= (n - 1) * DT, (name, stamp)
            else:
                assert t0 - NS <= stamp <= t1 + NS, (name, stamp)
        gaps = np.diff([t for t, _, st in sts if st.values[0].value == "running"])
        if run_wall > 1.0:  # several periods within the run: spaced by the wall-time period
            assert 0.12 < float(np.median(gaps)) < 0.45, (name, gaps)
        running = [int(dict((kv.key, kv.value) for kv in st.values)["sample"]) for *_, st in sts]
        assert running == sorted(running), (name, running)
    est = [{kv.key: kv.value for kv in st.values} for *_, st in _statuses(diag.got, "estimator")]
    assert all("gate open" in v and "gate" in v for v in est)
    # the clock each node read in its steps
    for name, reads in clocks.items():
        k = np.array([r[0] for r in reads])
        now = np.array([r[1] for r in reads])
        assert len(k) > 0.9 * n, name
        if sim_time:
            lag = (k * DT - now) / DT  # samples the node's clock is behind its step
            assert np.all(np.diff(now) >= 0), name  # simulated time never goes back
            assert np.all(lag >= -1), (name, lag.min())  # never ahead of the next sample
            # measured here (one process): 0 or 1 sample behind, at every step
            assert np.percentile(lag, 99) <= 5 and np.median(lag) <= 2, (name, np.median(lag))
            print(
                f"\n{name}: clock behind its sample by median {np.median(lag):.0f}, "
                f"99 % {np.percentile(lag, 99):.0f}, max {lag.max():.0f} samples"
            )
        else:
            assert np.all((now >= t0) & (now <= t1)), name  # the wall clock


def test_health_levels_come_from_the_state_and_the_blocks(ctx, files):
    """ERROR when failed or tripped, WARN while inputs were rejected, the gate is closed
    or the controller is in its safe state, else OK; byte constants, over the wire too."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from imdrive_ros.nodes.controller import ControllerNode
    from imdrive_ros.nodes.estimator import EstimatorNode
    from imdrive_ros.nodes.inverter import InverterNode

    OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

    def status(node):
        (st,) = _over_the_wire(DiagnosticArray(status=node.diagnostic_status())).status
        return st.level, st.message, {kv.key: kv.value for kv in st.values}

    est, inv, con = (
        EstimatorNode(context=ctx),
        InverterNode(context=ctx),
        ControllerNode(context=ctx),
    )
    try:
        assert status(est)[0] == OK and status(est)[2]["state"] == "waiting"
        est._health = (False, "magnetising: |psi_r_hat| below the gate")
        level, msg, v = status(est)
        assert level == WARN and "gate closed: magnetising" in msg and v["gate open"] == "false"
        est._health = (True, "ok")
        assert status(est)[0] == OK and status(est)[2]["gate"] == "ok"
        est.ports[0].rejected = 2
        level, msg, v = status(est)
        assert (
            level == WARN
            and v["inputs rejected"] == "2"
            and v[f"rejected {T.PHASE_CURRENTS}"] == "2"
        )
        inv.block.inverter.trip(20.0)  # the latch, as a measured 20 A would set it
        level, msg, v = status(inv)
        assert level == ERROR and v["tripped"] == "true" and "20.000 A" in v["trip"]
        con.safe = True
        assert status(con)[0] == WARN and status(con)[2]["safe state"] == "true"
        con.fail("waiting for /motor/phase_currents of sample 3: nothing within lockstep.timeout")
        level, msg, v = status(con)
        assert level == ERROR and v["state"] == "failed" and msg.startswith("failed: waiting")
    finally:
        for n in (est, inv, con):
            n.destroy_node()


# ------------------------------------------------------------------ the main job
def test_the_launched_main_job_logs_no_warning_and_records_no_diagnostics(launch, files, tmp_path):
    """As scripts/demo.sh: one process per node, the recorder on, the defaults (no
    --params): no WARN / ERROR line, no warning, no traceback, no progress line without
    a terminal; the bag holds the contract topics only (no /diagnostics), equal to the
    offline bag."""
    bag = tmp_path / "bag"
    run = launch("--scenario", files[0], "--record", bag)
    assert run.wait(timeout=180) == 0, run.text()[-4000:]
    text = run.text()
    bad = [ln for ln in text.splitlines() if re.search(r"WARN|ERROR|[Ww]arning|Traceback", ln)]
    assert not bad, bad
    assert "all nodes exited cleanly" in text, text[-2000:]
    assert not re.search(r"\d+/\d+ samples, \d+ steps/s", text)  # no progress line
    res, _ = offline_raw(tmp_path, [], files[0], False)
    off = tmp_path / "off_bag"
    write_sim_bag(res, off)
    a, b = read_bag(bag), read_bag(off)
    assert a.params_text == b.params_text == load_params().to_yaml()
    assert set(a.topics) == set(b.topics) | {T.CLOCK} == set(T.TYPES)  # no /diagnostics
    assert np.array_equal(a.topics[T.CLOCK].t_ns, np.arange(N) * DT)  # (not in offline bags)
    for topic, want in b.topics.items():
        got = a.topics[topic]
        assert np.array_equal(got.t_ns, want.t_ns) and np.array_equal(got.log_ns, want.log_ns)
        for f, v in want.fields.items():
            assert np.array_equal(got.fields[f].view(np.int64), v.view(np.int64)), (topic, f)


def test_launch_shows_its_progress_on_one_line(launch, files, tmp_path):
    """--progress (forced: the test's stderr is no terminal): samples done of the total,
    steps/s and ETA on one line (carriage returns), rising, ending at 100 %."""
    long = tmp_path / "long.yaml"
    long.write_text(SHORT.replace("t_end: 0.05", "t_end: 1.5"))
    run = launch("--scenario", long, "--params", files[1], "--single-process", "--progress")
    assert run.wait(timeout=180) == 0, run.text()[-4000:]
    text = run.text()
    lines = re.findall(r"net_short: (\d+)/15001 samples, (\d+) steps/s, ETA (\d+ s|\?)", text)
    done = [int(k) for k, _, _ in lines]
    assert len(done) >= 3 and done == sorted(done) and done[-1] == 15001, lines
    assert any(0 < k < 15001 for k in done) and "100.0%" in text, lines
    assert "\r" in text and not re.search(r"WARN|ERROR|Traceback", text), text[-2000:]
