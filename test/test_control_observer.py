"""The parallel observer's state machine (section 5, Fig. 6): switching rules, hysteresis,
dwell, and no chattering when the torque hovers around τ_th."""

from __future__ import annotations

import numpy as np

from dlr_hand_control.control import ControlMode
from dlr_hand_control.control.observer import (
    ObserverSettingsArrays,
    initial_observer_state,
    observe,
)

TH = 0.0025          # τ_th of the paper, 2.5 N·mm
DT = 1e-3


def _settings(count: int = 1, *, dwell: float = 0.05, hysteresis: float = 0.0005,
              enabled: bool = True) -> ObserverSettingsArrays:
    return ObserverSettingsArrays(
        enabled=np.full(count, enabled), threshold_nm=np.full(count, TH),
        release_nm=np.full(count, TH - hysteresis), min_dwell_s=np.full(count, dwell),
        release_margin_rad=np.zeros(count), lost_contact_margin_rad=np.full(count, 0.035))


def _run(settings, torques, targets, angles):
    """Feed sequences (steps × joints); return the mode history (steps × joints)."""
    state = initial_observer_state(settings, np.zeros(torques.shape[1]), angles[0])
    modes = []
    for torque, target, angle in zip(torques, targets, angles, strict=True):
        state = observe(settings, state, torque, target, angle, DT).state
        modes.append(state.mode.copy())
    return np.array(modes)


def test_switches_to_contact_at_the_first_sample_above_the_threshold():
    torque = np.array([[0.0], [0.002], [0.0024], [0.0026], [0.004]])
    modes = _run(_settings(), torque, np.full((5, 1), 0.4), np.full((5, 1), 0.26))
    np.testing.assert_array_equal(modes[:, 0], [0, 0, 0, 1, 1])
    # Both signs: pressing towards -θ is contact too.
    modes = _run(_settings(), -torque, np.full((5, 1), 0.1), np.full((5, 1), 0.26))
    np.testing.assert_array_equal(modes[:, 0], [0, 0, 0, 1, 1])


def test_release_needs_low_torque_and_the_reference_moving_away_from_the_contact():
    steps = 400
    # Three joints pressing upwards (+θ) on an obstacle at 0.26 rad, contact from step 0.
    torque = np.full((steps, 3), 0.01)
    target = np.full((steps, 3), 0.30)
    angle = np.full((steps, 3), 0.26)
    # Joint 0: torque drops at 100, the reference stays inside the obstacle: stays in contact.
    torque[100:, 0] = 0.0
    # Joint 1: the reference leaves at 100 but the torque stays high: stays in contact.
    target[100:, 1] = 0.20
    # Joint 2: torque drops at 100, reference leaves at 200: releases at 200.
    torque[100:, 2] = 0.0
    target[200:, 2] = 0.20
    modes = _run(_settings(3), torque, target, angle)
    assert np.all(modes[1:, 0] == ControlMode.CONTACT)
    assert np.all(modes[1:, 1] == ControlMode.CONTACT)
    np.testing.assert_array_equal(np.flatnonzero(np.diff(modes[:, 2])) + 1, [200])
    assert modes[-1, 2] == ControlMode.FREE


def test_release_when_the_obstacle_is_gone():
    steps = 200
    torque = np.zeros((steps, 1))
    torque[:10] = 0.01
    angle = np.full((steps, 1), 0.26)
    angle[100:] = 0.26 + 0.036      # moved 2.06° into where the obstacle was, no torque
    modes = _run(_settings(), torque, np.full((steps, 1), 0.4), angle)
    np.testing.assert_array_equal(np.flatnonzero(np.diff(modes[:, 0])) + 1, [100])


def test_torque_hovering_around_the_threshold_does_not_chatter():
    """A contact torque of τ_th ± noise for 5 s, with the reference alternately pressing and
    leaving: a naive comparator switches hundreds of times; the observer only when the
    reference says so, and never faster than the dwell time."""
    rng = np.random.default_rng(5)
    steps = 5000
    torque = TH + rng.normal(0.0, 0.4e-3, (steps, 1))
    naive = np.count_nonzero(np.diff((np.abs(torque[:, 0]) > TH).astype(int)))
    assert naive > 1000
    # Reference inside the contact all the time: one switch into contact, no release.
    modes = _run(_settings(), torque, np.full((steps, 1), 0.4), np.full((steps, 1), 0.26))
    assert np.count_nonzero(np.diff(modes[:, 0])) == 1 and modes[-1, 0] == 1
    # Reference on the free side all the time: it may leave and re-enter, but the hysteresis
    # band (release below 2.0 N·mm) and the 50 ms dwell bound the switches to 1 per 50 ms.
    modes = _run(_settings(), torque, np.full((steps, 1), 0.1), np.full((steps, 1), 0.26))
    switches = np.flatnonzero(np.diff(modes[:, 0]))
    assert len(switches) <= steps * DT / 0.05
    assert np.min(np.diff(switches)) >= 50
    # With noise that stays inside the hysteresis band: into contact once, never released.
    quiet = TH + rng.uniform(-0.4e-3, 0.4e-3, (steps, 1))
    modes = _run(_settings(), quiet, np.full((steps, 1), 0.1), np.full((steps, 1), 0.26))
    assert np.count_nonzero(np.diff(modes[:, 0])) == 1 and modes[-1, 0] == 1


def test_disabled_observer_is_position_control_only():
    torque = np.full((50, 1), 0.05)
    modes = _run(_settings(enabled=False), torque, np.full((50, 1), 0.4),
                 np.full((50, 1), 0.26))
    assert np.all(modes == ControlMode.FREE)


def test_initial_mode_follows_the_measured_torque():
    state = initial_observer_state(_settings(3), np.array([0.0, 0.003, -0.004]),
                                   np.array([0.1, 0.2, 0.3]))
    np.testing.assert_array_equal(state.mode, [0, 1, 1])
    np.testing.assert_array_equal(state.contact_sign, [1.0, 1.0, -1.0])
