"""Every command-line entry point of the package.

:mod:`~unicycle_abc_ros.cli.scripts` is the table of console scripts that ``setup.py`` installs.
The commands that are not nodes live beside it (``simulate``, ``tune``, ``robustness``, ``analyze``,
``replay``, ``recover``): each parses its options and calls a ROS-free engine in
:mod:`unicycle_abc_ros.sim` or :mod:`unicycle_abc_ros.analysis`. A node's ``main`` stays beside its
node class in :mod:`unicycle_abc_ros.ros`, as in ros2/examples.
"""
