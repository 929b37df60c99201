from glob import glob

from setuptools import find_packages, setup

package_name = 'unicycle_abc_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='unicycle_abc_ros developers',
    maintainer_email='dev@unicycle-abc-ros.invalid',
    description='Adaptive backstepping tracking control for a unicycle robot, with simulator, recorder and analysis.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'simulate = unicycle_abc_ros.sim.cli:main',
            'controller = unicycle_abc_ros.ros.controller_node:main',
            'plant = unicycle_abc_ros.ros.plant_node:main',
            'reference = unicycle_abc_ros.ros.reference_node:main',
            'recorder = unicycle_abc_ros.ros.recorder_node:main',
            'player = unicycle_abc_ros.ros.player_node:main',
            'analyze = unicycle_abc_ros.analysis.cli:main',
            'replay = unicycle_abc_ros.analysis.replay:main',
            'recover = unicycle_abc_ros.analysis.recover:main',
            'demo = unicycle_abc_ros.demo:main',
            'fault_injector = unicycle_abc_ros.ros.fault_injector_node:main',
        ],
    },
)
