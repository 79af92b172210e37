"""Runs that cannot mix (issue 19 item 2): two networks in one ROS domain abort, naming
the topic, the count and the publishers; a domain held by another run is refused; the
default domain is a free one.

The checks of a node (:mod:`imdrive_ros.nodes.base`): the publishers of each lock-step
input (references and commands excepted) and a second message for a sample it has.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from imdrive_ros import topics as T  # noqa: E402
from imdrive_ros.cli import options  # noqa: E402
from imdrive_ros.nodes.base import FAILED, WAITING, DriveNode  # noqa: E402
from imdrive_ros.nodes.ports import MSG_CLASSES, lockstep_qos  # noqa: E402
from imdrive_ros.wire import cdr_vector3_stamped  # noqa: E402


class _Two(DriveNode):
    """A lock-step input of the network (/test/a) and a shared one (the speed reference)."""

    NAME = "two"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.a = self.input("/test/a", "xyz", 100.0)
        self.ref = self.input(T.SPEED_REFERENCE, "velocity", 1e4)

    def step(self, k, a, ref):
        pass


@pytest.fixture
def ctx(ros_domain):
    c = rclpy.Context()
    rclpy.init(args=["test"], context=c, domain_id=ros_domain)
    yield c
    rclpy.try_shutdown(context=c)


def _publishers(ctx, topic, n):
    nodes = [rclpy.node.Node(f"other{i}", context=ctx) for i in range(n)]
    ty = MSG_CLASSES[T.TYPES.get(topic, T.VECTOR3_STAMPED)]
    return nodes, [x.create_publisher(ty, topic, lockstep_qos()) for x in nodes]


def _until(cond, timeout=10.0):
    t_end = time.monotonic() + timeout
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.02)
    return cond()


def test_a_second_publisher_of_a_lock_step_input_aborts_naming_it(ctx):
    node = _Two(context=ctx)
    others, _ = _publishers(ctx, T.SPEED_REFERENCE, 2)  # references: allowed
    try:
        assert _until(lambda: node.count_publishers(T.SPEED_REFERENCE) == 2)
        node.check_publishers()
        assert node.state is WAITING
        more, _ = _publishers(ctx, "/test/a", 2)
        others += more
        assert _until(lambda: node.count_publishers("/test/a") == 2)
        node.poll(time.monotonic())  # the graph is polled from the spin loop
        assert node.state is FAILED
        assert "/test/a: 2 publishers where the network has 1" in node.error, node.error
        mine = f"(pid {os.getpid()}, this process)"
        assert f"/other0 {mine}" in node.error and f"/other1 {mine}" in node.error
        assert "another run in this ROS domain" in node.error
    finally:
        for x in (node, *others):
            x.destroy_node()


def test_a_second_message_for_a_sample_aborts_the_run_but_not_on_a_reference(ctx):
    node = _Two(context=ctx)
    try:
        node.begin(10)
        node._on_msg(node.a, cdr_vector3_stamped(3 * node.dt, "abc", 1.0, 0.0, 0.0))
        node._on_msg(node.ref, b"")  # undecodable: dropped, as before
        assert node.ref.dropped == 1 and node.state is not FAILED
        node._on_msg(node.a, cdr_vector3_stamped(3 * node.dt, "abc", 1.0, 0.0, 0.0))
        assert node.state is FAILED
        assert "/test/a: a second message for sample 3: " in node.error, node.error
        assert "publishers where the network has 1" in node.error
    finally:
        node.destroy_node()


def test_a_domain_held_by_another_run_is_refused_and_the_default_is_a_free_one(tmp_path):
    """No ROS: the lock files. A holder that is not this launch's ancestor: refused with
    one line naming it (exit 2, nothing started); two defaults in one process: two ids."""
    hold = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from imdrive_ros.cli.options import DEFAULT_DOMAINS, lock_domain\n"
            "for d in reversed(DEFAULT_DOMAINS):\n"
            "    if lock_domain(d, 'imdrive launch --scenario S9') is not None: break\n"
            "print(d, flush=True)\n"
            "time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        d = int(hold.stdout.readline())
        out = subprocess.run(
            [sys.executable, "-m", "imdrive_ros.cli", "launch", "--domain-id", str(d)],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=tmp_path,
        )
        assert out.returncode == 2, out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and f"--domain-id = {d} is held by another run" in lines[0]
        assert f"pid {hold.pid}: imdrive launch --scenario S9" in lines[0], lines
        a, b = options.hold_domain("launch", None), options.hold_domain("launch", None)
        try:
            assert a[0] != b[0] and a[0] != d and b[0] != d
            assert all(x in options.DEFAULT_DOMAINS for x in (a[0], b[0]))
        finally:
            os.close(a[1])
            os.close(b[1])
    finally:
        hold.kill()
        hold.wait()


def test_two_launches_in_one_domain_both_abort_naming_the_foreign_publisher(
    launch, short_run, ros_domain
):
    """The issue's reproduction: two ``imdrive launch --domain-id N`` at once (the test's
    domain, lent to both). Never both exit 0 with mixed runs: each aborts, naming a
    lock-step topic with 2 publishers."""
    scen, fast = short_run("net_mix", 10.0)
    args = ("--scenario", scen, "--params", fast, "--single-process", "--timeout", 1.0)
    runs = [launch(*args, name=f"mix{i}") for i in range(2)]
    codes = [r.wait(timeout=120) for r in runs]
    texts = [r.text() for r in runs]
    assert codes == [1, 1], (codes, [t[-2000:] for t in texts])
    for t in texts:
        assert "publishers where the network has 1" in t, t[-3000:]
        assert "Traceback" not in t
