"""unicycle_abc_ros: adaptive backstepping tracking control for a unicycle robot.

Subpackages, with dependencies pointing one way (``core <- sim <- ros``, ``core <- analysis``):

- :mod:`unicycle_abc_ros.core`: the paper's mathematics, numpy and stdlib only.
- :mod:`unicycle_abc_ros.sim`: the headless closed loop and the ``simulate`` CLI.
- :mod:`unicycle_abc_ros.analysis`: bag reading, metrics and figures.
- :mod:`unicycle_abc_ros.ros`: thin rclpy shells around the core.
"""

__version__ = '0.1.0'
