"""ros2 launch smc_stewart smc_stewart.launch.py [use_sim_time:=true] [backend:=sim|canopen]
[mode:=dual_stage] [params_file:=FILE]

The whole graph as separate processes, as ``smc-stewart launch`` starts it: bridge,
trajectory and six limb controllers. ``use_sim_time:=true`` is the lockstep mode (the bridge
owns /clock). For all nodes in one process use ``smc-stewart launch --composed`` (rclpy nodes
cannot be loaded into a C++ component container). On shutdown, launch signals every process
at once; the bridge holds all limbs in its shutdown path before it exits.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

N_LIMBS = 6


def generate_launch_description():
    use_sim_time = LaunchConfiguration('use_sim_time')
    backend = LaunchConfiguration('backend')
    mode = LaunchConfiguration('mode')
    params_file = LaunchConfiguration('params_file')
    has_params = PythonExpression(["'", params_file, "' != ''"])

    def params(extra):
        return [extra, {'use_sim_time': use_sim_time}]

    def node(executable, name, extra):
        # Two variants, with and without the user's parameter file, selected by a condition.
        return [
            Node(
                package='smc_stewart',
                executable=executable,
                name=name,
                output='screen',
                parameters=[params_file, *params(extra)],
                condition=IfCondition(has_params),
            ),
            Node(
                package='smc_stewart',
                executable=executable,
                name=name,
                output='screen',
                parameters=params(extra),
                condition=IfCondition(PythonExpression(['not ', has_params])),
            ),
        ]

    actions = [
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='lockstep simulated time owned by the bridge'),
        DeclareLaunchArgument('backend', default_value='sim', description='sim or canopen'),
        DeclareLaunchArgument('mode', default_value='dual_stage',
                              description='limb controller mode'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='ROS 2 parameter YAML overriding the defaults'),
    ]  # fmt: skip
    actions += node('bridge', 'bridge', {'backend': backend})
    actions += node('trajectory', 'trajectory', {})
    for limb in range(1, N_LIMBS + 1):
        actions += node('limb_controller', f'limb_controller_{limb}', {'limb': limb, 'mode': mode})
    return LaunchDescription(actions)
