"""``dlr-hand experiment <name>`` over ROS: real hand_sim and joint_controller processes.

Lockstep runs are deterministic and, with the stamped reference schedule and the offline
runner's time grid, reproduce the offline run bit for bit; the tests state the issue's looser
tolerances (final angle within 0.05° of offline, two runs within 1e-9 rad) and check the
targets with the same metric functions.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from ros_helpers import ROOT, DomainLease

from dlr_hand_control.experiment_ros import RunOptions, execute
from dlr_hand_control.experiments import run_experiment

if TYPE_CHECKING:
    from collections.abc import Iterator

pytestmark = pytest.mark.ros


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A leased ROS_DOMAIN_ID for the run (the driver and its nodes use the environment)."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        yield lease.domain_id
    finally:
        lease.release()


def options(name: str, tmp_path: Path, *, bag: Path | None = None) -> RunOptions:
    return RunOptions(name=name, realtime=False, rate_hz=1000.0, config_path=None,
                      backlash_compensation=True, observer=True, bag=bag,
                      log_dir=tmp_path / f'logs-{name}-{len(list(tmp_path.iterdir()))}')


SIGNALS = ('measured.joint_angle_rad', 'measured.motor_angle_rad', 'measured.joint_torque_nm',
           'status.current_command_a')


def max_difference(first, second, key: str) -> float:
    return float(np.max(np.abs(first.signals[key] - second.signals[key])))


def run_cli(tmp_path: Path, *arguments: str) -> tuple[dict, str]:
    """``dlr-hand experiment ...`` as a user runs it; (the JSON last line, stdout)."""
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    command = [sys.executable, '-m', 'dlr_hand_control.cli', 'experiment', *arguments,
               '--json', '--log-dir', str(tmp_path / 'cli-logs')]
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300, check=False)
    print(done.stdout[-2500:], done.stderr[-2500:])
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stdout


def analyze(bag: Path) -> dict:
    """``dlr-hand analyze BAG --json`` as a user runs it; the experiment joint's entry."""
    command = [sys.executable, '-m', 'dlr_hand_control.cli', 'analyze', str(bag), '--json',
               '--joints', 'index_pip']
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report['problems'] == [], report['problems']
    return report['joints']['index_pip']


#: Times from the bag against the experiment's [s]: the bag starts with hand_sim's first state,
#: one period (1 ms) before the experiment's first cycle (the reset state), and a switch is
#: dated by the controller state that reports it: two periods cover both.
TIME_TOLERANCE_S = 0.002


def test_fig7b_over_ros_matches_offline_is_deterministic_and_recorded(domain: int,
                                                                      tmp_path: Path):
    """CLI run with --bag (bag_recorder), an in-process run, and the offline run."""
    bag = tmp_path / 'fig7b-bag'
    payload, stdout = run_cli(tmp_path, 'fig7b', '--bag', str(bag))
    offline, offline_rec = run_experiment('fig7b')
    result, recording, outcome = execute(options('fig7b', tmp_path))
    final_cli = payload['metrics']['final_joint_deg']
    final_offline = offline.metrics['final_joint_deg']
    final_ros = result.metrics['final_joint_deg']
    print(f'fig7b final joint angle: CLI over ROS {final_cli:.6f}°, in-process over ROS '
          f'{final_ros:.6f}°, offline {final_offline:.6f}°; wall {outcome.wall_s:.1f} s')
    assert payload['passed'] is True and payload['ros']['mode'] == 'lockstep'
    assert stdout.splitlines()[0].startswith('  started') or 'over ROS, lockstep' in stdout
    assert 'all targets met' in stdout and payload['bag']['recorder'] == 'bag_recorder'
    assert abs(final_cli - final_offline) <= 0.05 and abs(final_ros - final_offline) <= 0.05
    assert result.passed, [t.describe() for t in result.targets if not t.passed]
    assert max_difference(recording, offline_rec, 'measured.joint_angle_rad') <= 1e-9
    assert outcome.exit_codes == {'joint_controller': 0, 'hand_sim': 0}
    assert set(outcome.loop['topics']['missing'].values()) == {0}

    # The bag of the first run (recorded by bag_recorder) against the second run:
    # lockstep determinism, max difference ≤ 1e-9 rad, and every topic of the run present.
    from rosbags.highlevel import AnyReader

    positions: dict[int, np.ndarray] = {}
    with AnyReader([bag]) as reader:
        counts = {connection.topic: connection.msgcount for connection in reader.connections}
        joint_connections = [c for c in reader.connections if c.topic == '/hand/joint_states']
        for connection, _, raw in reader.messages(connections=joint_connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            positions[stamp] = np.asarray(message.position[:12])
    start_ns = 1_000_000  # the reset's state: one period after hand_sim's first
    cycles = len(recording.time_s)
    wanted = [start_ns + k * 1_000_000 for k in range(cycles)]
    assert all(stamp in positions for stamp in wanted), 'the bag lacks cycles of the run'
    from_bag = np.stack([positions[stamp] for stamp in wanted])
    run_to_run = float(np.max(np.abs(from_bag - recording.signals['measured.joint_angle_rad'])))
    print(f'bag {bag}: {counts}; run-to-run max joint angle difference {run_to_run:.2e} rad')
    assert run_to_run <= 1e-9
    for topic in ('/hand/joint_states', '/hand/motor_states', '/hand/motor_current_command',
                  '/hand/controller/state'):
        assert counts.get(topic, 0) >= cycles, (topic, counts)
    assert counts.get('/hand/reference', 0) == 1

    # `dlr-hand analyze` on the recorded bag finds the experiment's own step metrics. The same
    # samples enter both; the analysis finds the step from the reference messages alone, so
    # the amounts agree to rounding (1e-6°) and the times to TIME_TOLERANCE_S.
    joint = analyze(bag)
    metrics = payload['metrics']
    assert len(joint['steps']) == 1, joint['steps']
    step = joint['steps'][0]
    # From the joint's first angle (the hand starts at rest at 0°, noise-free sensors).
    assert (step['from_deg'], step['to_deg']) == pytest.approx((0.0, 20.0), abs=1e-6)
    assert step['final_error_deg'] == pytest.approx(metrics['final_error_deg'], abs=1e-6)
    assert step['overshoot_deg'] == pytest.approx(metrics['overshoot_deg'], abs=1e-6)
    assert step['settling_after_end_s'] == pytest.approx(
        metrics['settle_after_reference_end_s'], abs=TIME_TOLERANCE_S)
    assert joint['mode_switch_count'] == metrics['mode_switches'] == 0


@pytest.mark.parametrize('name', ['fig7a', 'fig7c', 'fig7d'])
def test_experiment_over_ros_meets_the_targets(name: str, domain: int, tmp_path: Path):
    """The other three over ROS (lockstep): the same metric functions and targets.

    Equality with the offline trajectory is shown for fig7b above (and was measured 0 rad for
    these three, see docs/interfaces.md); not repeated here to keep the suite short.
    """
    bag = tmp_path / f'{name}-bag' if name == 'fig7d' else None
    result, _, outcome = execute(options(name, tmp_path, bag=bag))
    print(f'{name} over ROS (lockstep) in {outcome.wall_s:.1f} s: passed {result.passed}')
    for target in result.targets:
        print(f'  {target.describe()}')
    assert result.passed, [t.describe() for t in result.targets if not t.passed]
    recorder = {'bag_recorder': 0} if bag is not None else {}
    assert outcome.exit_codes == {'joint_controller': 0, 'hand_sim': 0, **recorder}
    assert set(outcome.loop['topics']['missing'].values()) == {0}
    if bag is not None:
        # fig7d recorded through bag_recorder: `dlr-hand analyze` dates the same two mode
        # switches the experiment measured.
        joint = analyze(bag)
        metrics = result.metrics
        switches = joint['mode_switches']
        assert [switch['to'] for switch in switches] == ['contact', 'free'], switches
        assert metrics['switches_to_contact'] == metrics['switches_to_free'] == 1
        assert switches[0]['t_s'] == pytest.approx(metrics['switch_to_contact_s'],
                                                   abs=TIME_TOLERANCE_S)
        assert switches[1]['t_s'] == pytest.approx(metrics['switch_to_free_s'],
                                                   abs=TIME_TOLERANCE_S)
        assert joint['contact_time_s'] == pytest.approx(
            metrics['switch_to_free_s'] - metrics['switch_to_contact_s'],
            abs=TIME_TOLERANCE_S)
