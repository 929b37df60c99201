"""The simulated closed loop: plant, reference and controller (and the recorder with record:=true).

    ros2 launch unicycle_abc_ros sim.launch.py [scenario:=paper] [base:=turtlebot3_burger] [law:=kanayama]
        [namespace:=robot1] [params_file:=my.yaml] [use_sim_time:=true] [record:=true] [log_level:=info]

The nodes get exactly the parameters that ``demo`` gives them for that scenario, base and law
(unicycle_abc_ros.ros.launch_support builds both from the scenario files); ``params_file`` then
goes to every node of the loop, after them, so that its values win (sections by node name, e.g.
``/**/controller:``, or ``/**:`` for all). Ctrl-C ends every process with exit code 0.
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = {
    'namespace': ('', 'namespace of every node and topic, e.g. robot1'),
    'scenario': ('', "scenario name (config/scenario_<name>.yaml) or path; default: paper, or the base's own"),
    'base': ('', 'base profile of the simulated plant (config/base_<name>.yaml), e.g. turtlebot3_burger'),
    'law': ('', "control law (adaptive, adaptive_unguarded, kanayama, paper_printed); default: the scenario's"),
    'params_file': ('', 'a parameter file for the loop nodes, applied after the scenario (its values win)'),
    'use_sim_time': ('true', 'true: lockstep simulated time, the plant is the clock master; false: wall clock'),
    'record': ('false', 'true: also run the recorder (rosbag2/MCAP under record_dir)'),
    'record_dir': ('bags', 'where the recorder creates its run_<time> bag'),
    'log_level': ('info', 'log level of every node'),
}


def _nodes(context):
    from unicycle_abc_ros.ros.launch_support import PACKAGE, sim_nodes, truthy

    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    record = truthy(arg['record'])
    nodes = sim_nodes(
        scenario=arg['scenario'],
        base=arg['base'],
        law=arg['law'],
        use_sim_time=truthy(arg['use_sim_time']),
        record_dir=arg['record_dir'] if record else None,
    )
    user = [arg['params_file']] if arg['params_file'] else []
    return [
        Node(
            package=PACKAGE,
            executable=node.executable,
            name=node.executable,
            namespace=arg['namespace'],
            arguments=node.arguments,
            parameters=[node.parameters, *(user if node.executable != 'recorder' else [])],
            ros_arguments=['--log-level', arg['log_level']],
            output='screen',
        )
        for node in nodes
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=_nodes)]
    )
