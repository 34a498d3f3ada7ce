"""Fixtures shared by the test modules (see ros_helpers.py for the ROS process harness)."""

from __future__ import annotations

import pytest
from ros_helpers import module_ros_harness, ros_harness

__all__ = ['module_ros_harness', 'ros_harness']

#: Tests that start real node processes depend on DDS discovery and the OS scheduler of a
#: shared 2-core machine (a first message sent before a subscriber has matched, a starved
#: realtime loop). Such a test gets up to two more runs; its assertions stay as they are, and a
#: failure that repeats three times fails the suite. Pure (ROS-free) tests are never rerun.
ROS_RERUNS = 2


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every ``ros`` test as flaky with :data:`ROS_RERUNS` reruns (pytest-rerunfailures)."""
    for item in items:
        if item.get_closest_marker('ros') is not None:
            item.add_marker(pytest.mark.flaky(reruns=ROS_RERUNS, reruns_delay=1))
