"""Fixtures shared by the tests.

``ros_domain``: a ROS 2 domain of the test's own. Several test runs share this machine
(and DDS discovery goes over localhost), so a domain id is taken only while no other
process holds it: an exclusive ``fcntl.flock`` on ``/tmp/imdrive-ros-domain-<id>.lock``,
tried over the ids Fast DDS can use on Linux (1..101 and 215..232; 0 is everyone's
default), held until the test ends (the lock goes with the process if it dies). The test
also gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOG_DIR`` under its tmp_path
and no ``RMW_IMPLEMENTATION`` (the default, Fast DDS); subprocesses inherit all of it.
"""

from __future__ import annotations

import fcntl
import itertools
import os

import pytest

DOMAIN_IDS = (*range(1, 102), *range(215, 233))
_turn = itertools.count(os.getpid())  # start each search elsewhere: no instant reuse


def lock_domain() -> tuple[int, int]:
    """(domain id, fd of its lock file) of a domain no other process holds; close the fd
    to release it."""
    start = next(_turn) % len(DOMAIN_IDS)
    for d in DOMAIN_IDS[start:] + DOMAIN_IDS[:start]:
        fd = os.open(f"/tmp/imdrive-ros-domain-{d}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return d, fd
    raise RuntimeError(f"every ROS domain id of {DOMAIN_IDS[0]}..{DOMAIN_IDS[-1]} is in use")


@pytest.fixture
def ros_domain(tmp_path, monkeypatch) -> int:
    """A ROS domain id no other process uses while the test runs, set in the environment
    with localhost discovery and logs under tmp_path."""
    d, fd = lock_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    monkeypatch.delenv("RMW_IMPLEMENTATION", raising=False)
    try:
        yield d
    finally:
        os.close(fd)
