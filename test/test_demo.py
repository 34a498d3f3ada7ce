"""`dlr-hand demo` end to end: real processes, a recorded bag, plots and the health verdict."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    return struct.unpack('>II', header[16:24])


@pytest.fixture(scope='module')
def demo_run(tmp_path_factory: pytest.TempPathFactory):
    from ros_helpers import DomainLease

    work = tmp_path_factory.mktemp('demo')
    bag = work / 'bag'
    lease = DomainLease()
    try:
        env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        # 6 s of hand time: the glove sequence runs ~1.9x faster than at the default 15 s,
        # which still closes the fist on the object and opens it again.
        result = subprocess.run(
            [str(BIN / 'dlr-hand'), 'demo', '--duration', '6', '--bag', str(bag),
             '--domain-id', str(lease.domain_id)],
            capture_output=True, text=True, env=env, timeout=400, check=False)
    finally:
        lease.release()
    return result, bag


def test_demo_is_healthy(demo_run):
    result, _ = demo_run
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert '[demo] verdict: HEALTHY' in result.stdout
    assert 'glove: power_grasp' in result.stdout or 'glove: hold' in result.stdout
    # The per-joint table lists every actuated joint; the object is met by flexion joints.
    for joint in ('thumb_mcp', 'index_pip', 'middle_pip', 'ring_pip'):
        assert f'{joint} *' in result.stdout, f'{joint} did not meet the object'


def _stamps(bag, topic: str) -> set[int]:
    """Header stamps [ns] of every message of ``topic`` in the bag, read with mcap_ros2."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    stamps: set[int] = set()
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
                stamps.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    return stamps


def test_demo_bag_holds_the_run(demo_run):
    _, bag = demo_run
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = metadata['rosbag2_bagfile_information']
    assert info['storage_identifier'] == 'mcap'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    # 6 s of glove sequence at 1 kHz (hand time counts from the first glove frame; the bag
    # may also hold some idle steps from before it): one joint and one motor state per step,
    # and four controllers answer each. The glove starts once the recorder listens to it, but
    # the recorder subscribes each topic on the discovery pass (every 0.1 s in the demo) that
    # first sees its publisher: a state topic found one or two passes later (a loaded CI
    # machine: 218 steps) misses those steps.
    assert counts['/hand/joint_states'] >= 6000 - 300
    # The recorder subscribes to each topic as it discovers it, so the two state streams may
    # start a step or two apart; from the later start on, every step is in both.
    assert abs(counts['/hand/motor_states'] - counts['/hand/joint_states']) <= 5
    joint_stamps, motor_stamps = _stamps(bag, '/hand/joint_states'), _stamps(bag,
                                                                          '/hand/motor_states')
    start = max(min(joint_stamps), min(motor_stamps))
    assert ({t for t in joint_stamps if t >= start} == {t for t in motor_stamps if t >= start})
    assert counts['/hand/motor_current_command'] >= 4 * (6000 - 300) * 0.98
    assert counts['/glove/joint_states'] >= 6 * 100 * 0.9  # 100 Hz glove, sim time
    assert counts['/hand/reference'] > 0 and counts['/clock'] >= 6000 - 300
    from mcap.reader import make_reader

    mcap_files = sorted(bag.glob('*.mcap'))
    assert mcap_files
    with mcap_files[0].open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    per_channel = summary.statistics.channel_message_counts
    by_topic = {summary.channels[cid].topic: n for cid, n in per_channel.items()}
    assert by_topic['/hand/joint_states'] == counts['/hand/joint_states']


def test_demo_plots_are_real_pngs(demo_run):
    _, bag = demo_run
    plots = sorted((bag / 'plots').glob('*.png'))
    assert {p.stem for p in plots} >= {'fig7a_hysteresis', 'fig7b_position', 'fig7c_torque',
                                       'fig7d_transition', 'overview'}
    for path in plots:
        width, height = _png_size(path)
        assert width >= 600 and height >= 300, (path, width, height)
        assert path.stat().st_size > 20_000, path  # axes, labels and traces, not a blank


def test_demo_rejects_an_existing_bag(tmp_path):
    existing = tmp_path / 'bag'
    existing.mkdir()
    result = subprocess.run([str(BIN / 'dlr-hand'), 'demo', '--bag', str(existing)],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert 'exists' in result.stderr
