"""Errors of the robustness sweep (:mod:`dlr_hand_control.sweep`)."""

from __future__ import annotations

from dlr_hand_control.errors import ControlError


class SweepError(ControlError, ValueError):
    """A sweep cannot be set up, run or resumed (bad option, mismatched results file, ...)."""


class ResultsFileError(SweepError):
    """A results file is unreadable, malformed or belongs to a different sweep."""
