"""
One joint of a multi-joint stack, every node and topic under ``namespace``.

``ros2 launch pma_epsmc joint.launch.py namespace:=left_knee [use_sim:=false]``
starts the controller with the sim (``use_sim:=true``, default) or the driver
(``use_sim:=false``, ``driver_params`` as in hardware_loop.launch.py), and the
reference node unless ``with_reference:=false`` (when the stack sends
``<namespace>/reference`` or ``<namespace>/reference_trajectory`` itself).
Topics are relative, so they move under the namespace; ``/diagnostics`` stays
global for an aggregator.  Include this file once per joint.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "pma_epsmc"


def generate_launch_description() -> LaunchDescription:
    """Start the nodes of one joint under ``namespace``."""
    config = PathJoinSubstitution([FindPackageShare(PACKAGE), "config"])
    namespace = LaunchConfiguration("namespace")
    use_sim = LaunchConfiguration("use_sim")
    return LaunchDescription([
        DeclareLaunchArgument("namespace", description="namespace of this joint, e.g. left_knee"),
        DeclareLaunchArgument("use_sim", default_value="true",
                              description="true: simulated rig; false: the driver"),
        DeclareLaunchArgument("with_reference", default_value="true",
                              description="start the reference node for this joint"),
        DeclareLaunchArgument(
            "driver_params", default_value=PathJoinSubstitution([config, "driver.yaml"]),
            description="parameter file of the driver (use_sim:=false)"),
        DeclareLaunchArgument("controller", default_value="epsmc",
                              description="control law: epsmc, psmc, smc, pid or fuzzy"),
        Node(package=PACKAGE, executable="sim", name="sim", namespace=namespace,
             output="screen", condition=IfCondition(use_sim),
             parameters=[PathJoinSubstitution([config, "sim.yaml"])]),
        Node(package=PACKAGE, executable="driver", name="driver", namespace=namespace,
             output="screen", condition=UnlessCondition(use_sim),
             parameters=[LaunchConfiguration("driver_params")]),
        Node(package=PACKAGE, executable="controller", name="controller", namespace=namespace,
             output="screen",
             parameters=[PathJoinSubstitution([config, "controller.yaml"]),
                         {"controller": LaunchConfiguration("controller")}]),
        Node(package=PACKAGE, executable="reference", name="reference", namespace=namespace,
             output="screen", condition=IfCondition(LaunchConfiguration("with_reference")),
             parameters=[PathJoinSubstitution([config, "reference.yaml"])]),
    ])
