"""Two gyros, /robot1 and /robot2, each with its own params file and bag (twin of the XML file).

    ros2 launch mrig_sim mrig_two_gyros.launch.py recording:=true

Includes mrig_gyro.launch.py once per robot inside a scoped GroupAction. Not run here.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

ROBOTS = ("robot1", "robot2")   # params file config/<robot>.yaml, bag <robot>_bag


def generate_launch_description() -> LaunchDescription:
    """The arguments shared by both gyros and one scoped include per robot."""
    share = FindPackageShare("mrig_sim")
    shared = ("publish_rate", "recording", "use_sim_time")
    actions = [
        DeclareLaunchArgument("publish_rate", default_value="200.0",
                              description="Imu output rate of both gyros [Hz]"),
        DeclareLaunchArgument("recording", default_value="false",
                              description="record one bag per gyro"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="both gyros follow /clock"),
    ]
    for robot in ROBOTS:
        arguments = {"namespace": robot,
                     "params_file": PathJoinSubstitution([share, "config", f"{robot}.yaml"]),
                     "recording_path": f"{robot}_bag"}
        arguments.update({name: LaunchConfiguration(name) for name in shared})
        include = IncludeLaunchDescription(
            PythonLaunchDescriptionSource(
                PathJoinSubstitution([share, "launch", "mrig_gyro.launch.py"])),
            launch_arguments=arguments.items())
        actions.append(GroupAction([include], scoped=True))
    return LaunchDescription(actions)
