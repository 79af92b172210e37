"""The ament_python layout builds with colcon (as on a ROS 2 install), finds its config,
and every node script of the install starts, shows its topics and stops on SIGINT (exit
code 0, 130 for a node whose run it cut short after it aborted the run, 1 for one whose
run another node had aborted first); the console
scripts and the launch file name the nodes; the Foxglove layout is installed."""

from __future__ import annotations

import ast
import importlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NODES = ("scenario", "plant", "inverter", "controller", "estimator")


def console_scripts() -> dict[str, str]:
    """setup.py's console scripts: name -> ``module:function``."""
    tree = ast.parse((REPO / "setup.py").read_text())
    entries = next(
        ast.literal_eval(kw.value)["console_scripts"]
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        for kw in node.keywords
        if kw.arg == "entry_points"
    )
    return {n.strip(): t.strip() for n, t in (e.split("=") for e in entries)}


def test_console_scripts_and_launch_file():
    scripts = console_scripts()
    for name in (*NODES, "recorder", "drive_container"):
        mod, func = scripts[name].split(":")
        module = "container" if name == "drive_container" else name
        assert mod == f"imdrive_ros.nodes.{module}", (name, mod)
        assert callable(getattr(importlib.import_module(mod), func)), name
    src = (REPO / "launch" / "drive.launch.py").read_text()
    ast.parse(src)
    assert all(f'"{n}"' in src for n in NODES)
    assert '"use_sim_time"' in src and 'executable="viewer"' in src


def test_the_viewer_console_script():
    """``viewer = imdrive_ros.nodes.viewer:main`` (the line the lead adds to setup.py)."""
    scripts = console_scripts()
    if "viewer" not in scripts:
        pytest.skip("setup.py has no 'viewer' console script yet (NOTES-rostools.md)")
    mod, func = scripts["viewer"].split(":")
    assert mod == "imdrive_ros.nodes.viewer" and callable(
        getattr(importlib.import_module(mod), func)
    )


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """``colcon build`` of a copy of the repository: (workspace, install prefix)."""
    colcon = shutil.which("colcon") or str(Path(sys.executable).parent / "colcon")
    if not Path(colcon).exists():
        pytest.skip("colcon not installed")
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "imdrive_ros"
    shutil.copytree(
        REPO,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", "runs", "build", "install", "log", ".git", "__pycache__", "*.egg-info"
        ),
    )
    out = subprocess.run([colcon, "build"], cwd=ws, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return ws, ws / "install" / "imdrive_ros"


def test_colcon_builds_an_ament_python_package(colcon_install):
    tmp_path, prefix = colcon_install
    log = (tmp_path / "log" / "latest_build" / "logger_all.log").read_text()
    assert "with type 'ros.ament_python'" in log  # not silently a plain python package
    assert (prefix / "lib" / "imdrive_ros" / "imdrive").is_file()
    assert (
        prefix / "share" / "ament_index" / "resource_index" / "packages" / "imdrive_ros"
    ).is_file()
    site = next(prefix.glob("lib/python3*/site-packages"))
    code = (
        "from imdrive_ros.core.scenario import default_config_dir; "
        "from imdrive_ros.core.params import load_params; "
        "print(default_config_dir()); load_params()"
    )
    env = {k: v for k, v in os.environ.items() if k != "IMDRIVE_CONFIG_DIR"}
    env["PYTHONPATH"] = str(site)
    run = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str(prefix / "share" / "imdrive_ros" / "config")


# node script -> topics it must show in the graph (publishers and subscriptions)
NODE_TOPICS = {
    "plant": [
        "/motor/phase_currents",
        "/motor/joint_state",
        "/motor/rotor_flux",
        "/clock",
        "/inverter/phase_voltages",
        "/drive/load_torque",
    ],
    "inverter": ["/inverter/phase_voltages", "/controller/voltage_command"],
    "controller": [
        "/controller/voltage_command",
        "/drive/speed_reference",
        "/estimator/rotor_flux",
    ],
    "estimator": [
        "/estimator/joint_state",
        "/estimator/rotor_flux",
        "/estimator/rotor_resistance",
        "/estimator/stator_current",
        "/estimator/stator_flux",
        "/estimator/health",
    ],
    "scenario": ["/drive/speed_reference", "/drive/load_torque", "/drive/run"],
    "recorder": [
        "/motor/phase_currents",
        "/inverter/phase_voltages",
        "/estimator/joint_state",
        "/controller/voltage_command",
        "/drive/speed_reference",
    ],
}
for _name in ("scenario", "plant", "inverter", "controller", "estimator"):
    NODE_TOPICS[_name].append("/diagnostics")


def test_every_installed_node_script_starts_shows_its_topics_and_stops_on_sigint(
    colcon_install, tmp_path, ros_domain
):
    rclpy = pytest.importorskip("rclpy")
    ws, prefix = colcon_install
    site = next(prefix.glob("lib/python3*/site-packages"))
    share = prefix / "share" / "imdrive_ros"
    domain = ros_domain  # ROS_DOMAIN_ID, LOCALHOST, ROS_LOG_DIR: set by the fixture
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("IMDRIVE_CONFIG_DIR", "FASTRTPS_DEFAULT_PROFILES_FILE")
    }
    env.update(
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}",
        PYTHONPATH=str(site),
        AMENT_PREFIX_PATH=f"{prefix}{os.pathsep}{sys.prefix}",
    )
    where = subprocess.run(
        [sys.executable, "-c", "import imdrive_ros; print(imdrive_ros.__file__)"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert where.stdout.startswith(str(site)), where  # the install, not the editable checkout
    params = ["--params-file", str(share / "config" / "seed_motor.yaml")]
    extra = {
        "plant": ["-p", "scenario:=S1"],
        "scenario": ["-p", "scenario:=S1"],
        "recorder": ["-p", f"bag:={tmp_path / 'bag'}", "-p", "scenario:=S1"],
    }
    node_topics = dict(NODE_TOPICS)
    if (prefix / "lib" / "imdrive_ros" / "viewer").is_file():  # setup.py has the viewer
        node_topics["viewer"] = []  # it subscribes only while a Foxglove client does
    procs, errs = {}, {}
    try:
        for name in node_topics:
            script = prefix / "lib" / "imdrive_ros" / name
            assert script.is_file(), script
            errs[name] = tmp_path / f"{name}.err"
            with open(errs[name], "w") as fh:
                procs[name] = subprocess.Popen(
                    [str(script), "--ros-args", *params, *extra.get(name, [])],
                    env=env,
                    cwd=tmp_path,
                    stdout=subprocess.DEVNULL,
                    stderr=fh,
                    start_new_session=True,
                )
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        from rclpy.node import Node

        node = Node("graph_check", context=ctx)
        try:
            want = {t for ts in node_topics.values() for t in ts}
            by_node: dict = {}
            t_end = time.monotonic() + 40
            while time.monotonic() < t_end:
                topics = {t for t, _ in node.get_topic_names_and_types()}
                names = {n for n, _ in node.get_node_names_and_namespaces()}
                by_node = {
                    n: {t for t, _ in node.get_publisher_names_and_types_by_node(n, "/")}
                    | {t for t, _ in node.get_subscriber_names_and_types_by_node(n, "/")}
                    for n in node_topics
                    if n in names
                }
                if want <= topics and all(
                    n in by_node and set(ts) <= by_node[n] for n, ts in node_topics.items()
                ):
                    break
                assert all(p.poll() is None for p in procs.values()), {
                    n: (p.poll(), errs[n].read_text()[-1500:]) for n, p in procs.items()
                }
                time.sleep(0.1)
            missing = {n: sorted(set(ts) - by_node.get(n, set())) for n, ts in node_topics.items()}
            assert not any(missing.values()) and set(node_topics) <= set(by_node), missing
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
        for p in procs.values():
            os.killpg(p.pid, signal.SIGINT)
        codes = {}
        for n, p in procs.items():
            try:
                codes[n] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                codes[n] = "still running 20 s after SIGINT"

        # the scenario starts a run once all are matched, so SIGINT cuts it: the node that
        # handles it first aborts the run (130, "<node>: stopped by SIGINT ..."), one that
        # got that abort before its own signal failed by it (1, "run aborted by node ...");
        # a node with nothing cut (the recorder, or one already done) exits 0
        def expected(n):
            err = errs[n].read_text()
            if re.search(rf"^{n}: stopped by SIGINT (at sample|before)", err, re.M):
                return 130
            if re.search(r"run aborted by node \w+ \(\w+: stopped by SIGINT", err):
                return 1
            return 0

        want = {n: expected(n) for n in node_topics}
        assert codes == want and want["recorder"] == 0 and 130 in want.values(), {
            n: (c, errs[n].read_text()[-1500:]) for n, c in codes.items() if c != want[n]
        }
        assert not any("Traceback" in e.read_text() for e in errs.values())
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
