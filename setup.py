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
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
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
            'simulate = unicycle_abc_ros.cli.scripts:simulate',
            'controller = unicycle_abc_ros.cli.scripts:controller',
            'managed_controller = unicycle_abc_ros.cli.scripts:managed_controller',
            'plant = unicycle_abc_ros.cli.scripts:plant',
            'reference = unicycle_abc_ros.cli.scripts:reference',
            'recorder = unicycle_abc_ros.cli.scripts:recorder',
            'player = unicycle_abc_ros.cli.scripts:player',
            'analyze = unicycle_abc_ros.cli.scripts:analyze',
            'replay = unicycle_abc_ros.cli.scripts:replay',
            'recover = unicycle_abc_ros.cli.scripts:recover',
            'demo = unicycle_abc_ros.cli.scripts:demo',
            'fault_injector = unicycle_abc_ros.cli.scripts:fault_injector',
            'target_sensor = unicycle_abc_ros.cli.scripts:target_sensor',
            'robustness = unicycle_abc_ros.cli.scripts:robustness',
            'tune = unicycle_abc_ros.cli.scripts:tune',
        ],
    },
)
