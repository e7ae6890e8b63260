"""ament_python package definition of smc_stewart (colcon build, ros2 run, pip install)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smc_stewart'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/presets', glob('config/presets/*.yaml')),
        (f'share/{PACKAGE}/eds', glob('smc_stewart/hardware/eds/*.eds')),
    ],
    # The CANopen object dictionaries of the drive simulator travel with the package too.
    package_data={'smc_stewart.hardware': ['eds/*.eds']},
    install_requires=['setuptools'],
    # MuJoCo is needed only by `smc-stewart verify-kinematics` (the independent check).
    extras_require={'mujoco': ['mujoco']},
    zip_safe=True,
    maintainer='smc_stewart developers',
    maintainer_email='smc-stewart@example.org',
    description=(
        'Discrete-time sliding-mode control with sliding-mode disturbance observers for a '
        'dual-stage (ball-screw + piezo) 6-dof Stewart platform.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            # ROS executables (ros2 run smc_stewart <name>), installed to lib/smc_stewart.
            'trajectory = smc_stewart.nodes.trajectory:main',
            'limb_controller = smc_stewart.nodes.limb_controller:main',
            'bridge = smc_stewart.nodes.bridge:main',
            # The whole graph in one process with intra-process delivery (real time).
            'composed = smc_stewart.nodes.composed:main',
            'recorder = smc_stewart.nodes.recorder:main',
            'player = smc_stewart.nodes.player:main',
            'send_pose = smc_stewart.nodes.send_pose:main',
            # The umbrella command line.
            'smc-stewart = smc_stewart.cli:main',
        ],
    },
)
