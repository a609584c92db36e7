"""
The simulated loop: ``sim`` + ``controller`` + ``reference`` with the shipped parameter files.

``ros2 launch pma_epsmc sim_loop.launch.py [controller:=pid]``: the same loop as
``pma-epsmc demo`` (which runs it without ros2launch and records it).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "pma_epsmc"


def generate_launch_description() -> LaunchDescription:
    """Start sim, controller and reference on the default (relative) topic names."""
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])
    controller = LaunchConfiguration("controller")
    return LaunchDescription([
        DeclareLaunchArgument(
            "controller", default_value="epsmc",
            description="control law: epsmc, psmc, smc, pid or fuzzy"),
        Node(package=PACKAGE, executable="sim", name="sim", output="screen",
             parameters=[PathJoinSubstitution([config, "sim.yaml"])]),
        Node(package=PACKAGE, executable="controller", name="controller", output="screen",
             parameters=[PathJoinSubstitution([config, "controller.yaml"]),
                         {"controller": controller}]),
        Node(package=PACKAGE, executable="reference", name="reference", output="screen",
             parameters=[PathJoinSubstitution([config, "reference.yaml"])]),
    ])
