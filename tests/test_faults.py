"""Faults in the network, every kind tested (issue 14), through ``imdrive launch``.

* **A drive node killed** (SIGKILL) at a random moment, during start-up or the run, in the
  one-process-per-node mode: the launcher names it within ``NAMED_WITHIN`` s of the kill
  and ends within ``ENDED_WITHIN`` s, no node process outlives it (no orphans, no hangs).
* **A drive node stopped** (SIGTERM): named as that node's stop (exit code 143 after it
  aborted the run for the others, or killed by SIGTERM if it was still starting), not
  a bystander's failure, within ``STOP_NAMED_WITHIN`` s (it waits up to 1 s for the others
  to acknowledge the abort, and up to 1 s for a peer while waiting for the start).
* **The launcher killed** (SIGKILL): every node ends by itself (PR_SET_PDEATHSIG), none
  prints a traceback.
* **The recorder killed** (SIGKILL) during start-up, mid-run, in the drain or after the
  close: ``imdrive bag reindex`` gives back exactly the messages of the complete chunks
  (read independently with mcap's NonSeekingReader), each equal to the offline run's.

One function runs a case (:func:`drive_case`, :func:`recorder_case`,
:func:`launcher_case`); CI runs a fixed seeded subset (``CI_*``: every drive node
once, SIGTERM twice, the launcher once, the recorder in each of its four phases; about
2 minutes here, 2 shared cores). The random campaign runs on demand:
``IMDRIVE_FAULT_CAMPAIGN=30 bash scripts/test.sh tests/test_faults.py -k campaign -s``
(30 drive-node cases, half as many recorder cases, a fifth as many launcher kills; about
10 minutes) and prints the figures.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from imdrive_ros.bag import read_bag  # noqa: E402
from imdrive_ros.core.params import load_params  # noqa: E402
from imdrive_ros.core.scenario import load_scenario  # noqa: E402
from imdrive_ros.recording import write_sim_bag  # noqa: E402
from imdrive_ros.sim import simulate  # noqa: E402

NODES = ("scenario", "plant", "inverter", "controller", "estimator")
DT = 100_000
TIMEOUT = 1.0  # launch --timeout: lockstep.timeout of the nodes
NAMED_WITHIN = 1.0  # s from a kill to the launcher's line naming the node (it polls at 20 Hz)
STOP_NAMED_WITHIN = 3.0  # s from a stop (SIGTERM) to that line
ENDED_WITHIN = TIMEOUT + 2.0 + 7.0  # s to the launcher's exit: grace, then SIGTERM/SIGKILL
EARLY_END = 10.0  # launcher.EARLY_END: a node that ended (0) before the others, named late
GONE_WITHIN = 5.0  # s for every node to end after the launcher was killed
TRACE = re.compile(r"Traceback|RCLError|context is invalid")
STALLED = "Timeout (0:00:"  # faulthandler: a node ended by its stop's deadline (StopFlag)


@pytest.fixture(autouse=True)
def udp_only(monkeypatch):
    """``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` in these tests, meant to keep Fast DDS off
    shared memory: a process killed while it creates a shared-memory port leaves it at size
    0 in /dev/shm, and every later participant that picks that port spins forever in
    boost's open_or_create (seen here: a later test hung in ``rcl_node_init``). Measured
    since: under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps keeps shared
    memory anyway (an XML profile neither), so the ``ros_domain`` fixture removes such
    stale ports before each test (conftest.stale_shm_ports)."""
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")


@pytest.fixture
def files(short_run):
    """(long scenario that never ends within a case, short one, fast params)."""
    long, fast = short_run("net_fault", 10.0)
    short, _ = short_run("net_rec", 0.8)
    return long, short, fast


@dataclass(frozen=True)
class Case:
    """Kill ``node`` with ``sig`` ``delay`` s after the start (``phase`` start-up: after
    the launch; run: after the run started; recorder: also drain, after-close)."""

    node: str
    sig: str
    phase: str
    delay: float

    def __str__(self) -> str:
        return f"{self.node}-{self.sig}-{self.phase}-{self.delay:.2f}s"


def _draw(rng: random.Random, node: str, sig: str, phase: str) -> Case:
    lo, hi = {"start-up": (0.2, 5.0), "run": (0.0, 2.0)}.get(phase, (0.0, 0.15))
    if node == "recorder" and phase == "run":
        lo, hi = 0.5, 2.5  # after its first chunks (about 1 MiB each)
    return Case(node, sig, phase, round(rng.uniform(lo, hi), 2))


_rng = random.Random(14)  # the CI subset: fixed by this seed
CI_KILLS = [
    _draw(_rng, node, "SIGKILL", phase)
    for node, phase in zip(NODES, ("start-up", "run", "start-up", "run", "run"))
]
CI_TERMS = [_draw(_rng, "inverter", "SIGTERM", "run"), _draw(_rng, "plant", "SIGTERM", "start-up")]
CI_RECORDER = [
    _draw(_rng, "recorder", "SIGKILL", p) for p in ("start-up", "run", "drain", "after-close")
]


@dataclass
class Outcome:
    case: Case
    actual_phase: str  # start-up / run (whether the run had started at the kill)
    named_s: float  # kill -> the launcher's line naming the node
    ended_s: float  # kill -> the launcher's exit
    verdict: str


def _kill_at(run, case: Case, started_pattern: str) -> tuple[int, float, bool]:
    """Wait for the case's moment, kill its node: (pid, time of the kill, run started)."""
    if case.phase == "start-up":  # ``delay`` s after the launcher spawned the node
        t_end = time.monotonic() + 60
        while case.node not in run.children():
            assert time.monotonic() < t_end and run.proc.poll() is None, run.text()[-2000:]
            time.sleep(0.01)
        time.sleep(case.delay)
    else:
        run.wait_for(started_pattern)
        time.sleep(case.delay)
    kids = run.children()
    assert case.node in kids, (case, kids, run.text()[-2000:])
    started = re.search(started_pattern, run.text()) is not None
    os.kill(kids[case.node], getattr(signal, case.sig))
    return kids[case.node], time.monotonic(), started


def drive_case(launch, files, case: Case, fresh: bool = False) -> Outcome:
    long, _, fast = files
    run = launch(
        "--scenario",
        long,
        "--params",
        fast,
        "--timeout",
        TIMEOUT,
        name=str(case),
        fresh_domain=fresh,
    )
    _, t_kill, started = _kill_at(run, case, r"run net_fault:")
    sig = case.sig
    named = rf"node {case.node} (was killed by {sig}|was stopped by {sig}|exited with code 0)"
    m = run.wait_for(named, timeout=NAMED_WITHIN + EARLY_END + 10.0, step=0.01)
    t_named = time.monotonic() - t_kill
    rc = run.wait(timeout=ENDED_WITHIN + EARLY_END + 30.0)
    t_ended = time.monotonic() - t_kill
    text = run.text()
    verdict = next((ln for ln in text.splitlines() if "imdrive launch: failed:" in ln), "")
    out = Outcome(case, "run" if started else "start-up", t_named, t_ended, verdict)
    assert rc == 1, (out, text[-3000:])
    assert verdict.startswith(f"imdrive launch: failed: node {case.node} "), (out, text[-3000:])
    late = m.group(1) == "exited with code 0"  # stopped before it saw a peer: named late
    bound = STOP_NAMED_WITHIN if "stopped by" in m.group(1) else NAMED_WITHIN
    assert late or t_named < bound, (out, text[-3000:])
    assert t_ended < ENDED_WITHIN + (EARLY_END + 1.0 if late else 0.0), (out, text[-3000:])
    if sig == "SIGTERM" and started:
        assert "was stopped by SIGTERM (exit code 143" in verdict, (out, text[-3000:])
        assert re.search(
            rf"run aborted by node {case.node} \({case.node}: stopped by SIGTERM", text
        )
    assert not TRACE.search(text), (out, text[-3000:])
    time.sleep(0.5)
    assert not run.alive(), (out, run.alive())
    return out


@pytest.mark.parametrize("case", CI_KILLS + CI_TERMS, ids=str)
def test_a_killed_or_stopped_drive_node_is_named_without_orphans_or_hangs(launch, files, case):
    out = drive_case(launch, files, case)
    print(
        f"\n{case} ({out.actual_phase}): named in {out.named_s:.2f} s, launcher ended in "
        f"{out.ended_s:.2f} s: {out.verdict}"
    )


# ---------------------------------------------------------------------- the launcher
def launcher_case(
    launch, files, delay: float, single: bool = False, fresh: bool = False
) -> tuple[float, str]:
    long, _, fast = files
    mode = ["--single-process"] if single else []
    run = launch(
        "--scenario",
        long,
        "--params",
        fast,
        "--timeout",
        TIMEOUT,
        *mode,
        name="launcher",
        fresh_domain=fresh,
    )
    run.wait_for(r"run net_fault:")
    time.sleep(delay)
    kids = run.children()
    assert set(kids) == ({"container"} if single else set(NODES)), kids
    run.proc.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    assert run.wait(timeout=10) == -signal.SIGKILL
    while run.alive() and time.monotonic() - t_kill < GONE_WITHIN + 5.0:
        time.sleep(0.05)
    t_gone = time.monotonic() - t_kill
    time.sleep(0.3)  # the last lines of the nodes
    left = run.alive()
    for name in left:  # an orphan: its Python stacks (faulthandler, on since the executor)
        os.kill(run.seen[name], signal.SIGABRT)
    time.sleep(1.0 if left else 0.0)
    text = run.text()
    if left:  # the whole output with the orphan's stacks (the assertion's repr is cut short)
        dump = Path(os.environ.get("ROS_LOG_DIR") or "/tmp") / f"orphan-{os.getpid()}.txt"
        dump.write_text(text, encoding="utf-8")
        print(f"\norphan {left}: its output and stacks in {dump}", file=sys.stderr)
    assert not left and t_gone < GONE_WITHIN, (t_gone, left, text[-8000:])
    assert not TRACE.search(text), text[-4000:]
    if STALLED in text:  # a node ended by its stop's deadline: keep its stacks
        log = Path(os.environ.get("ROS_LOG_DIR") or "/tmp")
        dump = log / f"stalled-{os.getpid()}-{len(list(log.glob('stalled-*')))}.txt"
        dump.write_text(text, encoding="utf-8")
        print(f"\na node ended by its stop's deadline: its stacks in {dump}", file=sys.stderr)
    return t_gone, text


@pytest.mark.parametrize("single", [False, True], ids=["per-node", "single-process"])
def test_a_killed_launcher_leaves_no_orphans_and_no_tracebacks(launch, files, single):
    t_gone, text = launcher_case(launch, files, 0.5, single)
    assert "stopped by SIGTERM" in text  # the nodes saw their parent die (PDEATHSIG)
    print(f"\nlauncher killed mid-run: every node gone {t_gone:.2f} s later, no traceback")


def test_a_stopped_node_is_named_as_the_one_that_stopped_answering(launch, files):
    """``kill -STOP`` of the estimator for longer than the timeout: the others time out
    (exit code 1) and the launcher names the estimator, not the first that timed out."""
    long, _, fast = files
    run = launch("--scenario", long, "--params", fast, "--timeout", TIMEOUT, name="frozen")
    run.wait_for(r"run net_fault:")
    time.sleep(0.3)
    pid = run.children()["estimator"]
    os.kill(pid, signal.SIGSTOP)
    try:
        run.wait_for(r"waiting up to \d+ s for the others", timeout=30)
        time.sleep(TIMEOUT + 0.5)
    finally:
        os.kill(pid, signal.SIGCONT)
    assert run.wait(timeout=30) == 1
    text = run.text()
    assert "failed: node estimator stopped answering (its process was stopped" in text, text[-3000:]
    assert not TRACE.search(text), text[-4000:]


# ---------------------------------------------------------------------- the recorder
def complete_chunk_messages(mcap_file: Path) -> dict[str, list[int]]:
    """Independent of reindex: per topic the log times of every message in a complete
    chunk (mcap's NonSeekingReader, log_time_order=False, EndOfFile caught)."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    out: dict[str, list[int]] = {}
    with open(mcap_file, "rb") as fh:
        try:
            for _s, ch, m in NonSeekingReader(fh).iter_messages(log_time_order=False):
                out.setdefault(ch.topic, []).append(m.log_time)
        except McapError:  # EndOfFile or a torn record: the tail of a killed writer
            pass
    return out


def offline_bag(tmp_path, files):
    _, short, fast = files
    off = tmp_path / "offline"
    if not off.exists():
        p = load_params(fast)
        sc = load_scenario(short, n_rated_rpm=p.motor.n_rated, T_rated=p.motor.T_rated)
        res = simulate(p, sc, sensored=False)
        assert res.error is None
        write_sim_bag(res, off)
    return read_bag(off)


def recorder_case(launch, files, tmp_path, case: Case, fresh: bool = False) -> tuple[str, int, int]:
    """(what the reindex said, messages recovered, messages of the complete run)."""
    _, short, fast = files
    bag = tmp_path / f"bag{len(list(tmp_path.glob('bag*')))}_{case}"
    run = launch(
        "--scenario",
        short,
        "--params",
        fast,
        "--single-process",
        "--timeout",
        TIMEOUT,
        "--record",
        bag,
        name=str(case),
        fresh_domain=fresh,
    )
    if case.phase in ("start-up", "run"):
        _kill_at(run, case, r"run net_rec:")
    else:  # drain: when the drive process is gone; after-close: when the bag is closed
        pattern = r"run net_rec ended" if case.phase == "drain" else r"\[recorder\]: closed "
        run.wait_for(pattern, timeout=120, step=0.005)
        if case.phase == "drain":
            while "container" in run.children():
                time.sleep(0.005)
        time.sleep(case.delay)
        pid = run.children().get("recorder") or run.seen["recorder"]
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass  # it had exited (after the close): nothing to kill
    rc = run.wait(timeout=60)
    text = run.text()
    assert not TRACE.search(text), text[-3000:]
    assert not run.alive(), run.alive()
    closed = (bag / "metadata.yaml").exists()
    if case.phase == "after-close" or closed and rc == 0:
        assert rc == 0 or "recorder was killed by SIGKILL" in text, text[-3000:]
    else:  # "failed: node recorder ..." (mid-run) or "failed: the recorder ..." (at the end)
        assert rc == 1 and "recorder was killed by SIGKILL" in text, text[-3000:]
    mcaps = sorted(bag.glob("*.mcap")) if bag.exists() else []
    r = subprocess.run(
        [sys.executable, "-m", "imdrive_ros.cli", "bag", "reindex", str(bag)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    if not mcaps:  # killed before the bag had a file: nothing to recover, said in one line
        assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        return r.stderr.strip(), 0, 0
    assert r.returncode == 0, r.stdout + r.stderr
    chunks = {}
    for f in mcaps:
        src = f.with_name(f.name + ".orig") if f.with_name(f.name + ".orig").exists() else f
        for t, v in complete_chunk_messages(src).items():
            chunks.setdefault(t, []).extend(v)
    got, want = read_bag(bag), offline_bag(tmp_path, files)
    # the recovered bag keeps every channel the recorder had registered, also those whose
    # messages were all in the lost open chunk (killed before the first chunk closed)
    with_msgs = {t for t, td in got.topics.items() if td.count}
    assert with_msgs == {t for t, v in chunks.items() if v}, (with_msgs, chunks.keys())
    for topic, td in got.topics.items():
        if not td.count:
            continue
        assert td.log_ns.tolist() == sorted(chunks[topic]), topic  # exactly the complete chunks
        if topic == "/clock":  # not in an offline bag: its stamps are the sample times
            n_run = want.topics["/motor/phase_currents"].count
            assert np.all(td.t_ns % DT == 0) and td.t_ns.max() < n_run * DT, topic
            continue
        w = want.topics[topic]
        idx = np.searchsorted(w.t_ns, td.t_ns)
        assert np.array_equal(w.t_ns[idx], td.t_ns), topic  # stamps of the offline run
        for f, v in w.fields.items():  # and its values, bit for bit
            assert np.array_equal(td.fields[f].view(np.int64), v[idx].view(np.int64)), (topic, f)
    n = sum(td.count for td in got.topics.values())
    total = (
        sum(td.count for td in want.topics.values()) + want.topics["/motor/phase_currents"].count
    )
    return r.stdout.strip().splitlines()[0], n, total  # total: the offline bag's and /clock


@pytest.mark.parametrize("case", CI_RECORDER, ids=str)
def test_a_killed_recorder_is_recovered_to_exactly_its_complete_chunks(
    launch, files, tmp_path, case
):
    said, n, total = recorder_case(launch, files, tmp_path, case)
    print(f"\n{case}: {n} of {total} messages recovered ({said})")


# ------------------------------------------------------------------------ campaign
@pytest.mark.skipif(
    not os.environ.get("IMDRIVE_FAULT_CAMPAIGN"),
    reason="the random fault campaign runs on demand: IMDRIVE_FAULT_CAMPAIGN=30",
)
def test_campaign(launch, files, tmp_path):
    n = int(os.environ["IMDRIVE_FAULT_CAMPAIGN"])
    rng = random.Random(int(os.environ.get("IMDRIVE_FAULT_SEED", "2024")))
    outcomes = []  # every case in a ROS domain of its own (a killed one stays in discovery)
    for _ in range(n):
        sig = rng.choice(("SIGKILL", "SIGKILL", "SIGTERM"))
        case = _draw(rng, rng.choice(NODES), sig, rng.choice(("start-up", "run")))
        outcomes.append(drive_case(launch, files, case, fresh=True))
    rec = []
    for i in range(max(1, n // 2)):
        phase = ("start-up", "run", "drain", "after-close")[i % 4]
        case = _draw(rng, "recorder", "SIGKILL", phase)
        rec.append(recorder_case(launch, files, tmp_path, case, fresh=True))
    gone = [
        launcher_case(launch, files, rng.uniform(0.0, 2.0), rng.random() < 0.5, fresh=True)[0]
        for _ in range(max(1, n // 5))
    ]
    stop = [o.named_s for o in outcomes if "stopped by" in o.verdict]
    named = np.array([o.named_s for o in outcomes if "killed by" in o.verdict])
    ended = np.array([o.ended_s for o in outcomes])
    early = sum("code 0" in o.verdict for o in outcomes)
    print(
        f"\ndrive nodes: {len(outcomes)} cases "
        f"({sum(o.actual_phase == 'start-up' for o in outcomes)} during start-up, "
        f"{sum(o.case.sig == 'SIGTERM' for o in outcomes)} SIGTERM), every one named; "
        f"killed: named within {named.min():.2f}-{named.max():.2f} s (median "
        f"{np.median(named):.2f}), stopped (143): named within {min(stop, default=0):.2f}-"
        f"{max(stop, default=0):.2f} s, "
        f"launcher ended within {ended.min():.2f}-{ended.max():.2f} s; "
        f"{early} stopped before seeing a peer, named after the grace; 0 orphans"
    )
    print(
        f"recorder: {len(rec)} kills, every one recovered to its complete chunks; "
        + ", ".join(f"{k}/{t}" for _, k, t in rec)
    )
    print(f"launcher: {len(gone)} kills, nodes gone within {max(gone):.2f} s, 0 tracebacks")
    for o in outcomes:
        print(f"  {o.case} ({o.actual_phase}): {o.named_s:.2f} / {o.ended_s:.2f} s: {o.verdict}")


def test_a_signal_while_the_main_thread_is_inside_the_wake_future_does_not_hang():
    """The orphan race (issue 19): the stop signal came while the main thread held the
    wake future's lock (the executor in ``done()`` / ``add_done_callback``); a Python
    signal handler completing that future there waited for the lock for ever, and the
    node outlived its killed launcher. Now a thread records the signal and touches
    nothing else; the main thread completes the future (``deliver``)."""
    code = (
        "import os, signal, time\n"
        "from rclpy.task import Future\n"
        "from imdrive_ros.nodes.runtime import StopFlag\n"
        "stop = StopFlag().install()\n"
        "fut = stop.wakes(Future())\n"
        "with fut._lock:\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    t = time.monotonic()\n"
        "    while not stop() and time.monotonic() - t < 5: pass\n"
        "held = fut._pending()\n"
        "stop.deliver()\n"
        "print(stop.signum, held, fut.done() and fut.result())\n"
    )
    try:
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=20
        )
    except subprocess.TimeoutExpired:
        pytest.fail("the process hung in its signal handler (deadlock on the future's lock)")
    assert out.returncode == 0 and out.stdout.split() == ["15", "True", "15"], out


SLOW_NODE = """
import sys, time
from imdrive_ros.nodes.base import DriveNode
from imdrive_ros.nodes.runtime import node_main
class SlowStart(DriveNode):  # a start as slow as rclpy.init and numba's kernels under load
    NAME = "slow_start"
    def __init__(self, **kw):
        super().__init__(**kw)
        print("constructing", flush=True)
        time.sleep(60)
sys.exit(node_main([SlowStart], ["slow_start"]))
"""
LAUNCHER = """
import functools, os, subprocess, sys
from imdrive_ros.cli.launch import _die_with_parent
p = subprocess.Popen([sys.executable, "-c", sys.argv[1]], start_new_session=True,
                     preexec_fn=functools.partial(_die_with_parent, os.getpid()))
print(p.pid, flush=True)
p.wait()
"""


def _exists(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def test_a_node_whose_launcher_dies_while_it_starts_ends_at_once(ros_domain):
    """The orphan race's start-up window (issue 19): the launcher SIGKILLed while a node
    is still being made (here a constructor that takes 60 s, as rclpy.init and the numba
    kernels can under load). Its PDEATHSIG was recorded and acted on only after the
    construction, so the node outlived its launcher for as long; now a stop before the
    nodes are made ends the process at once (SIGTERM's default action)."""
    launcher = subprocess.Popen(
        [sys.executable, "-c", LAUNCHER, SLOW_NODE], stdout=subprocess.PIPE, text=True
    )
    node = None
    try:
        assert launcher.stdout is not None
        node = int(launcher.stdout.readline())
        assert launcher.stdout.readline().strip() == "constructing"
        launcher.kill()
        launcher.wait(timeout=10)
        t_kill = time.monotonic()
        while _exists(node) and time.monotonic() - t_kill < 5.0:
            time.sleep(0.02)
        gone = time.monotonic() - t_kill
        assert not _exists(node), f"the node outlived its killed launcher by {gone:.1f} s"
        assert gone < 2.0, gone
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait(timeout=10)
        if node is not None and _exists(node):
            os.killpg(node, signal.SIGKILL)


SLOW_STOP = """
import ctypes, sys
from imdrive_ros.nodes import runtime
from imdrive_ros.nodes.base import DriveNode
runtime.StopFlag.DEADLINE_S = 2.0
class SlowStop(DriveNode):
    NAME = "slow_stop"
    said = False
    def poll(self, now):
        super().poll(now)
        if not self.said:
            self.said = True
            print("spinning", flush=True)
    def destroy_node(self):  # a teardown that blocks in C, the GIL held (DDS, say)
        ctypes.PyDLL(None).sleep(60)
sys.exit(runtime.node_main([SlowStop], ["slow_stop"]))
"""


def test_a_node_whose_teardown_blocks_after_a_stop_ends_within_the_deadline(ros_domain):
    """The orphan race's last window (issue 19): after the stop signal every step is
    bounded but the teardown (the DDS participant, the interpreter), which can block in C
    (here: a sleep with the GIL held, so no Python thread can run either); with its
    launcher dead nobody SIGKILLs such a node. Now the first stop signal arms a watchdog
    that needs no GIL: the stacks go to stderr and the process ends (exit code 1)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_STOP],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "spinning"
        proc.send_signal(signal.SIGTERM)
        t_stop = time.monotonic()
        try:
            _, err = proc.communicate(timeout=6.0)
        except subprocess.TimeoutExpired:
            pytest.fail("the node was still alive 6 s after its stop (blocked in its teardown)")
        took = time.monotonic() - t_stop
        assert proc.returncode == 1 and took < 5.0, (proc.returncode, took, err[-3000:])
        assert "Timeout (0:00:02)!" in err and "in destroy_node" in err, err[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.skipif(
    not os.environ.get("IMDRIVE_FAULT_CAMPAIGN"),
    reason="on demand with the fault campaign: IMDRIVE_FAULT_CAMPAIGN=30 (100 kills)",
)
def test_launcher_kill_campaign_under_load(files, ros_domain, tmp_path):
    """The launcher SIGKILLed ``IMDRIVE_LAUNCHER_KILLS`` (100) times, one process per
    node, 0-1 s into the run, while two CPU burners load the machine: 0 orphans, 0
    tracebacks (the orphan race of issue 19). Each case in a ROS domain of its own."""
    from conftest import Launch, lock_domain

    n = int(os.environ.get("IMDRIVE_LAUNCHER_KILLS", "100"))
    rng = random.Random(int(os.environ.get("IMDRIVE_FAULT_SEED", "2024")))
    burn = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(2)]
    gone = []
    stalled = 0  # nodes ended by their stop's deadline (StopFlag.DEADLINE_S), not by themselves
    try:
        for i in range(n):
            made = []

            def start(*args, name="launch", fresh_domain=False, made=made, i=i):
                d, fd = lock_domain()
                made.append((Launch(args, tmp_path, d, f"{name}{i}"), fd))
                return made[-1][0]

            try:
                t_gone, text = launcher_case(start, files, rng.uniform(0.0, 1.0))
                gone.append(t_gone)
                stalled += text.count(STALLED)
            finally:
                for run, fd in made:
                    run.cleanup()
                    os.close(fd)
    finally:
        for p in burn:
            p.kill()
            p.wait()
    g = np.array(gone)
    print(
        f"\nlauncher killed {n} times under load: every node gone within {g.max():.2f} s "
        f"(mean {g.mean():.2f}, median {np.median(g):.2f}); 0 orphans, 0 tracebacks; "
        f"{stalled} node(s) ended by their stop's deadline"
    )


def test_a_repeated_pdeathsig_does_not_skip_the_abort_but_a_later_signal_ends_at_once(
    monkeypatch,
):
    """The dead launcher's threads each send the node its PDEATHSIG (measured: the
    launcher has two threads); only a signal after StopFlag.REPEAT_S ends it at once."""
    from imdrive_ros.nodes import runtime

    exits: list[int] = []
    armed: list[float] = []  # the stop's deadline (faulthandler's watchdog), not armed here
    monkeypatch.setattr(runtime.os, "_exit", exits.append)
    monkeypatch.setattr(
        runtime.faulthandler, "dump_traceback_later", lambda t, exit: armed.append(t)
    )
    stop = runtime.StopFlag()
    stop.handler(signal.SIGTERM, None)
    stop.handler(signal.SIGTERM, None)  # the repeat: the run is still aborted in order
    assert stop() and stop.signum == signal.SIGTERM and exits == []
    assert armed == [stop.DEADLINE_S]  # the first signal arms the deadline, once
    stop.handler(signal.SIGINT, None)  # another signal: at once
    assert exits == [128 + signal.SIGINT]
    stop._t_first -= stop.REPEAT_S
    stop.handler(signal.SIGTERM, None)  # the same one later (a second Ctrl-C): at once
    assert exits == [128 + signal.SIGINT, 128 + signal.SIGTERM]


def test_a_stale_shared_memory_port_is_found_and_one_in_use_is_not(tmp_path):
    """nodes.shm: a zero-size port file nobody holds is stale (a Fast DDS participant would
    spin on it forever) and is removed; the same file held open by a process is not, nor
    is a lock companion (``_el``) or a port with its segment."""
    from imdrive_ros.nodes.shm import remove_stale_shm_ports, stale_shm_ports

    stale, held = tmp_path / "fastrtps_port1", tmp_path / "fastrtps_port2"
    lock, used = tmp_path / "fastrtps_port3_el", tmp_path / "fastrtps_port4"
    for f in (stale, held, lock):
        f.write_bytes(b"")
    used.write_bytes(b"x" * 64)
    with held.open("rb"):
        assert stale_shm_ports(tmp_path) == [stale]
        assert remove_stale_shm_ports(tmp_path) == 1
        assert not stale.exists() and held.exists() and lock.exists() and used.exists()
    assert stale_shm_ports(tmp_path) == [held]  # no longer held
    assert stale_shm_ports(tmp_path / "missing") == []


def test_use_dds_profile_removes_a_stale_port_before_a_process_joins_dds():
    """Every entry point's use_dds_profile (the launcher's, each node's, replay's) removes
    the stale ports first, and the launcher says so."""
    from imdrive_ros.nodes import runtime

    stale = Path("/dev/shm") / f"fastrtps_port{900000 + os.getpid() % 99999}"
    stale.write_bytes(b"")
    env: dict[str, str] = {}
    try:
        assert runtime.use_dds_profile(env) >= 1
        assert not stale.exists()
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds.xml")
    finally:
        stale.unlink(missing_ok=True)
