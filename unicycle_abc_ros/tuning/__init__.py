"""The ``tune`` command: gains for a base and a trajectory (CMA-ES over the batched simulator).

The search itself is :mod:`unicycle_abc_ros.sim.tune` (numpy + cma, no ROS). This package is the
CLI: it reads the gain ranges from :mod:`unicycle_abc_ros.parameters` (descriptor data only,
no rclpy), and writes the controller parameter file, figures and a report.
"""

from __future__ import annotations

__all__: list[str] = []
