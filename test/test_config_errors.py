"""Start-time error matrix: bad params files, bad parameters and malformed input files.

Every case runs the real executable as a user would (node console scripts, ``dlr-hand``) and
asserts the documented outcome: a non-zero exit code (2 for a configuration error, bag-info's
1 for an unfinished bag), exactly ONE error line that names the parameter or the file and the
place in it (key, line, column, byte), and no traceback. The processes of all cases run
concurrently in one module fixture (start-time failures are short and mostly import time), so
the matrix costs about the time of the slowest few. Runtime parameter changes are in
test_fuzz_ros.py, where the nodes are running anyway.

Each row of docs/reliability.md, section "Parameters and files", is one case here.
"""

from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import yaml
from ros_helpers import ROOT, DomainLease, command_for

from dlr_hand_control.analysis.cdr import encode_joint_states
from dlr_hand_control.bag import BagWriter, WriterOptions

if TYPE_CHECKING:
    from collections.abc import Iterator

CONFIG = ROOT / 'config'
PROFILE = CONFIG / 'glove_profiles' / 'cyberglove_22.yaml'
SAMPLE_CSV = CONFIG / 'glove_sample_grasp_pinch.csv'
#: Longest a case may run [s]: start-up on a loaded machine; a node still running is killed.
TIMEOUT_S = 60.0
#: Concurrent processes: enough to overlap their start-up, few enough for 2 shared cores.
PARALLEL = 6


@dataclass(frozen=True)
class Case:
    """One bad input: the command, its expected exit code and the text of its error line."""

    id: str
    executable: str
    args: tuple[str, ...]
    code: int
    expected: tuple[str, ...]  # every piece must be in the one error line
    marker: str = '[FATAL]'    # how the error line starts ('' = the command's own prefix)


@dataclass(frozen=True)
class Outcome:
    """What one case's process did."""

    code: int
    output: str


def _params(path: Path, node: str, changes: dict[str, object]) -> str:
    """The node's own config file with ``changes`` (dotted keys) applied, written to ``path``.

    A whole file, not a second file layered on the node's own: rcl keeps the first file's
    value when a later params file gives the same key another type (a wrong type would then
    be dropped silently, see docs/reliability.md).
    """
    document = yaml.safe_load((CONFIG / f'{node}.yaml').read_text())
    for key, value in changes.items():
        section = document[node]['ros__parameters']
        *parents, leaf = key.split('.')
        for parent in parents:
            section = section.setdefault(parent, {})
        section[leaf] = value
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return str(path)


def _write_bag(path: Path) -> None:
    """200 JointState messages at 1 kHz on /hand/joint_states: a small, finished bag."""
    with BagWriter(path, options=WriterOptions(fsync=False)) as writer:
        topic = writer.add_topic('/hand/joint_states', 'sensor_msgs/msg/JointState')
        for index in range(200):
            stamp_ns = 1_000_000_000 + index * 1_000_000
            payload = encode_joint_states(['index_pip'], np.array([stamp_ns]),
                                          np.array([[0.1]]))[0]
            writer.write(topic, stamp_ns, payload)


def _csv(path: Path, extra_row: str = '', header_from: str = '', header_to: str = '') -> str:
    """The sample glove CSV's comment, header and 3 rows, optionally a bad last row/header."""
    lines = SAMPLE_CSV.read_text().splitlines()[:5]
    if header_from:
        lines[1] = lines[1].replace(header_from, header_to, 1)
    if extra_row:
        lines.append(extra_row)
    path.write_text('\n'.join(lines) + '\n')
    return str(path)


def build_cases(tmp: Path) -> list[Case]:
    """Write the bad files into ``tmp`` and return every case of the matrix."""
    cases: list[Case] = []
    missing = str(tmp / 'no_such_params.yaml')

    def params_cases(node: str, rows: list[tuple[str, dict[str, object], tuple[str, ...]]],
                     ) -> None:
        for case_id, changes, expected in rows:
            path = _params(tmp / f'{node}_{case_id}.yaml', node, changes)
            cases.append(Case(f'{node}-{case_id}', node, ('--ros-args', '--params-file', path),
                              2, expected))
        broken = tmp / f'{node}_broken.yaml'
        # A flow sequence that never closes: rcl reports the line of the key (3).
        broken.write_text(f'{node}:\n  ros__parameters:\n    topics: [1\n    other: 2\n')
        cases.append(Case(f'{node}-broken-yaml', node,
                          ('--ros-args', '--params-file', str(broken)), 2,
                          ("Couldn't parse params file", str(broken), 'near line 3')))
        cases.append(Case(f'{node}-missing-params-file', node,
                          ('--ros-args', '--params-file', missing), 2,
                          ("Couldn't parse params file", missing, 'Error opening YAML file')))

    params_cases('hand_sim', [
        ('wrong-type', {'publish_rate': 'fast'},
         ("'publish_rate'", 'must be a number', "'fast'")),
        ('unknown-key', {'publish_rte': 100.0}, ("unknown parameter 'publish_rte'",)),
        ('out-of-range', {'publish_rate': 50000.0},
         ("'publish_rate' = 50000.0 is out of range (0, 20000] Hz",)),
        ('plant-out-of-range', {'plant.motor.current_limit_a': -1.0},
         ('motor.current_limit_a', '-1')),
    ])
    params_cases('joint_controller', [
        ('wrong-type', {'current_limit_a': 'fast'},
         ("'current_limit_a' must be a number in A", "'fast'")),
        ('unknown-key', {'current_limit_b': 1.0}, ("unknown parameter 'current_limit_b'",)),
        ('out-of-range', {'current_limit_a': 500.0},
         ("'current_limit_a' = 500.0 is out of range (0, 100] A",)),
        ('condition-17', {'smc.c2': 100.0},
         ('condition (17) c2 >= 2·sqrt(c1) violated', 'c2 = 100 1/s')),
        ('condition-18', {'smc.c2': 8000.0},
         ('condition (18) c2 < B_m/J_m + R_m/L_m violated', 'c2 = 8000 1/s')),
        ('unknown-joint', {'joints': ['index_pip', 'pinky_pip']},
         ("parameter 'joints'", "'pinky_pip' is not an actuated joint")),
    ])
    params_cases('glove_bridge', [
        ('wrong-type', {'filter_order': 'second'},
         ('parameter filter_order', 'integer 1 or 2', "'second'")),
        ('unknown-key', {'cutof_hz': 5.0}, ('parameter cutof_hz: not a parameter of',)),
        ('out-of-range', {'filter_cutoff_hz': 80.0},
         ('parameter filter_cutoff_hz: must be in (0, 50] Hz',)),
    ])
    params_cases('glove_publisher', [
        ('wrong-type', {'rate_hz': 'fast'}, ('parameter rate_hz', "'fast'")),
        ('unknown-key', {'rate_h': 1.0},
         ('parameter rate_h: not a parameter of glove_publisher',)),
        ('out-of-range', {'rate_hz': 5000.0}, ('parameter rate_hz: must be in [1, 1000] Hz',)),
    ])
    recorder_target = str(tmp / 'never_created_bag')
    params_cases('bag_recorder', [
        ('wrong-type', {'output': recorder_target, 'chunk_max_bytes': 'lots'},
         ("parameter 'chunk_max_bytes'", "expecting type 'INTEGER'")),
        ('unknown-key', {'output': recorder_target, 'chunk_max_byte': 1},
         ("unknown parameter 'chunk_max_byte'",)),
        ('out-of-range', {'output': recorder_target, 'chunk_max_bytes': -5},
         ('chunk_max_bytes must be in [1, 1048576], got -5',)),
    ])
    good_bag = tmp / 'good_bag'
    _write_bag(good_bag)
    params_cases('bag_player', [
        ('wrong-type', {'bag': str(good_bag), 'rate': 'fast'},
         ("parameter 'rate'", "expecting type 'DOUBLE'")),
        ('unknown-key', {'bag': str(good_bag), 'rat': 2.0}, ("unknown parameter 'rat'",)),
        ('out-of-range', {'bag': str(good_bag), 'clock_rate_hz': -1.0},
         ('clock_rate_hz must be > 0, got -1.0',)),
    ])

    # --- glove files: profile, calibration, CSV ------------------------------------------------
    profile_syntax = tmp / 'profile_syntax.yaml'
    profile_syntax.write_text('glove_profile:\n  name: x\n  sensors: [\n')
    profile_range = tmp / 'profile_range.yaml'
    profile_range.write_text(PROFILE.read_text().replace('range: [-0.3, 2.2]',
                                                         'range: [2.2, -0.3]', 1))
    range_line = next(number for number, line in enumerate(
        profile_range.read_text().splitlines(), 1) if 'range: [2.2, -0.3]' in line)
    no_profile = tmp / 'no_profile.yaml'
    for node in ('glove_bridge', 'glove_publisher'):
        base = ('--ros-args', '--params-file', str(CONFIG / f'{node}.yaml'), '-p')
        cases += [
            Case(f'{node}-profile-yaml-syntax', node, (*base, f'profile_file:={profile_syntax}'),
                 2, (f'{profile_syntax}:4', 'invalid YAML')),
            Case(f'{node}-profile-bad-range', node, (*base, f'profile_file:={profile_range}'),
                 2, (f'{profile_range}:{range_line}', 'glove_profile.sensors[5].range',
                     'needs finite lower < upper')),
            Case(f'{node}-profile-missing', node, (*base, f'profile_file:={no_profile}'),
                 2, (str(no_profile),)),
        ]
    bridge = ('--ros-args', '--params-file', str(CONFIG / 'glove_bridge.yaml'), '-p')
    calibrations = {
        'calibration-yaml-syntax': ('glove_calibration:\n  profile: cyberglove_22\n'
                                    '  sensors: {index_pip: {gain: [1\n', (':4', 'invalid YAML')),
        'calibration-unknown-sensor': ('glove_calibration:\n  profile: cyberglove_22\n'
                                       '  sensors:\n    index_toe: {gain: 1.0, offset: 0.0}\n',
                                       (':4', 'glove_calibration.sensors.index_toe',
                                        "'index_toe' is not a sensor")),
        'calibration-zero-gain': ('glove_calibration:\n  profile: cyberglove_22\n'
                                  '  sensors:\n    index_pip: {gain: 0.0, offset: 0.0}\n',
                                  (':4', 'glove_calibration.sensors.index_pip.gain',
                                   'got 0.0')),
    }
    for case_id, (text, expected) in calibrations.items():
        path = tmp / f'{case_id}.yaml'
        path.write_text(text)
        cases.append(Case(f'glove_bridge-{case_id}', 'glove_bridge',
                          (*bridge, f'calibration_file:={path}'), 2,
                          (f'{path}{expected[0]}', *expected[1:])))
    publisher = ('--ros-args', '--params-file', str(CONFIG / 'glove_publisher.yaml'), '-p')
    zero_row = '0.5' + ',0.0' * 23
    csvs = {
        'csv-unknown-sensor': (_csv(tmp / 'header.csv', header_from='time_s,thumb_rotation',
                                    header_to='time_s,thumb_rot'),
                               (':2, column 2', "'thumb_rot'", 'not a sensor')),
        'csv-short-row': (_csv(tmp / 'short.csv', '0.5,1.0'),
                          (':6', 'expected 24 columns, found 2')),
        'csv-time-backwards': (_csv(tmp / 'back.csv', zero_row.replace('0.5', '0.0', 1)),
                               (":6, column 1 ('time_s')", 'strictly increasing')),
        'csv-not-finite': (_csv(tmp / 'nan.csv', '0.5,nan' + ',0.0' * 22),
                           (":6, column 2 ('thumb_rotation')", "'nan' is not finite")),
        'csv-missing': (str(tmp / 'no_such.csv'), (': cannot read glove file',)),
    }
    for case_id, (path_text, expected) in csvs.items():
        cases.append(Case(f'glove_publisher-{case_id}', 'glove_publisher',
                          (*publisher, f'csv_file:={path_text}'), 2,
                          (f'{path_text}{expected[0]}', *expected[1:])))

    # --- bags: missing, truncated, not a bag, broken / missing metadata ------------------------
    truncated = tmp / 'truncated_bag'
    _write_bag(truncated)
    mcap = truncated / 'truncated_bag_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    not_a_bag = tmp / 'not_a_bag'
    not_a_bag.mkdir()
    (not_a_bag / 'notes.txt').write_text('hello\n')
    broken_meta = tmp / 'broken_metadata'
    _write_bag(broken_meta)
    metadata = broken_meta / 'metadata.yaml'
    metadata.write_text(metadata.read_text().replace('message_count: 200\n',
                                                     'message_count: [200\n', 1))
    meta_line = next(number for number, line in enumerate(metadata.read_text().splitlines(), 1)
                     if '[200' in line)
    no_meta = tmp / 'no_metadata'
    _write_bag(no_meta)
    (no_meta / 'metadata.yaml').unlink()
    plain_file = tmp / 'plain_file.bag'
    plain_file.write_text('not a bag\n')
    missing_bag = tmp / 'no_such_bag'
    bag_expectations = {
        'missing': (missing_bag, (f'bag {missing_bag} does not exist',)),
        'truncated': (truncated, (f'cannot read bag {truncated}', 'File end magic is invalid',
                                  'bag-repair')),
        'not-a-bag': (not_a_bag, (f'{not_a_bag} is not a rosbag2 bag',
                                  'no metadata.yaml and no .mcap files')),
        'broken-metadata': (broken_meta, (f'{metadata}', f'line {meta_line}, column')),
        'no-metadata': (no_meta, (f'bag {no_meta} has no metadata.yaml but 1 .mcap file',
                                  'bag-repair')),
        'plain-file': (plain_file, (f'bag {plain_file} is not a directory',)),
    }
    for case_id, (path, expected) in bag_expectations.items():
        cases.append(Case(f'bag_player-bag-{case_id}', 'bag_player', (str(path),), 2,
                          expected))
        # bag-info: 2 for a missing bag, 1 for one it cannot read (it then scans the files
        # and prints what they hold, which is what a user needs next).
        cases.append(Case(f'bag-info-{case_id}', 'dlr-hand', ('bag-info', str(path)),
                          2 if case_id == 'missing' else 1, expected,
                          marker='dlr-hand bag-info:'))
    truncated_place = ('truncated_bag_0.mcap: last record', 'is incomplete',
                       'the data after the last complete chunk is lost')
    cases += [
        Case('analyze-bag-missing', 'dlr-hand', ('analyze', str(missing_bag)), 2,
             (f'bag {missing_bag} does not exist',), marker='dlr-hand analyze:'),
        Case('analyze-bag-not-a-bag', 'dlr-hand', ('analyze', str(not_a_bag)), 2,
             (f'{not_a_bag} holds no .mcap file',), marker='dlr-hand analyze:'),
        # A truncated bag is analysed as far as it is readable (docs/bags.md); the note names
        # the file and the byte where the data ends, and exit code 0 says the rest worked.
        Case('analyze-bag-truncated', 'dlr-hand', ('analyze', str(truncated)), 0,
             truncated_place, marker='dlr-hand analyze: note: truncated_bag_0.mcap'),
    ]
    return cases


def _run_all(cases: list[Case], env: dict[str, str]) -> dict[str, Outcome]:
    """Run every case, ``PARALLEL`` at a time; each one's exit code and combined output."""
    pending = list(cases)
    running: dict[str, tuple[subprocess.Popen[str], float]] = {}
    outcomes: dict[str, Outcome] = {}
    while pending or running:
        while pending and len(running) < PARALLEL:
            case = pending.pop(0)
            running[case.id] = (subprocess.Popen(
                [*command_for(case.executable), *case.args], cwd=ROOT, env=env, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT), time.monotonic())
        for case_id, (process, started_s) in list(running.items()):
            if process.poll() is not None or time.monotonic() - started_s > TIMEOUT_S:
                if process.poll() is None:
                    process.kill()  # a node that did not stop on bad input: the test fails
                output, _ = process.communicate()
                outcomes[case_id] = Outcome(process.returncode, output)
                del running[case_id]
        time.sleep(0.05)
    return outcomes


_CASE_IDS: list[str] = []


@pytest.fixture(scope='module')
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[dict[str, Case],
                                                                          dict[str, Outcome]]]:
    tmp = tmp_path_factory.mktemp('bad_input')
    cases = build_cases(tmp)
    lease = DomainLease()  # the nodes that do get to rclpy.init stay in a domain of our own
    env = {**os.environ, 'ROS_DOMAIN_ID': str(lease.domain_id),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
           'RCUTILS_COLORIZED_OUTPUT': '0'}
    try:
        yield {case.id: case for case in cases}, _run_all(cases, env)
    finally:
        lease.release()
    # bag_recorder refused every bad configuration before creating its target
    assert not (tmp / 'never_created_bag').exists()


def _case_ids() -> list[str]:
    """Case ids without writing files: the matrix is built once more into a scratch dir."""
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        return [case.id for case in build_cases(Path(scratch))]


@pytest.mark.parametrize('case_id', _case_ids())
def test_bad_input_gives_one_clear_error_line(
        outcomes: tuple[dict[str, Case], dict[str, Outcome]], case_id: str) -> None:
    cases, results = outcomes
    case, outcome = cases[case_id], results[case_id]
    assert outcome.code == case.code, outcome.output
    assert 'Traceback' not in outcome.output, outcome.output
    lines = [line for line in outcome.output.splitlines() if line.startswith(case.marker)]
    if case.marker == '[FATAL]':
        assert len(lines) == 1, outcome.output  # ONE line, whatever else rcl logged
    assert lines, outcome.output
    line = lines[0]
    for piece in case.expected:
        assert piece in line, f'{piece!r} not in {line!r}\n{outcome.output}'
