"""The paper's Fig. 7 experiments run offline (plant + controller in one process) meet the
targets of the controller issue; the ablations show what the dynamic reference and the
parallel observer buy; ``dlr-hand experiment --offline --bag`` writes a readable bag."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from dlr_hand_control.cli import main
from dlr_hand_control.control import ControlMode
from dlr_hand_control.controller_state import decode_state
from dlr_hand_control.experiments import run_experiment


@pytest.fixture(scope='module')
def fig7b():
    return run_experiment('fig7b')


@pytest.fixture(scope='module')
def fig7d():
    return run_experiment('fig7d')


def _assert_targets(result):
    failed = [target.describe() for target in result.targets if not target.passed]
    assert not failed, failed


def test_fig7a_hysteresis_loop_is_the_backlash_plus_friction():
    result, recording = run_experiment('fig7a')
    _assert_targets(result)
    width = result.metrics['hysteresis_width_deg']
    # Configured backlash 2°; Coulomb friction of motor (3.4 N·mm at the joint) and link adds
    # at most 2·0.0037 N·m / 1.36 N·m/rad = 0.3° of tendon stretch across the loop.
    assert 2.0 <= width <= 2.35
    # The loop is a band of constant width over the whole 5-25° range (no windup inside it).
    assert result.metrics['hysteresis_width_max_deg'] - result.metrics[
        'hysteresis_width_min_deg'] < 0.1
    assert np.all(recording.joint('status.mode') == ControlMode.FREE)


def test_fig7b_joint_reaches_20_degrees_and_the_motor_ends_above_it(fig7b):
    result, recording = fig7b
    _assert_targets(result)
    metrics = result.metrics
    assert metrics['final_error_deg'] <= 0.1
    assert metrics['overshoot_deg'] <= 0.5
    assert metrics['settle_after_reference_end_s'] <= 0.3
    # The motor ends above the joint by about half the backlash (the paper's trace '1' > '2').
    assert metrics['motor_above_joint_deg'] >= 0.4 * math.degrees(recording.backlash_rad)
    assert metrics['final_motor_deg'] > 20.5


def test_fig7b_without_backlash_compensation_misses_by_at_least_one_degree():
    result, _ = run_experiment('fig7b', backlash_compensation=False)
    _assert_targets(result)
    # The motor is on 20° but the joint hangs half the 2° backlash (plus friction) below it.
    assert result.metrics['miss_deg'] >= 1.0
    assert result.metrics['final_motor_deg'] == pytest.approx(20.0, abs=0.01)


def test_fig7c_torque_steps_track_rise_fast_and_overshoot_alike():
    result, recording = run_experiment('fig7c')
    _assert_targets(result)
    metrics = result.metrics
    for settled, level in zip(metrics['settled_nmm'], metrics['levels_nmm'], strict=True):
        assert settled == pytest.approx(level, abs=0.5)
    # First order with τ = B_d/(K_d + K_e) = 6/150.57 = 40 ms: 10-90 % in 2.2·τ = 88 ms.
    assert all(0.07 <= rise <= 0.15 for rise in metrics['rise_10_90_s'])
    assert metrics['max_overshoot_pct_of_step'] <= 25.0
    assert metrics['overshoot_factor'] <= 1.5
    # Once in contact, the joint stays in contact (one switch, during the approach).
    assert metrics['switches_to_contact'] == 1 and metrics['switches_to_free'] == 0
    assert metrics['in_contact_from_s'] < recording.scenario.marks['first_level']


def test_fig7d_one_switch_each_way_torque_settles_and_current_stays_continuous(fig7d):
    result, _ = fig7d
    _assert_targets(result)
    metrics = result.metrics
    assert metrics['switches_to_contact'] == 1 and metrics['switches_to_free'] == 1
    assert 0.0 <= metrics['detection_delay_ms'] <= 5.0
    assert metrics['settled_error_pct'] <= 10.0
    assert metrics['torque_overshoot_pct'] <= 30.0
    assert abs(metrics['final_joint_deg']) <= 0.2
    assert metrics['max_current_step_across_switch_a'] < 0.1 * metrics['current_limit_a']
    # The backlash impact at the start of the motion exceeds τ_th on the sensor, but it is the
    # link's inertia, not contact: the observer (which subtracts J_link·θ̈) did not switch.
    assert metrics['first_sensor_torque_above_threshold_s'] < metrics['switch_to_contact_s']


def test_fig7d_position_control_alone_presses_three_times_harder():
    result, recording = run_experiment('fig7d', observer=False)
    _assert_targets(result)
    assert result.metrics['settled_over_target'] >= 3.0
    assert np.all(recording.joint('status.mode') == ControlMode.FREE)


def test_experiment_command_prints_json_and_writes_a_bag(tmp_path, capsys):
    bag = tmp_path / 'fig7b_bag'
    assert main(['experiment', 'fig7b', '--offline', '--json', '--bag', str(bag)]) == 0
    payload = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert payload['experiment'] == 'fig7b' and payload['passed'] is True
    assert payload['metrics']['final_error_deg'] <= 0.1
    steps = 1600
    expected = {'/hand/joint_states': steps, '/hand/motor_states': steps,
                '/hand/motor_current_command': steps, '/hand/controller/state': steps,
                '/hand/reference': 2}
    assert payload['bag']['messages'] == expected
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        last = {}
        for connection, stamp, raw in reader.messages():
            last[connection.topic] = (stamp, reader.deserialize(raw, connection.msgtype))
    stamp, joints = last['/hand/joint_states']
    assert stamp == (steps - 1) * 1_000_000        # simulation time, 1 kHz
    assert len(joints.name) == 16 and joints.name[-1] == 'ring_dip'
    assert math.degrees(joints.position[joints.name.index('index_pip')]) == pytest.approx(
        20.0, abs=0.1)
    state = decode_state(last['/hand/controller/state'][1].name,
                         last['/hand/controller/state'][1].position)
    assert state['index_pip']['mode'] == 0.0
    assert state['index_pip']['theta_d'] == pytest.approx(math.radians(20.0))
    # An existing bag directory is never overwritten.
    assert main(['experiment', 'fig7b', '--offline', '--bag', str(bag)]) == 2
