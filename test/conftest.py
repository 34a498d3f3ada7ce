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


#: Why each rerun attempt failed (pytest-rerunfailures shows only that there was one): a flaky
#: ROS test in CI is diagnosed from this section of the log, not by re-running it by hand.
_RERUN_REASONS: list[tuple[str, list[str]]] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Keep the error lines of every attempt that is rerun."""
    if report.outcome == 'rerun':
        lines = report.longreprtext.splitlines()
        errors = [line for line in lines if line.startswith('E ')][:12] or lines[-12:]
        _RERUN_REASONS.append((report.nodeid, errors))


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """A 'rerun reasons' section: test id and the first error lines of each failed attempt."""
    if not _RERUN_REASONS:
        return
    terminalreporter.section('rerun reasons')
    for nodeid, errors in _RERUN_REASONS:
        terminalreporter.write_line(f'RERUN {nodeid}')
        for line in errors:
            terminalreporter.write_line(f'    {line[:300]}')
