"""The bridge core without ROS: frame validation, the pipeline by hand, hold and resume,
start state, effort, parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_glove_helpers import cyberglove, cyberglove_mapping, make_core, write_tiny

from dlr_hand_control.glove.bridge import (
    BridgeConfig,
    BridgeState,
    EffortSource,
    Reference,
    Rejection,
    RejectReason,
)
from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.profile import load_profile
from dlr_hand_control.glove.stats import LatencyWindow
from dlr_hand_sim.plant.joints import JOINT_NAMES

PERIOD_NS = 10_000_000
PERIOD_S = 0.01


def _feed(core, values, k, *, names=None, stamp_ns=None):
    names = list(core.profile.sensor_names) if names is None else names
    stamp = k * PERIOD_NS if stamp_ns is None else stamp_ns
    return core.process(names, np.asarray(values, dtype=float), stamp_ns=stamp, now_ns=stamp)


def _fist_and_flat():
    profile = cyberglove()
    return profile.pose('fist'), profile.pose('flat')


def test_pipeline_by_hand_first_order_without_limits():
    # deadband 0, first-order low-pass at 10 Hz, limits far away: the first frame is the mapped
    # target; the second moves alpha = 1 - exp(-0.2 pi) of the way; velocity estimate =
    # alpha_v * step / T with alpha_v = 1 - exp(-0.4 pi) (20 Hz).
    config = BridgeConfig(filter_order=1, deadband_rad=0.0, max_joint_speed_rad_s=50.0,
                          max_joint_accel_rad_s2=5000.0)
    core = make_core(config)
    mapping = cyberglove_mapping(core.profile)
    fist, flat = _fist_and_flat()
    start = flat + 0.2 * (fist - flat)
    first = _feed(core, start, 1)
    assert isinstance(first, Reference)
    np.testing.assert_allclose(first.positions_rad, mapping.apply(start), atol=1e-12)
    assert first.time_from_start_ns == PERIOD_NS
    assert first.stamp_ns == PERIOD_NS
    np.testing.assert_array_equal(first.velocities_rad_s, 0.0)
    nudged = start + 0.01 * (fist - flat)
    second = _feed(core, nudged, 2)
    alpha, alpha_v = 1 - math.exp(-0.2 * math.pi), 1 - math.exp(-0.4 * math.pi)
    step = alpha * (mapping.apply(nudged) - mapping.apply(start))
    np.testing.assert_allclose(second.positions_rad, mapping.apply(start) + step, atol=1e-12)
    np.testing.assert_allclose(second.velocities_rad_s, alpha_v * step / PERIOD_S, atol=1e-9)
    np.testing.assert_allclose(second.accelerations_rad_s2,
                               alpha_v * alpha_v * step / PERIOD_S / PERIOD_S, atol=1e-6)
    assert second.effort_nm is None


def test_steady_glove_converges_to_the_mapped_target_within_the_deadband():
    core = make_core(BridgeConfig())
    fist, _ = _fist_and_flat()
    target = cyberglove_mapping(core.profile).apply(fist)
    for k in range(1, 200):
        reference = _feed(core, fist, k)
    np.testing.assert_allclose(reference.positions_rad, target, atol=1e-9)
    assert core.counters.frames_accepted == 199


def _bad_frames(profile):
    names = list(profile.sensor_names)
    fist = profile.pose('fist')
    nan = fist.copy()
    nan[3] = math.nan
    inf = fist.copy()
    inf[0] = math.inf
    outside = fist.copy()
    outside[profile.index('index_pip')] = 5.0
    return [
        (RejectReason.LENGTH_MISMATCH, names, fist[:-1], {}),
        (RejectReason.LENGTH_MISMATCH, names, fist, {'velocity_len': 3}),
        (RejectReason.DUPLICATE_NAME, [*names[:-1], names[0]], fist, {}),
        (RejectReason.UNKNOWN_SENSOR, [*names[:-1], 'elbow'], fist, {}),
        (RejectReason.MISSING_SENSOR, names[:-1], fist[:-1], {}),
        (RejectReason.NON_FINITE, names, nan, {}),
        (RejectReason.NON_FINITE, names, inf, {}),
        (RejectReason.OUT_OF_RANGE, names, outside, {}),
    ]


def test_bad_frames_are_rejected_by_reason_and_change_nothing():
    profile = cyberglove()
    flat = profile.pose('flat')
    clean, dirty = make_core(BridgeConfig()), make_core(BridgeConfig())
    expected = dict.fromkeys(RejectReason, 0)
    for k in range(1, 40):
        good_clean = _feed(clean, flat, k)
        good_dirty = _feed(dirty, flat, k)
        np.testing.assert_array_equal(good_clean.positions_rad, good_dirty.positions_rad)
        for reason, names, values, lengths in _bad_frames(profile):
            result = dirty.process(names, values, stamp_ns=k * PERIOD_NS + 1,
                                   now_ns=k * PERIOD_NS + 1, **lengths)
            assert isinstance(result, Rejection) and result.reason == reason, result
            expected[reason] += 1
        stale = _feed(dirty, profile.pose('fist'), k, stamp_ns=(k - 1) * PERIOD_NS)
        assert isinstance(stale, Rejection) and stale.reason == RejectReason.STALE_STAMP
        expected[RejectReason.STALE_STAMP] += 1
        ahead = dirty.process(list(profile.sensor_names), profile.pose('fist'),
                              stamp_ns=k * PERIOD_NS + 600_000_000, now_ns=k * PERIOD_NS,
                              clock_ns=k * PERIOD_NS)
        assert isinstance(ahead, Rejection) and ahead.reason == RejectReason.FUTURE_STAMP
        expected[RejectReason.FUTURE_STAMP] += 1
    assert dirty.counters.rejected == expected
    assert dirty.counters.frames_accepted == clean.counters.frames_accepted == 39
    # permuted names are fine (reordered by name)
    order = np.arange(profile.size)[::-1]
    names = [profile.sensor_names[i] for i in order]
    assert isinstance(dirty.process(names, flat[order], stamp_ns=10**12, now_ns=10**12),
                      Reference)


def test_rejection_details_name_the_sensor():
    profile = cyberglove()
    core = make_core(BridgeConfig())
    bad = _bad_frames(profile)
    details = {reason: core.process(names, values, stamp_ns=1, now_ns=1, **lengths).detail
               for reason, names, values, lengths in bad}
    assert 'index_pip = 5 outside' in details[RejectReason.OUT_OF_RANGE]
    assert "'elbow'" in details[RejectReason.UNKNOWN_SENSOR]
    assert 'wrist_abduction' in details[RejectReason.MISSING_SENSOR]
    assert 'thumb_rotation' in details[RejectReason.DUPLICATE_NAME]


def test_glove_loss_holds_and_return_ramps_without_a_jump():
    config = BridgeConfig()
    core = make_core(config)
    fist, flat = _fist_and_flat()
    for k in range(1, 50):
        last = _feed(core, flat, k)
    assert core.tick(49 * PERIOD_NS + 100_000_000, 0) is None  # 0.1 s quiet: still streaming
    hold = core.tick(49 * PERIOD_NS + 200_000_000, 7)  # timeout reached
    assert core.state == BridgeState.HOLDING and core.counters.holds == 1
    assert hold.holding and hold.stamp_ns == 7
    np.testing.assert_array_equal(hold.positions_rad, last.positions_rad)
    np.testing.assert_array_equal(hold.velocities_rad_s, 0.0)
    # the glove comes back elsewhere (a fist): the reference ramps there under the limits
    positions = [hold.positions_rad]
    velocities = [np.zeros(12)]
    for k in range(100, 250):
        reference = _feed(core, fist, k)
        assert not reference.holding
        positions.append(reference.positions_rad)
        velocities.append((positions[-1] - positions[-2]) / PERIOD_S)
    steps = np.abs(np.diff(positions, axis=0))
    assert steps.max() <= config.max_joint_speed_rad_s * PERIOD_S + 1e-12
    assert np.abs(np.diff(velocities, axis=0)).max() <= (
        config.max_joint_accel_rad_s2 * PERIOD_S + 1e-9)
    assert core.counters.resumes == 1 and core.counters.limited_frames > 10
    np.testing.assert_allclose(positions[-1], cyberglove_mapping(core.profile).apply(fist),
                               atol=1e-6)


def test_first_reference_starts_from_the_measured_hand():
    core = make_core(BridgeConfig())
    hand = np.full(12, 0.3)
    core.set_hand_state(hand)
    fist, _ = _fist_and_flat()
    first = _feed(core, fist, 1)
    # one step of at most a T^2 from rest at the hand's position, towards the fist
    assert np.abs(first.positions_rad - hand).max() <= 40.0 * PERIOD_S**2 + 1e-12


def test_stale_stamp_is_accepted_after_a_hold():
    core = make_core(BridgeConfig())
    _, flat = _fist_and_flat()
    _feed(core, flat, 100)
    core.tick(100 * PERIOD_NS + 300_000_000, 0)
    assert isinstance(_feed(core, flat, 3), Reference)  # a restarted glove driver's clock


def test_effort_from_parameter_and_from_a_torque_sensor(tmp_path):
    core = make_core(BridgeConfig(effort_source=EffortSource.PARAMETER, grasp_torque_nm=-0.02,
                                  grasp_torque_joints=('index_mcp', 'index_pip')))
    _, flat = _fist_and_flat()
    effort = dict(zip(JOINT_NAMES, _feed(core, flat, 1).effort_nm, strict=True))
    assert effort['index_pip'] == -0.02 and effort['index_mcp'] == -0.02
    assert effort['thumb_mcp'] == 0.0
    text = (write_tiny(tmp_path).read_text()
            .replace('  poses:', '    - {name: grasp_torque, kind: torque, range: [-0.1, 0.1], '
                     'default: 0.0}\n  poses:'))
    text += '  mapping:\n' + ''.join(f'    {joint}: {{offset_rad: 0.0}}\n'
                                     for joint in JOINT_NAMES)
    profile = load_profile(write_tiny(tmp_path, text, 'torque.yaml'))
    core = make_core(BridgeConfig(effort_source=EffortSource.SENSOR), profile=profile)
    reference = _feed(core, [0.0, 0.0, -0.03], 1)
    effort = dict(zip(JOINT_NAMES, reference.effort_nm, strict=True))
    assert effort['ring_pip'] == pytest.approx(-0.03) and effort['ring_abd'] == 0.0
    with pytest.raises(GloveError, match="needs a torque sensor named 'grasp_torque'"):
        make_core(BridgeConfig(effort_source=EffortSource.SENSOR))


@pytest.mark.parametrize(('values', 'field'), [
    ({'expected_rate_hz': 0.0}, 'expected_rate_hz'),
    ({'glove_timeout_s': 0.01}, 'glove_timeout_s'),
    ({'filter_order': 3}, 'filter_order'),
    ({'filter_cutoff_hz': 60.0}, 'filter_cutoff_hz'),
    ({'filter_damping': 0.0}, 'filter_damping'),
    ({'velocity_cutoff_hz': -1.0}, 'velocity_cutoff_hz'),
    ({'max_joint_speed_rad_s': 0.0}, 'max_joint_speed_rad_s'),
    ({'max_joint_accel_rad_s2': math.inf}, 'max_joint_accel_rad_s2'),
    ({'deadband_rad': 0.5}, 'deadband_rad'),
    ({'max_stamp_ahead_s': 0.0}, 'max_stamp_ahead_s'),
    ({'effort_source': 'glove'}, 'effort_source'),
    ({'grasp_torque_nm': 5.0}, 'grasp_torque_nm'),
    ({'grasp_torque_joints': ['index_toe']}, 'grasp_torque_joints'),
    ({'filter_cutoff_hz': 'fast'}, 'filter_cutoff_hz'),
    ({'cutoff': 1.0}, 'cutoff'),
])
def test_bad_bridge_parameters_name_the_parameter(values, field):
    with pytest.raises(GloveError, match=rf'^{field}: '):
        BridgeConfig.from_values(**values)


def test_from_values_coerces_ros_parameter_types():
    config = BridgeConfig.from_values(filter_order=1, filter_cutoff_hz=8, effort_source='Sensor',
                                      grasp_torque_joints=['index_pip'])
    assert config.filter_cutoff_hz == 8.0 and config.effort_source == EffortSource.SENSOR
    assert config.period_ns == PERIOD_NS


def test_reconfigure_is_bumpless():
    core = make_core(BridgeConfig())
    fist, flat = _fist_and_flat()
    positions = []
    for k in range(1, 120):
        if k == 40:
            core.reconfigure(BridgeConfig(filter_order=1, filter_cutoff_hz=3.0,
                                          max_joint_speed_rad_s=1.0))
        positions.append(_feed(core, flat + (fist - flat) * min(1.0, k / 60), k).positions_rad)
    steps = np.abs(np.diff(positions, axis=0))
    assert steps[40:].max() <= 1.0 * PERIOD_S + 1e-12  # the new speed limit holds at once
    assert steps.max() <= 3.0 * PERIOD_S + 1e-12


def test_latency_window_percentiles():
    window = LatencyWindow(capacity=100)
    assert all(math.isnan(v) for v in window.percentiles_us(50, 99))
    for k in range(1, 201):  # the last 100 are 101..200 us
        window.add(k * 1000)
    p50, p99 = window.percentiles_us(50, 99)
    assert len(window) == 100
    assert p50 == pytest.approx(150.5)
    assert p99 == pytest.approx(199.01)


def test_mapping_and_profile_must_agree(tmp_path):
    from test_glove_helpers import default_limits

    from dlr_hand_control.glove.bridge import GloveBridgeCore
    from dlr_hand_control.glove.calibration import Calibration

    tiny = load_profile(write_tiny(tmp_path))
    with pytest.raises(GloveError, match='disagree on the sensors'):
        GloveBridgeCore(cyberglove(), Calibration.identity(tiny), cyberglove_mapping(),
                        default_limits(), BridgeConfig())
