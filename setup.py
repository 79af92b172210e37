"""Build script for both pip (``pip install -e .``) and colcon (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "imdrive_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    package_data={package_name + ".nodes": ["fastdds.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        (
            "share/" + package_name + "/config/scenarios",
            glob("config/scenarios/*.yaml") + ["config/scenarios/README.md"],
        ),
        ("share/" + package_name + "/config/foxglove", glob("config/foxglove/*.json")),
        (
            "share/" + package_name + "/config/sweeps",
            glob("config/sweeps/*.yaml") + ["config/sweeps/README.md"],
        ),
    ],
    install_requires=["setuptools", "numpy", "pyyaml", "mcap", "rosbags", "matplotlib"],
    extras_require={
        "ros": [
            "ros-jazzy-rclpy",
            "ros-jazzy-rmw-fastrtps-cpp",
            "ros-jazzy-common-interfaces",
            "ros-jazzy-rosgraph-msgs",
        ],
        "test": ["pytest", "mcap-ros2-support"],
    },
    zip_safe=True,
    maintainer="imdrive_ros developers",
    maintainer_email="imdrive-dev@example.com",
    description="Sensorless induction-motor drive (DSFOC + ASMO) as a ROS 2 node network",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "imdrive = imdrive_ros.cli:main",
            "recorder = imdrive_ros.nodes.recorder:main",
            "plant = imdrive_ros.nodes.plant:main",
            "inverter = imdrive_ros.nodes.inverter:main",
            "controller = imdrive_ros.nodes.controller:main",
            "estimator = imdrive_ros.nodes.estimator:main",
            "scenario = imdrive_ros.nodes.scenario:main",
            "live = imdrive_ros.nodes.live:main",
            "drive_container = imdrive_ros.nodes.container:main",
            "player = imdrive_ros.cli.replay:player_main",
            "viewer = imdrive_ros.nodes.viewer:main",
        ],
    },
)
