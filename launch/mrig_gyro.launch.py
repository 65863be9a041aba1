"""One virtual rate-integrating gyro (node ``mrig_gyro``), the Python twin of mrig_gyro.launch.xml.

    ros2 launch mrig_sim mrig_gyro.launch.py namespace:=robot1 publish_rate:=500.0

Arguments: ``params_file``, ``namespace``, ``use_sim_time``, ``publish_rate``, ``recording``,
``recording_path`` (README, section "Launch files"). The argument parameters follow the params
file, so they win. Not run here (no ``launch`` package on this machine);
test/test_launch_files.py compiles it and checks every launch/launch_ros name it imports.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

#: (name, default, description) of every launch argument; the same as in the XML file
ARGUMENTS = (
    ("params_file", PathJoinSubstitution([FindPackageShare("mrig_sim"), "config", "default.yaml"]),
     "ROS 2 params file of the gyro (default: every parameter at its default)"),
    ("namespace", "", "namespace of the node and its topics ('' = root: /imu, /resonator/...)"),
    ("use_sim_time", "false", "follow /clock instead of the wall clock"),
    ("publish_rate", "200.0", "Imu output and integration rate [Hz], 1 to 5000"),
    ("recording", "false", "record a rosbag2 (MCAP) bag of everything the node publishes"),
    ("recording_path", "", "bag directory ('' = mrig_gyro_TIME in the working directory)"),
)


def generate_launch_description() -> LaunchDescription:
    """The launch description: the arguments and the one node."""
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, default, text in ARGUMENTS]
    node = Node(
        package="mrig_sim",
        executable="mrig_gyro_node",
        name="mrig_gyro",
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        parameters=[
            LaunchConfiguration("params_file"),
            {
                "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"),
                                               value_type=bool),
                "publish_rate": ParameterValue(LaunchConfiguration("publish_rate"),
                                               value_type=float),
                "recording.enabled": ParameterValue(LaunchConfiguration("recording"),
                                                    value_type=bool),
                "recording.path": ParameterValue(LaunchConfiguration("recording_path"),
                                                 value_type=str),
            },
        ],
    )
    return LaunchDescription([*arguments, node])
