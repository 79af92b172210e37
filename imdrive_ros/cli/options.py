"""Options several ``imdrive`` commands share, declared and checked once."""

from __future__ import annotations

import argparse
import sys

# ROS 2 domain ids: 0..232 (the DDS ports 7400 + 250 * id + ... stay below 65536); the ports
# of 102..214 reach into Linux's default ephemeral port range (32768-60999), where another
# program may hold them: the ROS 2 documentation ("About Domain ID", Linux) calls 0..101 and
# 215..232 safe.
DOMAIN_ID_MAX = 232
DOMAIN_ID_SAFE = 101  # 0..101 ...
DOMAIN_ID_SAFE_HIGH = 215  # ... and 215..232
SAFE_TEXT = f"0..{DOMAIN_ID_SAFE} and {DOMAIN_ID_SAFE_HIGH}..{DOMAIN_ID_MAX} are safe on Linux"


def params_option(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--params FILE`` (repeatable, in order): params files overlaid as ``help_text`` says."""
    p.add_argument(
        "--params", action="append", default=[], metavar="FILE", help=help_text + " (repeatable)"
    )


def telemetry_every_option(p: argparse.ArgumentParser) -> None:
    """``--telemetry-every N``: the topics that feed nothing in the loop
    (``topics.TELEMETRY``) every N-th sample, as the nodes' ``telemetry.every`` gives them
    (``launch``) and the offline writer alike (``simulate``): network = offline at any N."""
    p.add_argument(
        "--telemetry-every",
        type=int,
        default=1,
        metavar="N",
        help="record/publish the 5 topics that feed nothing in the loop every N-th sample "
        "(telemetry.every; default 1)",
    )


def check_telemetry_every(command: str, every: int) -> bool:
    """False (after one line on stderr) unless ``every`` >= 1."""
    if every >= 1:
        return True
    print(
        f"imdrive {command}: --telemetry-every = {every}: must be an integer >= 1", file=sys.stderr
    )
    return False


def domain_id_option(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--domain-id N``: the ROS_DOMAIN_ID of the run (checked by :func:`check_domain_id`)."""
    p.add_argument(
        "--domain-id",
        type=int,
        metavar="N",
        help=f"{help_text}; 0..{DOMAIN_ID_MAX}, {SAFE_TEXT}",
    )


def check_domain_id(command: str, domain_id: int | None) -> bool:
    """False (after one line on stderr) if ``domain_id`` is outside 0..232; a warning line
    for 102..214 (outside the Linux-safe ranges); True otherwise (also for None: the
    default)."""
    if domain_id is None:
        return True
    if not 0 <= domain_id <= DOMAIN_ID_MAX:
        print(
            f"imdrive {command}: --domain-id = {domain_id}: must be an integer in "
            f"0..{DOMAIN_ID_MAX} (ROS 2 domain ids; {SAFE_TEXT})",
            file=sys.stderr,
        )
        return False
    if DOMAIN_ID_SAFE < domain_id < DOMAIN_ID_SAFE_HIGH:
        print(
            f"imdrive {command}: warning: --domain-id = {domain_id}: its DDS ports fall in "
            f"Linux's ephemeral port range (another program may hold them); {SAFE_TEXT}",
            file=sys.stderr,
        )
    return True


# One lock file per domain id: a launch holds its domain's (fcntl.flock, released when the
# process ends, whatever way), so that two runs on one machine never share a domain by
# chance; the test fixtures take the same files (tests/conftest.py).
DOMAIN_LOCK = "/tmp/imdrive-ros-domain-{}.lock"
DEFAULT_DOMAINS = range(1, DOMAIN_ID_SAFE + 1)  # 0 is every ROS 2 program's default


def lock_domain(domain_id: int, what: str) -> int | None:
    """The fd holding ``domain_id``'s lock (its file then names this process: pid and
    ``what``), or None if another process holds it."""
    import fcntl
    import os

    try:  # another user's lock file may not open for writing: held by that user
        fd = os.open(DOMAIN_LOCK.format(domain_id), os.O_CREAT | os.O_RDWR, 0o666)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {what}\n".encode(), 0)
    return fd


def _holder(domain_id: int) -> tuple[int | None, str]:
    """(pid, what) the lock file of ``domain_id`` names (None, "") if unreadable."""
    try:
        with open(DOMAIN_LOCK.format(domain_id), encoding="utf-8", errors="replace") as fh:
            pid, _, what = fh.read().strip().partition(" ")
        return int(pid), what
    except (OSError, ValueError):
        return None, ""


def _ancestors() -> set[int]:
    import os

    out, pid = set(), os.getppid()
    while pid > 1 and pid not in out:
        out.add(pid)
        try:
            with open(f"/proc/{pid}/stat") as fh:
                pid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            break
    return out


def hold_domain(command: str, domain_id: int | None) -> tuple[int, int | None] | None:
    """The domain of a run and the fd of its lock: ``domain_id`` if no other process holds
    it (held by an ancestor of this process, e.g. a test that reserved it: lent, no fd),
    else None after one line naming the holder; for None a free one of 1..101 (starting
    at a place of this pid's), None if every one is held."""
    import os
    import shlex
    import sys as _sys

    what = f"imdrive {command} " + shlex.join(_sys.argv[1:])
    if domain_id is not None:
        fd = lock_domain(domain_id, what)
        if fd is not None:
            return domain_id, fd
        pid, held_by = _holder(domain_id)
        if pid is not None and pid in _ancestors():
            return domain_id, None
        print(
            f"imdrive {command}: --domain-id = {domain_id} is held by another run on this "
            f"machine (pid {pid if pid is not None else '?'}: {held_by or 'unknown'}); choose "
            "another, or leave --domain-id out and a free one is picked",
            file=_sys.stderr,
        )
        return None
    ids = list(DEFAULT_DOMAINS)
    start = os.getpid() % len(ids)
    for d in ids[start:] + ids[:start]:
        fd = lock_domain(d, what)
        if fd is not None:
            return d, fd
    print(
        f"imdrive {command}: every ROS domain id of {ids[0]}..{ids[-1]} is held by another "
        "run on this machine; give --domain-id",
        file=_sys.stderr,
    )
    return None


def load_checked_run(scenario_file, params_files):
    """``(params, blocks, scenario)`` of a run, checked before anything is allocated or any
    node starts: the scenario's own params overlays under ``params_files``, each block's
    parameters as the network gives them (node sections to their node alone), the cap of
    samples per run, and the plant's motor valid at each plant event. ParameterError names
    what is wrong (``simulate`` and ``launch`` refuse the same inputs with the same line)."""
    from ..core.machine import check_plant_events
    from ..core.params import BLOCKS, load_node_params, run_params
    from ..core.scenario import load_run

    _, scenario = load_run(scenario_file, *params_files)
    blocks = load_node_params(BLOCKS, *scenario.params, *params_files)
    params = run_params(blocks)
    scenario.n_samples(params.drive.T_s)
    T_s, motor = params.drive.T_s, params.motor
    check_plant_events(motor, scenario.plant_changes(T_s, motor), T_s)
    return params, blocks, scenario
