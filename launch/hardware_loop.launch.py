"""
The hardware loop: ``driver`` + ``controller`` + ``reference``.

``ros2 launch pma_epsmc hardware_loop.launch.py driver_params:=/path/to/my_rig.yaml``:
the driver's backend, wiring and limits come from ``driver_params`` (default: the
shipped ``config/driver.yaml``, whose backend is the serial rig's emulator; copy
it and set ``backend`` and its group for a real rig).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "pma_epsmc"


def generate_launch_description() -> LaunchDescription:
    """Start driver, controller and reference on the default (relative) topic names."""
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])
    return LaunchDescription([
        DeclareLaunchArgument(
            "driver_params", default_value=PathJoinSubstitution([config, "driver.yaml"]),
            description="parameter file of the driver (backend, wiring, limits)"),
        DeclareLaunchArgument(
            "controller", default_value="epsmc",
            description="control law: epsmc, psmc, smc, pid or fuzzy"),
        Node(package=PACKAGE, executable="driver", name="driver", output="screen",
             parameters=[LaunchConfiguration("driver_params")]),
        Node(package=PACKAGE, executable="controller", name="controller", output="screen",
             parameters=[PathJoinSubstitution([config, "controller.yaml"]),
                         {"controller": LaunchConfiguration("controller")}]),
        Node(package=PACKAGE, executable="reference", name="reference", output="screen",
             parameters=[PathJoinSubstitution([config, "reference.yaml"])]),
    ])
