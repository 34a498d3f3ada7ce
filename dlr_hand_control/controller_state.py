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

from typing import TYPE_CHECKING, Any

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
