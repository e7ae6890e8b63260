"""ros2 launch smc_stewart smc_stewart.launch.py [composed:=true|false] [use_sim_time:=true]
[backend:=sim|canopen] [mode:=dual_stage] [params_file:=FILE]

The whole graph as ``smc-stewart launch`` starts it: bridge, trajectory and six limb
controllers, by default in one process with intra-process delivery (the ``composed``
executable: rclpy nodes cannot be loaded into a C++ component container, so the package has
its own container), ``composed:=false`` one process per node (in real time with
``params_file:=.../config/presets/separate_processes.yaml``, the rate and gains such processes
hold on two cores). ``use_sim_time:=true`` is the lockstep mode
(the bridge owns /clock). On shutdown, launch signals every process at once; the bridge holds
all limbs in its shutdown path before it exits.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

# The installed package (ros2 launch runs this file from share/smc_stewart/launch/).
from smc_stewart.interfaces import LIMB_NUMBERS


def generate_launch_description():
    use_sim_time = LaunchConfiguration('use_sim_time')
    backend = LaunchConfiguration('backend')
    mode = LaunchConfiguration('mode')
    params_file = LaunchConfiguration('params_file')
    has_params = PythonExpression(["'", params_file, "' != ''"])

    def params(extra):
        return [extra, {'use_sim_time': use_sim_time}]

    composed = LaunchConfiguration('composed')

    def node(executable, name, extra, deployment):
        # Two variants, with and without the user's parameter file, selected by a condition;
        # each only in its deployment (composed or separate).
        def when(has):
            deployed = 'in' if deployment == 'composed' else 'not in'
            return IfCondition(
                PythonExpression(
                    ["'", composed, f"'.lower() {deployed} ('true', '1') and ",
                     '' if has else 'not ', has_params]
                )
            )  # fmt: skip

        kwargs = {} if name is None else {'name': name}
        return [
            Node(
                package='smc_stewart',
                executable=executable,
                output='screen',
                parameters=[params_file, *params(extra)],
                condition=when(True),
                **kwargs,
            ),
            Node(
                package='smc_stewart',
                executable=executable,
                output='screen',
                parameters=params(extra),
                condition=when(False),
                **kwargs,
            ),
        ]

    actions = [
        DeclareLaunchArgument('composed', default_value='true',
                              description='all nodes in one process (false: one per node)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='lockstep simulated time owned by the bridge'),
        DeclareLaunchArgument('backend', default_value='sim', description='sim or canopen'),
        DeclareLaunchArgument('mode', default_value='dual_stage',
                              description='limb controller mode'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='ROS 2 parameter YAML overriding the defaults'),
    ]  # fmt: skip
    # Composed: the parameters go to every node of the process (the bridge's backend, the
    # controllers' mode); each node takes the keys it declares.
    actions += node('composed', None, {'backend': backend, 'mode': mode}, 'composed')
    actions += node('bridge', 'bridge', {'backend': backend}, 'separate')
    actions += node('trajectory', 'trajectory', {}, 'separate')
    for limb in LIMB_NUMBERS:
        actions += node(
            'limb_controller', f'limb_controller_{limb}', {'limb': limb, 'mode': mode}, 'separate'
        )
    return LaunchDescription(actions)
