"""Glove CSV files: exact round trip, column order, replay timing, malformed files named by
line and column."""

from __future__ import annotations

import numpy as np
import pytest
from test_glove_helpers import ROOT, write_tiny

from dlr_hand_control.glove.errors import GloveFileError
from dlr_hand_control.glove.profile import load_profile
from dlr_hand_control.glove.source import GloveSample, GloveSource
from dlr_hand_sim.glove.csvfile import (
    CsvSource,
    format_time_s,
    parse_time_ns,
    read_glove_csv,
    write_glove_csv,
)
from dlr_hand_sim.glove.motions import MotionKind, MotionSource


def test_time_is_exact_to_the_nanosecond():
    for t_ns in (0, 1, 10_000_000, 123_456_789_012, 3_000_000_001):
        assert parse_time_ns(format_time_s(t_ns)) == t_ns
    assert parse_time_ns('0.1') == 100_000_000
    assert parse_time_ns(' 2.5e-3 ') == 2_500_000
    with pytest.raises(ValueError, match='not a number'):
        parse_time_ns('abc')


def test_round_trip_is_exact(tmp_path):
    profile = load_profile(ROOT / 'config' / 'glove_profiles' / 'cyberglove_22.yaml')
    source = MotionSource(profile, MotionKind.TAPPING, noise_std_rad=0.003, seed=2)
    samples = [source.poll(5_000_000_000 + k * 9_999_937)[0] for k in range(50)]
    path = write_glove_csv(tmp_path / 'g.csv', profile, samples, comment='two\nlines')
    recording = read_glove_csv(path, profile)
    np.testing.assert_array_equal(recording.values, [s.values for s in samples])
    np.testing.assert_array_equal(recording.times_ns, [s.t_ns - samples[0].t_ns
                                                       for s in samples])
    assert recording.phases == tuple(s.phase for s in samples)
    assert path.read_text().startswith('# two\n# lines\ntime_s,thumb_rotation,')


def test_columns_in_any_order_are_reordered_to_the_profile(tmp_path):
    profile = load_profile(write_tiny(tmp_path))
    path = tmp_path / 'g.csv'
    path.write_text('time_s,b,a\n0.0,0.1,1.0\n0.01,0.2,1.5\n')
    recording = read_glove_csv(path, profile)
    np.testing.assert_array_equal(recording.values, [[1.0, 0.1], [1.5, 0.2]])
    assert recording.phases is None


def test_csv_source_replays_in_time_and_loops(tmp_path):
    profile = load_profile(write_tiny(tmp_path))
    path = tmp_path / 'g.csv'
    path.write_text('time_s,a,b\n0.0,0.0,0.0\n0.01,0.1,0.0\n0.02,0.2,0.0\n')
    source = CsvSource(read_glove_csv(path, profile), loop=True)
    assert isinstance(source, GloveSource)
    assert [s.t_ns for s in source.poll(15_000_000)] == [0, 10_000_000]
    assert [s.t_ns for s in source.poll(15_000_000)] == []
    # period = last time + median interval = 30 ms: the loop keeps the 10 ms rate
    assert [s.t_ns for s in source.poll(45_000_000)] == [20_000_000, 30_000_000, 40_000_000]
    once = CsvSource(read_glove_csv(path, profile), loop=False)
    assert len(once.poll(10**12)) == 3
    assert once.finished(10**12)


def test_shipped_sample_file_loads():
    profile = load_profile(ROOT / 'config' / 'glove_profiles' / 'cyberglove_22.yaml')
    files = sorted((ROOT / 'config').glob('glove_*.csv'))
    assert files, 'a sample glove recording ships in config/'
    for path in files:
        recording = read_glove_csv(path, profile)
        intervals = np.diff(recording.times_ns) * 1e-9
        assert recording.times_ns.size > 100
        assert np.median(intervals) == pytest.approx(0.01, rel=0.05)  # a 100 Hz recording
        assert recording.phases and 'power_grasp' in recording.phases


HEADER = 'time_s,a,b\n'
BAD_FILES = [
    ('empty', '', 1, None, 'empty glove file'),
    ('header only', '# c\n' + HEADER, 2, None, 'no frames'),
    ('first column', 'a,time_s,b\n0.0,0.0,0.0\n', 1, "column 1 ('a')", f'must be {"time_s"!r}'),
    ('unknown column', 'time_s,a,b,c\n', 1, "column 4 ('c')", 'not a sensor'),
    ('duplicate column', 'time_s,a,a,b\n', 1, "column 3 ('a')", 'duplicate column'),
    ('missing column', 'time_s,a\n0.0,0.0\n', 1, None, 'missing column(s) for sensor(s) b'),
    ('short row', HEADER + '0.0,0.0,0.0\n0.01,0.0\n', 3, None, 'expected 3 columns, found 2'),
    ('not a number', HEADER + '0.0,0.0,0.0\n0.01,x1,0.0\n', 3, "column 2 ('a')",
     "'x1' is not a number"),
    ('nan', HEADER + '0.0,0.0,nan\n', 2, "column 3 ('b')", 'not finite'),
    ('bad time', HEADER + 'soon,0.0,0.0\n', 2, "column 1 ('time_s')", 'not a number'),
    ('time backwards', HEADER + '0.0,0.0,0.0\n0.02,0.0,0.0\n0.01,0.0,0.0\n', 4,
     "column 1 ('time_s')", 'strictly increasing'),
    ('out of range', HEADER + '0.0,0.0,0.0\n0.01,0.0,0.7\n', 3, "column 3 ('b')",
     'outside the sensor range [-0.5, 0.5]'),
]


@pytest.mark.parametrize(('case', 'text', 'line', 'column', 'rule'), BAD_FILES,
                         ids=[case[0] for case in BAD_FILES])
def test_malformed_files_name_line_and_column(tmp_path, case, text, line, column, rule):
    profile = load_profile(write_tiny(tmp_path))
    path = tmp_path / 'g.csv'
    path.write_text(text)
    with pytest.raises(GloveFileError) as info:
        read_glove_csv(path, profile)
    message = str(info.value)
    assert message.startswith(f'{path}:{line}'), message
    if column:
        assert f'{path}:{line}, {column}' in message, message
    assert rule in message, message


def test_unreadable_files_are_named(tmp_path):
    profile = load_profile(write_tiny(tmp_path))
    with pytest.raises(GloveFileError, match='cannot read glove file'):
        read_glove_csv(tmp_path / 'missing.csv', profile)
    binary = tmp_path / 'b.csv'
    binary.write_bytes(b'time_s,a,b\n\xff\xfe\n')
    with pytest.raises(GloveFileError, match='not a UTF-8 text file'):
        read_glove_csv(binary, profile)


def test_samples_view_of_a_recording(tmp_path):
    profile = load_profile(write_tiny(tmp_path))
    samples = [GloveSample(t_ns=5 + k, values=np.array([0.1 * k, 0.0]), phase='p')
               for k in range(3)]
    recording = read_glove_csv(write_glove_csv(tmp_path / 'g.csv', profile, samples), profile)
    assert [s.t_ns for s in recording.samples()] == [0, 1, 2]
    assert recording.samples()[2].phase == 'p'
