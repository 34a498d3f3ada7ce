"""The ROS-free logic of hand_sim: config, command merging, watchdog, lockstep gate, packing."""

from __future__ import annotations

import array
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant import DIP_NAMES, JOINT_NAMES, HandPlant, default_plant_params
from dlr_hand_sim.sim_core import (
    CommandTable,
    LockstepGate,
    LoopStats,
    RejectReason,
    SimMode,
    StatePacker,
    contact_mask,
    locate_joint_state_layout,
    node_params,
    sim_config_from_parameters,
)

ROOT = Path(__file__).resolve().parents[1]
MS = 1_000_000


def table(timeout_ns: int = 20 * MS) -> CommandTable:
    return CommandTable(JOINT_NAMES, timeout_ns=timeout_ns)


def test_config_defaults_and_integer_periods():
    config = sim_config_from_parameters({})
    assert config.joint_names == JOINT_NAMES
    assert config.sim_mode is SimMode.REALTIME
    assert config.period_ns == 1_000_000
    assert config.period_s == 1e-3
    assert config.command_timeout_ns == 20 * MS
    assert config.lockstep_joints == JOINT_NAMES
    assert sim_config_from_parameters({'publish_rate': 300}).period_ns == 3_333_333
    assert sim_config_from_parameters({'sim_mode': 'LockStep'}).sim_mode is SimMode.LOCKSTEP
    assert config.lockstep_clock_subscribers == 0
    assert sim_config_from_parameters(
        {'lockstep_clock_subscribers': 4}).lockstep_clock_subscribers == 4


@pytest.mark.parametrize(('values', 'match'), [
    ({'sim_mode': 'fast'}, "'sim_mode' must be one of realtime, lockstep"),
    ({'publish_rate': 0}, "'publish_rate' = 0 is out of range"),
    ({'publish_rate': 'fast'}, "'publish_rate' must be a number"),
    ({'command_timeout': -1.0}, "'command_timeout' = -1.0 is out of range"),
    ({'command_timeout': math.nan}, "'command_timeout'"),
    ({'joints': ['index_pip', 'index_pip']}, "'joints' names a joint twice"),
    ({'joints': []}, "'joints' must name at least one joint"),
    ({'lockstep_joints': ['pinky_pip']}, "'lockstep_joints' names joints that are not"),
    ({'initial_positions': [0.0]}, "'initial_positions' must have one angle per joint"),
    ({'initial_positions': [math.inf] * 12}, r"'initial_positions'\[0\] must be a finite"),
    ({'lockstep_clock_subscribers': -1}, r"'lockstep_clock_subscribers' must be an integer in "
                                         r'\[0, 100\]'),
    ({'lockstep_clock_subscribers': 1.5}, "'lockstep_clock_subscribers' must be an integer"),
    ({'lockstep_clock_subscribers': True}, "'lockstep_clock_subscribers' must be an integer"),
])
def test_config_errors_name_the_parameter_and_rule(values, match):
    with pytest.raises(ConfigError, match=match):
        sim_config_from_parameters(values)


def test_config_file_node_keys_match_the_declared_parameters():
    parameters = yaml.safe_load((ROOT / 'config' / 'hand_sim.yaml').read_text())[
        'hand_sim']['ros__parameters']
    node_keys = {key for key in parameters if key != 'plant'}
    assert node_keys == {param.name for param in node_params()}
    config = sim_config_from_parameters(parameters)
    for param in node_params():
        assert parameters[param.name] == param.default, param.name
    assert config == sim_config_from_parameters({})


def test_commands_merge_by_name_from_several_senders():
    commands = table()
    assert not isinstance(commands.submit(['index_pip', 'index_abd'], [1.0, 2.0], 0, 0),
                          RejectReason)
    commands.submit(['thumb_pip'], array.array('d', [-0.5]), 0, 1)
    commands.submit(['index_pip'], [3.0], 0, 2)  # a later sender overrides only its joint
    expected = np.zeros(12)
    expected[JOINT_NAMES.index('index_pip')] = 3.0
    expected[JOINT_NAMES.index('index_abd')] = 2.0
    expected[JOINT_NAMES.index('thumb_pip')] = -0.5
    np.testing.assert_array_equal(commands.current_a, expected)
    assert commands.accepted == 3
    assert commands.names_of(commands.active) == ['thumb_pip', 'index_abd', 'index_pip']


@pytest.mark.parametrize(('names', 'effort', 'reason'), [
    ([], [], RejectReason.EMPTY),
    (['index_pip'], [1.0, 2.0], RejectReason.LENGTH_MISMATCH),
    (['index_pip', 'index_pip'], [1.0, 2.0], RejectReason.DUPLICATE_NAME),
    (['index_pip', 'pinky_pip'], [1.0, 2.0], RejectReason.UNKNOWN_JOINT),
    (['index_pip', 'index_mcp'], [1.0, math.nan], RejectReason.NON_FINITE),
    (['index_pip'], [math.inf], RejectReason.NON_FINITE),
])
def test_bad_messages_are_rejected_whole_and_counted(names, effort, reason):
    commands = table()
    commands.submit(['index_pip', 'index_mcp'], [0.25, 0.5], 0, 0)
    assert commands.submit(names, effort, 0, 1) is reason
    assert commands.submit(names, effort, 0, 2) is reason  # the cached lookup too
    assert commands.rejected[reason] == 2
    assert commands.rejected_by_reason()[reason.label] == 2
    assert commands.current_a[JOINT_NAMES.index('index_pip')] == 0.25
    assert commands.current_a[JOINT_NAMES.index('index_mcp')] == 0.5
    assert commands.accepted == 1


def test_messages_rejected_before_submit_are_counted_too():
    commands = table()
    assert commands.reject(RejectReason.MALFORMED) is RejectReason.MALFORMED
    assert commands.rejected_by_reason()['malformed'] == 1 and commands.accepted == 0


def test_realtime_out_of_order_stamps_are_stale():
    commands = table()
    commands.submit(['index_pip'], [1.0], 2000, 0)
    assert commands.submit(['index_pip', 'index_mcp'], [2.0, 2.0], 1000, 1) is \
        RejectReason.STALE_STAMP
    assert not isinstance(commands.submit(['index_mcp'], [2.0], 1000, 1), RejectReason)
    assert not isinstance(commands.submit(['index_pip'], [3.0], 0, 2), RejectReason)  # unstamped


def test_realtime_stamps_newer_than_the_latest_state_are_future():
    # One command stamped ahead of every state must not lock the joint's controller out.
    commands = table()
    assert commands.submit(['index_pip'], [1.0], 10**18, 0, latest_stamp_ns=5 * MS) is \
        RejectReason.FUTURE_STAMP
    assert not isinstance(commands.submit(['index_pip'], [1.0], 5 * MS, 1,
                                          latest_stamp_ns=5 * MS), RejectReason)
    assert commands.stamp_ns[JOINT_NAMES.index('index_pip')] == 5 * MS


def test_lockstep_stamps_must_answer_the_latest_state():
    commands = table()
    assert commands.submit(['index_pip'], [1.0], 4 * MS, 0, expected_stamp_ns=5 * MS) is \
        RejectReason.STALE_STAMP
    assert commands.submit(['index_pip'], [1.0], 6 * MS, 0, expected_stamp_ns=5 * MS) is \
        RejectReason.FUTURE_STAMP
    assert not isinstance(commands.submit(['index_pip'], [1.0], 5 * MS, 0,
                                          expected_stamp_ns=5 * MS), RejectReason)
    assert not isinstance(commands.submit(['index_pip'], [1.0], 0, 0, expected_stamp_ns=5 * MS),
                          RejectReason)
    assert commands.stamp_ns[JOINT_NAMES.index('index_pip')] == 5 * MS


def test_watchdog_zeroes_silent_joints_and_recovers():
    commands = table(timeout_ns=20 * MS)
    commands.submit(['index_pip', 'index_mcp'], [1.0, 1.0], 0, 0)
    commands.submit(['thumb_pip'], [2.0], 0, 0)
    for now in range(MS, 20 * MS + 1, MS):  # thumb keeps sending, index stops at t=0
        commands.submit(['thumb_pip'], [2.0], 0, now)
        assert commands.expire(now).size == 0
    expired = commands.expire(20 * MS + 1)
    assert commands.names_of(expired) == ['index_mcp', 'index_pip']
    assert commands.current_a[JOINT_NAMES.index('index_pip')] == 0.0
    assert commands.current_a[JOINT_NAMES.index('thumb_pip')] == 2.0
    assert commands.names_of(commands.timed_out) == ['index_mcp', 'index_pip']
    assert commands.expire(21 * MS).size == 0  # reported once
    commands.submit(['index_pip'], [0.5], 0, 22 * MS)
    assert commands.recovered == ['index_pip']
    assert commands.names_of(commands.timed_out) == ['index_mcp']
    assert commands.current_a[JOINT_NAMES.index('index_pip')] == 0.5
    commands.reset()
    assert not commands.commanded.any()
    assert not commands.current_a.any()


def test_watchdog_fast_path_never_misses_an_expiry():
    rng = np.random.default_rng(3)
    commands = table(timeout_ns=5 * MS)
    last = np.full(12, -1)
    zeroed = np.zeros(12, dtype=bool)
    for now in range(0, 400 * MS, MS // 2):
        for joint in np.flatnonzero(rng.random(12) < 0.3):
            commands.submit([JOINT_NAMES[joint]], [1.0], 0, now)
            last[joint] = now
            zeroed[joint] = False
        commands.expire(now)
        late = (last >= 0) & (now - last > 5 * MS)
        zeroed |= late
        np.testing.assert_array_equal(commands.current_a == 0.0, (last < 0) | zeroed)


def test_lockstep_gate_start_then_active_set():
    commands = table()
    expected = np.zeros(12, dtype=bool)
    expected[[0, 1, 2]] = True  # the thumb
    gate = LockstepGate(12, expected)
    for name in ('thumb_abd', 'thumb_mcp'):
        gate.mark(commands.submit([name], [0.1], 0, 0))
    assert not gate.ready(commands.active)
    assert commands.names_of(gate.missing(commands.active)) == ['thumb_pip']
    gate.mark(commands.submit(['index_pip'], [0.1], 0, 0))  # an extra joint joins the start
    gate.mark(commands.submit(['thumb_pip'], [0.1], 0, 0))
    assert gate.ready(commands.active)
    gate.advance(MS, now_ns=0)
    assert gate.started and gate.state_stamp_ns == MS
    gate.mark(commands.submit(['thumb_abd', 'thumb_mcp', 'thumb_pip'], [0.0] * 3, MS, 1))
    assert not gate.ready(commands.active)  # index_pip is in the set now
    # Watchdog: only joints that have not answered are overdue, and only after the timeout;
    # re-publishing the same state does not restart the clock.
    gate.published(200 * MS)
    assert gate.overdue(commands.active, 300 * MS, 300 * MS).size == 0
    overdue = gate.overdue(commands.active, 300 * MS + 1, 300 * MS)
    assert commands.names_of(overdue) == ['index_pip']
    commands.drop(overdue)
    assert commands.current_a[JOINT_NAMES.index('index_pip')] == 0.0
    assert gate.ready(commands.active)
    gate.advance(2 * MS, now_ns=400 * MS)
    assert gate.overdue(commands.active, 500 * MS, 300 * MS).size == 0
    assert commands.names_of(gate.overdue(commands.active, 701 * MS, 300 * MS)) == [
        'thumb_abd', 'thumb_mcp', 'thumb_pip']
    commands.drop(gate.overdue(commands.active, 701 * MS, 300 * MS))
    assert not gate.ready(commands.active)  # nobody commanding: lockstep stalls
    gate.mark(commands.submit(['index_pip'], [0.2], 2 * MS, 800 * MS))  # a controller returns
    assert gate.ready(commands.active)
    gate.restart(3 * MS, now_ns=900 * MS)
    assert not gate.started


def test_loop_stats_count_overruns_and_late_commands():
    stats = LoopStats(MS)
    for tick in (0, 1, 2, 3, 6, 7):  # a 3-period gap: one late step, two missed periods
        stats.tick(tick * MS)
    assert stats.steps == 6 and stats.late_steps == 1 and stats.missed_periods == 2
    assert stats.max_interval_ns == 3 * MS
    assert stats.late_fraction == pytest.approx(1 / 6)
    commands = table()
    commands.submit(['index_pip'], [1.0], 5 * MS, 0)
    stats.check_answers(commands, 5 * MS)
    assert stats.late_command_steps == 0
    stats.check_answers(commands, 6 * MS)
    assert stats.late_command_steps == 1


def test_state_packer_fills_message_buffers_in_place():
    plant = HandPlant(default_plant_params())
    state = plant.initial_state(np.linspace(0.0, 0.5, 12))
    command = np.full(12, 2.0)
    for _ in range(20):
        state, measurement = plant.step(state, command, 1e-3)
    buffers = {name: array.array('d', bytes(8 * size)) for name, size in (
        ('joint_position', 16), ('joint_velocity', 16), ('joint_effort', 16),
        ('motor_position', 12), ('motor_velocity', 12), ('motor_effort', 12))}
    buffers['joint_velocity'][15] = 99.0  # DIP entries are zeroed once at construction
    packer = StatePacker(12, len(DIP_NAMES), **buffers)
    packer.pack(measurement)
    np.testing.assert_array_equal(buffers['joint_position'][:12], measurement.joint_angle_rad)
    np.testing.assert_array_equal(buffers['joint_position'][12:], measurement.dip_angle_rad)
    np.testing.assert_array_equal(buffers['joint_velocity'][:12],
                                  measurement.joint_velocity_rad_s)
    assert list(buffers['joint_velocity'][12:]) == [0.0] * 4
    np.testing.assert_array_equal(buffers['joint_effort'][:12], measurement.joint_torque_nm)
    np.testing.assert_array_equal(buffers['motor_position'], measurement.motor_angle_rad)
    np.testing.assert_array_equal(buffers['motor_effort'], measurement.motor_current_a)
    with pytest.raises(ValueError, match='joint_position'):
        StatePacker(12, 4, **{**buffers, 'joint_position': array.array('d', bytes(8))})


def test_contact_mask_from_environment_torque():
    plant = HandPlant(default_plant_params()).with_environment(
        upper_obstacle_rad=np.where(np.array(JOINT_NAMES) == 'index_pip', 0.05, np.inf))
    state = plant.initial_state(np.full(12, 0.1))
    assert contact_mask(plant.measure(state)).tolist() == [
        name == 'index_pip' for name in JOINT_NAMES]


def test_cdr_layout_located_from_sentinels():
    header = b'\x00\x01\x00\x00'
    blob = (header + np.array([7], '<i4').tobytes() + np.array([9], '<u4').tobytes()
            + b'\x00' * 4 + np.array([1.5, 2.5], '<f8').tobytes()
            + np.array([3.5, 4.5], '<f8').tobytes() + np.array([5.5, 6.5], '<f8').tobytes())
    layout = locate_joint_state_layout(blob, sec=7, nanosec=9, position=[1.5, 2.5],
                                       velocity=[3.5, 4.5], effort=[5.5, 6.5])
    assert (layout.stamp_offset, layout.position_offset, layout.length) == (4, 16, 2)
    with pytest.raises(ValueError, match='little-endian'):
        locate_joint_state_layout(b'\x00\x00' + blob[2:], sec=7, nanosec=9, position=[1.5],
                                  velocity=[3.5], effort=[5.5])
    with pytest.raises(ValueError, match='effort'):
        locate_joint_state_layout(blob, sec=7, nanosec=9, position=[1.5], velocity=[3.5],
                                  effort=[8.5])
