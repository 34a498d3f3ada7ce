"""Encoding of ``/hand/controller/state`` (a ``sensor_msgs/JointState``), ROS-free.

There is no standard message for a per-joint controller state with these fields, and
``control_msgs`` is not available here, so the state travels as a JointState whose ``name``
entries are ``<joint>/<field>`` for every joint (joint-major) and field in :data:`FIELDS`, all
values in ``position``; ``velocity`` and ``effort`` stay empty. Fields and units:

* ``mode`` -- 0.0 free motion (sliding mode position control), 1.0 contact (impedance),
* ``theta_d`` -- θ_d, the joint reference [rad],
* ``theta_dot_d`` -- dθ_d/dt [rad/s],
* ``tau_d`` -- τ_d of eq. (21) [N·m],
* ``s`` -- the sliding surface s = c1·e1 + c2·e2 + e3 [motor rad/s²],
* ``u`` -- the commanded motor current [A].
"""

from __future__ import annotations

from enum import IntEnum
from functools import lru_cache
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

FIELDS: tuple[str, ...] = ('mode', 'theta_d', 'theta_dot_d', 'tau_d', 's', 'u')


def state_names(joints: Sequence[str]) -> list[str]:
    """The ``name`` list of the message for ``joints`` (joint-major)."""
    return [f'{joint}/{field}' for joint in joints for field in FIELDS]


def pack_state(
    mode: Sequence[float] | FloatArray,
    theta_d_rad: Sequence[float] | FloatArray,
    theta_dot_d_rad_s: Sequence[float] | FloatArray,
    tau_d_nm: Sequence[float] | FloatArray,
    surface: Sequence[float] | FloatArray,
    current_a: Sequence[float] | FloatArray,
) -> FloatArray:
    """The ``position`` values, joint-major, matching :func:`state_names`."""
    columns = np.column_stack([np.asarray(column, dtype=np.float64) for column in
                               (mode, theta_d_rad, theta_dot_d_rad_s, tau_d_nm, surface,
                                current_a)])
    values: FloatArray = columns.reshape(-1)
    return values


def decode_state(names: Sequence[str], values: Sequence[float]) -> dict[str, dict[str, float]]:
    """``{joint: {field: value}}`` from one message; unknown entries are skipped.

    Raises:
        ValueError: if names and values differ in length.
    """
    if len(names) != len(values):
        msg = f'controller state has {len(names)} names but {len(values)} values'
        raise ValueError(msg)
    decoded: dict[str, dict[str, float]] = {}
    for name, value in zip(names, values, strict=True):
        joint, _, field = name.rpartition('/')
        if joint and field in FIELDS:
            decoded.setdefault(joint, {})[field] = float(value)
    return decoded


class EncodedMode(IntEnum):
    """The values of the ``mode`` field."""

    FREE = 0
    CONTACT = 1


class ControllerStateRows(NamedTuple):
    """Many decoded messages with the same names; arrays are ``(messages, joints)``."""

    joints: tuple[str, ...]
    mode: np.ndarray
    """:class:`EncodedMode` values as int8 (0 free, 1 contact)."""
    theta_d_rad: np.ndarray
    theta_dot_d_rad_s: np.ndarray
    tau_d_nm: np.ndarray
    s: np.ndarray
    u_a: np.ndarray


@lru_cache(maxsize=64)
def layout(names: tuple[str, ...]) -> tuple[tuple[str, ...], np.ndarray]:
    """Joints (in message order) and the ``(joints, 6)`` index of each field in ``position``.

    Raises:
        ValueError: A name is not ``<joint>/<field>`` with a known field, a field is given
            twice, or a joint lacks one of the six fields.
    """
    joints: dict[str, dict[str, int]] = {}
    for index, name in enumerate(names):
        joint, sep, field = name.rpartition('/')
        if not sep or not joint or field not in FIELDS:
            msg = (f'controller state name {name!r} is not <joint>/<field> with field in '
                   f'{", ".join(FIELDS)}')
            raise ValueError(msg)
        fields = joints.setdefault(joint, {})
        if field in fields:
            msg = f'controller state names {joint}/{field} twice'
            raise ValueError(msg)
        fields[field] = index
    order = tuple(joints)
    table = np.empty((len(order), len(FIELDS)), dtype=np.int64)
    for row, joint in enumerate(order):
        missing = [f for f in FIELDS if f not in joints[joint]]
        if missing:
            msg = f'controller state for {joint} lacks {", ".join(missing)}'
            raise ValueError(msg)
        table[row] = [joints[joint][f] for f in FIELDS]
    return order, table


def decode_rows(names: Sequence[str], values: Any) -> ControllerStateRows:
    """Decode many messages sharing ``names`` at once; ``values`` is ``(messages, len(names))``.

    Used by the analysis on whole recordings (no per-message Python).

    Raises:
        ValueError: Malformed names (see :func:`layout`) or a shape mismatch.
    """
    array = np.asarray(values, dtype=np.float64)
    key = tuple(names)
    if array.ndim != 2 or array.shape[1] != len(key):
        msg = f'controller state values of shape {array.shape} for {len(key)} names'
        raise ValueError(msg)
    joints, table = layout(key)
    picked = array[:, table]  # (messages, joints, 6)
    return ControllerStateRows(
        joints=joints,
        mode=np.rint(picked[:, :, 0]).astype(np.int8),
        theta_d_rad=picked[:, :, 1],
        theta_dot_d_rad_s=picked[:, :, 2],
        tau_d_nm=picked[:, :, 3],
        s=picked[:, :, 4],
        u_a=picked[:, :, 5],
    )
