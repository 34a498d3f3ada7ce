"""Array types and small numpy helpers shared by the control laws."""

from __future__ import annotations

from typing import Any

import numpy as np

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]
IntArray = np.ndarray[Any, np.dtype[np.int8]]


def frozen(values: Any, count: int | None = None) -> FloatArray:
    """A read-only float64 copy of ``values``, broadcast to ``(count,)`` when given."""
    array = np.array(values, dtype=np.float64)
    if count is not None:
        array = np.broadcast_to(array, (count,)).copy()
    array.setflags(write=False)
    return array


def clip(values: Any, lower: Any, upper: Any) -> FloatArray:
    """``min(max(values, lower), upper)``; np.clip's dispatch costs more than the work here."""
    result: FloatArray = np.minimum(np.maximum(values, lower), upper)
    return result


def sign_or_saturation(surface: FloatArray, width: FloatArray) -> FloatArray:
    """``sgn(s)`` where ``width`` is 0, ``sat(s / width)`` where ``width`` > 0."""
    safe = np.where(width > 0.0, width, 1.0)
    saturated = clip(surface / safe, -1.0, 1.0)
    result: FloatArray = np.where(width > 0.0, saturated, np.sign(surface))
    return result


def low_pass_coefficient(dt_s: float, time_constant_s: FloatArray) -> FloatArray:
    """Weight of the new sample in an exact first-order low pass, ``1 - exp(-dt/T)``.

    A time constant of 0 gives 1 (no filtering).
    """
    safe = np.where(time_constant_s > 0.0, time_constant_s, 1.0)
    result: FloatArray = np.where(time_constant_s > 0.0, -np.expm1(-dt_s / safe), 1.0)
    return result
