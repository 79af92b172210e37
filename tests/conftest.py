"""Fixtures shared by the tests.

``ros_domain``: a ROS 2 domain of the test's own. Several test runs share this machine
(and DDS discovery goes over localhost), so a domain id is taken only while no other
process holds it: an exclusive ``fcntl.flock`` on ``/tmp/imdrive-ros-domain-<id>.lock``
(``imdrive_ros.cli.options.lock_domain``, the launcher's: a launch started by the test in
that domain is lent it, a launch of anyone else is refused),
tried over the ids Fast DDS can use on Linux (1..101 and 215..232; 0 is everyone's
default), held until the test ends (the lock goes with the process if it dies). The test
also gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOG_DIR`` under its tmp_path
and no ``RMW_IMPLEMENTATION`` (the default, Fast DDS); subprocesses inherit all of it.

``launch``: ``imdrive launch`` runs in that domain (:class:`Launch`: the output, the node
processes, orphans), killed when the test ends.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from imdrive_ros.nodes.shm import remove_stale_shm_ports

DOMAIN_IDS = (*range(1, 102), *range(215, 233))
_turn = itertools.count(os.getpid())  # start each search elsewhere: no instant reuse


# A short network run for the node tests (fault tests, viewer): start-up, ramp to 300 rpm,
# a load step, light sensor noise; and the params that shorten the start-up.
SHORT_RUN = """scenario:
  name: {name}
  description: "short network run: start-up, speed ramp, load step"
  t_end: {t_end}
  speed_reference: [[0.0, 0.0], [0.01, 0.0], [0.1, 300.0]]
  load_torque: [[0.0, 0.0], [0.05, 0.0], [0.05, 2.0]]
  plant_events: []
  sensor: {{noise_std: 0.02, offset: [0.01, 0.0, -0.01], quantum: 0.0, seed: 3}}
"""
FAST_START = """/**:
  ros__parameters:
    controller: {t_magnetise: 0.01, psi_ramp: 0.005}
    estimator: {gate_hold: 0.005}
"""


@pytest.fixture
def short_run(tmp_path):
    """``make(name, t_end) -> (scenario file, fast params file)`` in the test's folder."""
    fast = tmp_path / "fast.yaml"
    fast.write_text(FAST_START)

    def make(name: str, t_end: float):
        scen = tmp_path / f"{name}.yaml"
        scen.write_text(SHORT_RUN.format(name=name, t_end=t_end))
        return scen, fast

    return make


def lock_domain() -> tuple[int, int]:
    """(domain id, fd of its lock file) of a domain no other process holds; close the fd
    to release it."""
    from imdrive_ros.cli.options import lock_domain as take

    start = next(_turn) % len(DOMAIN_IDS)
    for d in DOMAIN_IDS[start:] + DOMAIN_IDS[:start]:
        fd = take(d, "pytest (a test's ROS domain)")
        if fd is not None:
            return d, fd
    raise RuntimeError(f"every ROS domain id of {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]} is in use")


@pytest.fixture
def ros_domain(tmp_path, monkeypatch) -> int:
    """A ROS domain id no other process uses while the test runs, set in the environment
    with localhost discovery and logs under tmp_path. The tests kill processes, and a
    process killed while it creates a shared-memory port leaves ``/dev/shm/fastrtps_port<N>``
    at size 0 (:func:`imdrive_ros.nodes.shm.stale_shm_ports`): those are removed first. (``FASTDDS_BUILTIN_TRANSPORTS
    =UDPv4`` is set too, but measured here it does not take effect under localhost discovery,
    nor does an XML profile: rmw_fastrtps keeps shared memory.)"""
    remove_stale_shm_ports()
    d, fd = lock_domain()
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)
    try:
        yield d
    finally:
        os.close(fd)


# ------------------------------------------------------------------ imdrive launch
class Launch:
    """``imdrive launch ARGS --domain-id D`` as a subprocess: stderr (the launcher's and
    every node's, inherited) in a file, the node processes found by their command line."""

    def __init__(self, args, tmp_path: Path, domain: int, name: str = "launch"):
        self.err = tmp_path / f"{name}.err"
        self.cmd = [sys.executable, "-m", "imdrive_ros.cli", "launch", *map(str, args)]
        self.cmd += ["--domain-id", str(domain)]
        with open(self.err, "w") as fh:
            self.proc = subprocess.Popen(
                self.cmd, stderr=fh, stdout=subprocess.DEVNULL, cwd=tmp_path
            )
        self.t0 = time.monotonic()
        self.seen: dict[str, int] = {}  # every node process seen: name -> pid

    def text(self) -> str:
        return self.err.read_bytes().decode(errors="replace")  # "\r" kept (progress lines)

    def wait_for(self, pattern: str, timeout: float = 90.0, step: float = 0.02):
        """The first match of ``pattern`` in the output; fails after ``timeout`` s or when
        the launcher has exited without it."""
        t_end = time.monotonic() + timeout
        while True:
            done = self.proc.poll() is not None
            m = re.search(pattern, self.text())
            if m:
                return m
            assert not done, (
                f"launcher exited ({self.proc.returncode}) before {pattern!r}:\n"
                + (self.text()[-3000:])
            )
            assert time.monotonic() < t_end, (
                f"no {pattern!r} within {timeout} s:\n" + (self.text()[-3000:])
            )
            time.sleep(step)

    def children(self) -> dict[str, int]:
        """The launcher's node processes now: name (``imdrive_ros.nodes.<name>``) -> pid."""
        out = {}
        try:
            with open(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children") as fh:
                pids = [int(x) for x in fh.read().split()]
        except FileNotFoundError:
            pids = []
        for pid in pids:
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
            except OSError:
                continue
            mod = next((c for c in cmd if c.startswith("imdrive_ros.nodes.")), None)
            if mod:
                out[mod.rsplit(".", 1)[1]] = pid
        self.seen.update(out)
        return out

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def alive(self) -> list[str]:
        """Node processes seen so far that still exist (not zombies): orphans once the
        launcher is gone."""
        out = []
        for name, pid in self.seen.items():
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except (OSError, IndexError):
                continue
            if state != "Z":
                out.append(name)
        return out

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        for pid in self.seen.values():
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


@pytest.fixture
def launch(ros_domain, tmp_path):
    """A factory of :class:`Launch` runs in the test's ROS domain (``fresh_domain``: in one
    of its own, e.g. after a killed run, whose participants stay in discovery for their
    lease of 20 s); all killed at the end."""
    made: list[Launch] = []
    locks: list[int] = []

    def start(*args, name: str = "launch", fresh_domain: bool = False) -> Launch:
        domain = ros_domain
        if fresh_domain:
            domain, fd = lock_domain()
            locks.append(fd)
        made.append(Launch(args, tmp_path, domain, name))
        return made[-1]

    yield start
    for run in made:
        run.cleanup()
    for fd in locks:
        os.close(fd)
