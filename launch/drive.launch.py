"""The drive network on a real ROS 2 install: ``ros2 launch imdrive_ros drive.launch.py``.

    ros2 launch imdrive_ros drive.launch.py scenario:=S1 mode:=sensored \\
        params_file:=/path/to/params.yaml

One process per node (what ``ros2 run`` gives). The nodes end by themselves when the
scenario ends; a node that exits with an error shuts the launch down. On this machine
(no ros2 launch from PyPI) use ``imdrive launch``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

NODES = ("scenario", "plant", "inverter", "controller", "estimator")


def _on_exit(event, context):
    if event.returncode != 0:
        return [
            EmitEvent(
                event=Shutdown(
                    reason=f"node {event.action.name} exited with code {event.returncode}"
                )
            )
        ]
    return []


def generate_launch_description():
    args = [
        DeclareLaunchArgument(
            "scenario", default_value="S1", description="scenario id of config/scenarios or a file"
        ),
        DeclareLaunchArgument(
            "mode", default_value="sensorless", choices=["sensorless", "sensored"]
        ),
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution(
                [FindPackageShare("imdrive_ros"), "config", "seed_motor.yaml"]
            ),
            description="ROS 2 params file (overlaid on the seed motor defaults)",
        ),
    ]
    params = [
        LaunchConfiguration("params_file"),
        {"scenario": LaunchConfiguration("scenario"), "mode": LaunchConfiguration("mode")},
    ]
    nodes = [
        Node(package="imdrive_ros", executable=name, name=name, parameters=params, output="screen")
        for name in NODES
    ]
    return LaunchDescription(args + nodes + [RegisterEventHandler(OnProcessExit(on_exit=_on_exit))])
