"""The controller for a real base, plus the reference where wanted.

    ros2 launch unicycle_abc_ros controller.launch.py base:=turtlebot3_burger \\
        odom_topic:=/odom cmd_vel_topic:=/diff_drive_controller/cmd_vel [reference:=false] [managed:=true]

``base`` sets the controller's ``limits.*``, ``geometry.*`` and speed limiter (``linear_limiter.*``,
``angular_limiter.*``, which shape its command) from that base profile (what ``tune --base`` uses), after ``params_file`` (default: the installed config/controller.yaml);
``stamped`` (default true) publishes TwistStamped, as Jazzy's diff_drive_controller requires.
The reference is the one demo would run for that base (its scenario_<base>_circle, if any), on
the wall clock, and starts when the controller has subscribed. ``managed:=true`` starts the
lifecycle controller (``managed_controller``) unconfigured, for Nav2's lifecycle_manager or
``ros2 lifecycle set``; ``autostart:=true`` configures and activates it from here.
"""

import lifecycle_msgs.msg
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessStart
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState

from launch import LaunchDescription

ARGUMENTS = {
    'namespace': ('', 'namespace of the nodes and their relative topics'),
    'params_file': ('', 'controller parameter file; default: the installed config/controller.yaml'),
    'base': (
        '',
        'base profile (config/base_<name>.yaml) whose limits, speed limiter and geometry the controller takes',
    ),
    'odom_topic': ('odom', "the base's odometry (remap of odom)"),
    'cmd_vel_topic': ('cmd_vel', "the base's velocity command topic (remap of cmd_vel)"),
    'stamped': ('true', 'publish TwistStamped (Jazzy diff_drive_controller); false: Twist'),
    'reference': ('true', 'also start the reference node'),
    'scenario': ('', "scenario whose reference to publish; default: the base's own, else paper"),
    'managed': ('false', 'true: the lifecycle controller (managed_controller), left unconfigured'),
    'autostart': ('false', 'with managed:=true: configure and activate it at once'),
    'use_sim_time': ('false', 'use /clock (a simulator or a bag player publishes it)'),
    'log_level': ('info', 'log level of the nodes'),
}


def _nodes(context):
    from unicycle_abc_ros.paths import config_file
    from unicycle_abc_ros.ros.launch_support import PACKAGE, controller_nodes, truthy

    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    overrides, reference = controller_nodes(
        base=arg['base'],
        scenario=arg['scenario'],
        with_reference=truthy(arg['reference']),
        stamped=truthy(arg['stamped']),
        use_sim_time=truthy(arg['use_sim_time']),
    )
    common = {'namespace': arg['namespace'], 'ros_arguments': ['--log-level', arg['log_level']], 'output': 'screen'}
    managed = truthy(arg['managed'])
    controller = (LifecycleNode if managed else Node)(
        package=PACKAGE,
        executable='managed_controller' if managed else 'controller',
        name='controller',
        parameters=[arg['params_file'] or str(config_file('controller.yaml')), overrides],
        remappings=[('odom', arg['odom_topic']), ('cmd_vel', arg['cmd_vel_topic'])],
        **common,
    )
    actions = [controller]
    if reference is not None:
        actions.append(
            Node(package=PACKAGE, executable='reference', name='reference', parameters=[reference.parameters], **common)
        )
    if managed and truthy(arg['autostart']):

        def change(transition):
            return EmitEvent(
                event=ChangeState(lifecycle_node_matcher=matches_action(controller), transition_id=transition)
            )

        actions += [
            RegisterEventHandler(OnProcessStart(target_action=controller, on_start=[change(lifecycle_msgs.msg.Transition.TRANSITION_CONFIGURE)])),
            RegisterEventHandler(OnStateTransition(
                target_lifecycle_node=controller, goal_state='inactive', start_state='configuring',
                entities=[change(lifecycle_msgs.msg.Transition.TRANSITION_ACTIVATE)],
            )),
        ]  # fmt: skip
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=text)
            for name, (default, text) in ARGUMENTS.items()
        ]
        + [OpaqueFunction(function=_nodes)]
    )
