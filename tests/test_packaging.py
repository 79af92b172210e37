"""The ament_python layout builds with colcon (as on a ROS 2 install) and finds its config."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_colcon_builds_an_ament_python_package(tmp_path):
    colcon = shutil.which("colcon") or str(Path(sys.executable).parent / "colcon")
    if not Path(colcon).exists():
        pytest.skip("colcon not installed")
    src = tmp_path / "src" / "imdrive_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".venv", "runs", "build", "install", "log", ".git", "__pycache__", "*.egg-info"))
    out = subprocess.run([colcon, "build"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    log = (tmp_path / "log" / "latest_build" / "logger_all.log").read_text()
    assert "with type 'ros.ament_python'" in log     # not silently a plain python package
    prefix = tmp_path / "install" / "imdrive_ros"
    assert (prefix / "lib" / "imdrive_ros" / "imdrive").is_file()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "imdrive_ros").is_file()
    site = next(prefix.glob("lib/python3*/site-packages"))
    code = ("from imdrive_ros.core.scenario import default_config_dir; "
            "from imdrive_ros.core.params import load_params; "
            "print(default_config_dir()); load_params()")
    env = {k: v for k, v in os.environ.items() if k != "IMDRIVE_CONFIG_DIR"}
    env["PYTHONPATH"] = str(site)
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == str(prefix / "share" / "imdrive_ros" / "config")
