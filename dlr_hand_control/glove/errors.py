"""Errors of the glove teleoperation path (profiles, calibration, mapping, files, parameters)."""

from __future__ import annotations


class GloveError(ValueError):
    """A glove profile, calibration, mapping, file or parameter is invalid.

    Subclasses :class:`ValueError` so that :func:`dlr_hand_control.ros_common.run_node` turns it
    into one ``[FATAL]`` line and exit code 2 at node start.
    """


class GloveFileError(GloveError):
    """A glove file (profile, calibration YAML, glove CSV) is malformed; the message names the
    file and the place (line, key or column) and the rule that was broken."""
