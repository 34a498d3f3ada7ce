"""Errors of the bag core (``dlr_hand_control.bag``)."""

from __future__ import annotations


class BagError(Exception):
    """Base of every error raised by the bag core."""


class BagMissingError(BagError):
    """The bag directory or file does not exist."""


class BagExistsError(BagError):
    """The output target exists already; bags are never overwritten."""


class BagCorruptError(BagError):
    """The bag is unreadable as it stands (truncated, no metadata, bad records)."""


class BagWriteError(BagError):
    """Writing failed (unwritable target, disk full, writer already closed)."""


class MessageDefinitionError(BagError):
    """No message definition (ros2msg text) could be found for a message type."""
