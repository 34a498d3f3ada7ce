"""Errors of the simulation package."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error raised by :mod:`dlr_hand_sim`."""


class ConfigError(SimError, ValueError):
    """A parameter or configuration file is missing, mistyped or out of range."""
