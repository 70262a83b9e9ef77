"""Launch the DFPS-Nav local planner.

    ros2 launch dfps_nav local_planner.launch.py
    ros2 launch dfps_nav local_planner.launch.py namespace:=robot1 params_file:=/path/to/my.yaml \
        cmd_vel_topic:=/robot1/cmd_vel scan_topic:=/robot1/scan use_sim_time:=true

The node serves Nav2's `follow_path` action, so with `use_nav2_controller:=false` in the Nav2 bringup
(see launch_docs/README.md) bt_navigator drives the robot through it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("dfps_nav")
    default_params = os.path.join(share, "config", "local_planner.yaml")

    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    log_level = LaunchConfiguration("log_level")

    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="Namespace of the node"),
            DeclareLaunchArgument(
                "params_file", default_value=default_params, description="ROS 2 parameters YAML for the node"
            ),
            DeclareLaunchArgument("use_sim_time", default_value="false", description="Follow /clock"),
            DeclareLaunchArgument("scan_topic", default_value="scan", description="sensor_msgs/LaserScan input"),
            DeclareLaunchArgument("odom_topic", default_value="odom", description="nav_msgs/Odometry input"),
            DeclareLaunchArgument("plan_topic", default_value="plan", description="nav_msgs/Path (topic mode)"),
            DeclareLaunchArgument("cmd_vel_topic", default_value="cmd_vel", description="Velocity output"),
            DeclareLaunchArgument("log_level", default_value="info", description="RUST_LOG filter"),
            Node(
                package="dfps_nav",
                executable="local_planner",
                name="dfps_nav_local_planner",
                namespace=namespace,
                output="screen",
                # The node logs through the Rust `log` crate; RUST_LOG picks the level.
                additional_env={"RUST_LOG": log_level},
                parameters=[params_file, {"use_sim_time": use_sim_time}],
                remappings=[
                    ("scan", LaunchConfiguration("scan_topic")),
                    ("odom", LaunchConfiguration("odom_topic")),
                    ("plan", LaunchConfiguration("plan_topic")),
                    ("cmd_vel", LaunchConfiguration("cmd_vel_topic")),
                    # tf2 convention: /tf and /tf_static are global unless a namespaced robot remaps them.
                    ("/tf", "tf"),
                    ("/tf_static", "tf_static"),
                ],
            ),
        ]
    )
