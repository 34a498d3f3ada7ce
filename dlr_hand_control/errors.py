"""Errors of the control package (:mod:`dlr_hand_control`)."""

from __future__ import annotations


class ControlError(Exception):
    """Base class of every error raised by the controller core and its tools."""


class DesignError(ControlError, ValueError):
    """A controller design violates a condition of the paper (e.g. (17) or (18))."""


class ConfigError(ControlError, ValueError):
    """A controller parameter or file is missing, mistyped or out of range."""


class FastLoopUnavailableError(ControlError):
    """The compiled offline loop cannot reproduce the reference for a run (message says why)."""
