"""Validation of settings dataclasses against the parameter table."""

from __future__ import annotations

import dataclasses
from typing import Any

from dlr_hand_control.control.specs import SPECS_BY_KEY, check_value


def validate_fields(instance: Any, prefix: str) -> None:
    """Check every field of a settings dataclass whose key ``prefix.field`` is in the table.

    Interval-valued fields (dataclasses with ``lower``/``upper``) are checked as pairs.

    Raises:
        ConfigError: naming the first offending key and the rule it breaks.
    """
    for field in dataclasses.fields(instance):
        key = f'{prefix}.{field.name}' if prefix else field.name
        if key not in SPECS_BY_KEY:
            continue
        value = getattr(instance, field.name)
        if dataclasses.is_dataclass(value) and hasattr(value, 'lower'):
            value = (getattr(value, 'lower'), getattr(value, 'upper'))  # noqa: B009
        check_value(key, value)
