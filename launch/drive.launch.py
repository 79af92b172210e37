"""The drive network on a real ROS 2 install: ``ros2 launch imdrive_ros drive.launch.py``.

    ros2 launch imdrive_ros drive.launch.py scenario:=S1 mode:=sensored \\
        params_file:=/path/to/params.yaml [use_sim_time:=true] [view:=true view_port:=8765]

One process per node (what ``ros2 run`` gives). The nodes end by themselves when the
scenario ends; a drive node that exits with an error shuts the launch down (a node
stopped by a signal mid-run exits 128 + the signal after aborting the run for the
others). ``use_sim_time``: every node's clock follows the plant's ``/clock``. ``view``:
the ``viewer`` node serves the run to Foxglove (``ws://localhost:<view_port>``); it is
not a drive node: its exit stops nothing. On this machine (no ros2 launch from PyPI) use
``imdrive launch``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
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
        DeclareLaunchArgument(
            "use_sim_time",
            default_value="false",
            choices=["true", "false"],
            description="every node's clock follows /clock (the plant's sample time)",
        ),
        DeclareLaunchArgument(
            "view",
            default_value="false",
            choices=["true", "false"],
            description="start the viewer node (Foxglove WebSocket server)",
        ),
        DeclareLaunchArgument("view_port", default_value="8765", description="port of view"),
    ]
    sim_time = ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)
    params = [
        LaunchConfiguration("params_file"),
        {
            "scenario": LaunchConfiguration("scenario"),
            "mode": LaunchConfiguration("mode"),
            "use_sim_time": sim_time,
        },
    ]
    nodes = [
        Node(package="imdrive_ros", executable=name, name=name, parameters=params, output="screen")
        for name in NODES
    ]
    viewer = Node(
        package="imdrive_ros",
        executable="viewer",
        name="viewer",
        parameters=[
            {
                "port": ParameterValue(LaunchConfiguration("view_port"), value_type=int),
                "use_sim_time": sim_time,
            }
        ],
        output="screen",
        condition=IfCondition(LaunchConfiguration("view")),
    )
    stop_on_failure = [
        RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit)) for node in nodes
    ]
    return LaunchDescription(args + nodes + [viewer] + stop_on_failure)
