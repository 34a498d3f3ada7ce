"""The parallel observer of section 5 / Fig. 6: which law drives each joint.

Exactly one mode is active per joint:

* FREE → CONTACT as soon as the contact torque ``|τ̂|`` exceeds τ_th (the switch to contact is
  decided by the torque alone, as in the paper). τ̂ is the sensor torque minus the link's
  inertial torque ``J_link·θ̈``, so the impacts of crossing the backlash in free motion do not
  look like contact (gap fill).
* CONTACT → FREE only when ``|τ̂|`` has dropped below ``τ_th - hysteresis`` **and** the
  reference has moved away from the contact: ``σ·(θ_d - θ_c) < -margin`` where θ_c is the joint
  angle at the contact switch and σ the sign of the contact torque then (the events i, i-1 of
  Fig. 6). It also releases when the joint has moved ``lost_contact_margin_rad`` beyond θ_c into
  the obstacle without feeling it (the object was taken away).
* No chattering: besides the hysteresis band, a mode is kept at least ``min_dwell_s`` before
  the next switch.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from dlr_hand_control.control.arrays import BoolArray, FloatArray, IntArray


class ControlMode(IntEnum):
    """Active control law of a joint."""

    FREE = 0      #: sliding mode position control
    CONTACT = 1   #: impedance torque control


@dataclass(frozen=True)
class ObserverSettingsArrays:
    """Observer thresholds of every joint (arrays of shape (n,))."""

    enabled: BoolArray
    threshold_nm: FloatArray
    release_nm: FloatArray            # τ_th - hysteresis
    min_dwell_s: FloatArray
    release_margin_rad: FloatArray
    lost_contact_margin_rad: FloatArray


class ObserverState(NamedTuple):
    """Per-joint observer memory."""

    mode: IntArray                 # ControlMode values
    time_in_mode_s: FloatArray
    contact_angle_rad: FloatArray  # θ_c, joint angle at the last FREE → CONTACT switch
    contact_sign: FloatArray       # σ: +1 pressing towards +θ, -1 towards -θ


class ObserverDecision(NamedTuple):
    """The new observer state and which joints switched this cycle."""

    state: ObserverState
    to_contact: BoolArray
    to_free: BoolArray


def initial_observer_state(settings: ObserverSettingsArrays, torque_nm: FloatArray,
                           joint_angle_rad: FloatArray) -> ObserverState:
    """Start in CONTACT where the torque already exceeds τ_th, else FREE."""
    touching = settings.enabled & (np.abs(torque_nm) > settings.threshold_nm)
    mode = np.where(touching, ControlMode.CONTACT, ControlMode.FREE).astype(np.int8)
    return ObserverState(
        mode=mode,
        # As if long in this mode, so that the first genuine event may switch at once.
        time_in_mode_s=np.asarray(settings.min_dwell_s, dtype=np.float64).copy(),
        contact_angle_rad=np.asarray(joint_angle_rad, dtype=np.float64).copy(),
        contact_sign=np.where(torque_nm < 0.0, -1.0, 1.0),
    )


def observe(
    settings: ObserverSettingsArrays,
    state: ObserverState,
    contact_torque_nm: FloatArray,
    target_rad: FloatArray,
    joint_angle_rad: FloatArray,
    dt_s: float,
) -> ObserverDecision:
    """One observer cycle for every joint.

    Args:
        settings: Thresholds, dwell and margins.
        state: Observer memory of the previous cycle.
        contact_torque_nm: τ̂, the torque attributed to contact [N·m].
        target_rad: θ_d of this cycle [rad].
        joint_angle_rad: θ, the PSD joint angle [rad].
        dt_s: Period [s].
    """
    magnitude = np.abs(contact_torque_nm)
    dwelt = state.time_in_mode_s + dt_s >= settings.min_dwell_s
    free = state.mode == ControlMode.FREE
    to_contact = settings.enabled & free & dwelt & (magnitude > settings.threshold_nm)
    sigma = state.contact_sign
    reference_left = sigma * (target_rad - state.contact_angle_rad) < -settings.release_margin_rad
    obstacle_gone = (sigma * (joint_angle_rad - state.contact_angle_rad)
                     > settings.lost_contact_margin_rad)
    to_free = (~free & dwelt & (magnitude < settings.release_nm)
               & (reference_left | obstacle_gone))
    # A disabled observer means position control only.
    to_free |= ~settings.enabled & ~free
    switched = to_contact | to_free
    mode = np.where(switched, 1 - state.mode, state.mode).astype(np.int8)
    new_state = ObserverState(
        mode=mode,
        time_in_mode_s=np.where(switched, 0.0, state.time_in_mode_s + dt_s),
        contact_angle_rad=np.where(to_contact, joint_angle_rad, state.contact_angle_rad),
        contact_sign=np.where(to_contact, np.where(contact_torque_nm < 0.0, -1.0, 1.0), sigma),
    )
    return ObserverDecision(new_state, to_contact, to_free)
