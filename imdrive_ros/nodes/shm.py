"""Stale Fast DDS shared-memory ports: found and removed before a process joins DDS.

A process killed while Fast DDS creates a shared-memory port leaves
``/dev/shm/fastrtps_port<N>`` at size 0; every later participant that picks that port
spins forever in boost's ``open_or_create`` (seen here: a node 60 s in construction, a
whole test run hung). ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` and a UDP-only XML profile do
not keep rmw_fastrtps off shared memory under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
(measured), so :func:`~imdrive_ros.nodes.runtime.use_dds_profile` removes such files
first; the launcher, each drive node, replay, the viewer and the monitor call it before
``rclpy.init`` (a recorder started by ``imdrive launch`` gets the launcher's clean-up).
No ROS import here.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

SHM = Path("/dev/shm")
_PORT = re.compile(r"fastrtps_port\d+")  # the segment itself, not its _el / _sl locks


def stale_shm_ports(shm: Path = SHM) -> list[Path]:
    """This user's zero-size port segments that no process has open or mapped. A port
    being created is held open by its creator from the moment it exists (size 0 until
    its ``ftruncate``), so it is never taken for stale."""
    try:
        empty = [f for f in shm.glob("fastrtps_port*") if _empty_port(f)]
    except OSError:  # no /dev/shm (not Linux), or unreadable
        return []
    if not empty:
        return []
    held: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            held.update(
                line.rsplit(None, 1)[-1]
                for line in (proc / "maps").read_text().splitlines()
                if "/dev/shm/" in line
            )
            held.update(os.readlink(fd) for fd in (proc / "fd").iterdir())
        except OSError:  # gone, or another user's
            continue
    return [f for f in empty if str(f) not in held]


def _empty_port(f: Path) -> bool:
    """``f`` is a port segment of this user at size 0 (one stat; False if it is gone: another
    process may remove it meanwhile)."""
    if not _PORT.fullmatch(f.name):
        return False
    try:
        st = f.stat()
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and st.st_size == 0 and st.st_uid == os.getuid()


def remove_stale_shm_ports(shm: Path = SHM) -> int:
    """Remove :func:`stale_shm_ports`; how many were removed."""
    n = 0
    for f in stale_shm_ports(shm):
        try:
            f.unlink()
            n += 1
        except OSError:
            pass
    return n
