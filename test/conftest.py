"""Fixtures shared by the test modules (see ros_helpers.py for the ROS process harness)."""

from __future__ import annotations

from ros_helpers import module_ros_harness, ros_harness

__all__ = ['module_ros_harness', 'ros_harness']
