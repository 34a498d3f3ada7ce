"""Glove calibration: apply, file round trip, bad files named, and the fit recovering a known
distortion from the calibration motion."""

from __future__ import annotations

import numpy as np
import pytest
from test_glove_helpers import cyberglove, write_tiny

from dlr_hand_control.glove.calibration import (
    Calibration,
    FitKind,
    SensorCalibration,
    fit_calibration,
    interp_extrapolate,
    load_calibration,
    write_calibration,
)
from dlr_hand_control.glove.errors import GloveError, GloveFileError
from dlr_hand_control.glove.profile import CALIBRATION_POSES, load_profile
from dlr_hand_sim.glove.motions import MotionKind, MotionSource


def test_gain_offset_and_table_by_hand(tmp_path):
    profile = load_profile(write_tiny(tmp_path))  # sensors a, b
    calibration = Calibration.from_sensors(profile, {
        'a': SensorCalibration('a', gain=2.0, offset=-0.5),
        'b': SensorCalibration('b', table_raw=(0.0, 1.0, 2.0), table=(0.0, 0.5, 2.5)),
    })
    out = calibration.apply(np.array([1.0, 1.5]))
    assert out[0] == pytest.approx(2.0 * 1.0 - 0.5)
    assert out[1] == pytest.approx(0.5 + 0.5 * 2.0)  # second segment, slope 2
    # past the ends the end segments extrapolate: slope 0.5 below, 2 above
    np.testing.assert_allclose(interp_extrapolate(np.array([-1.0, 3.0]), np.array([0.0, 1.0,
                               2.0]), np.array([0.0, 0.5, 2.5])), [-0.5, 4.5])
    identity = Calibration.identity(profile)
    np.testing.assert_array_equal(identity.apply(np.array([0.3, -0.2])), [0.3, -0.2])


@pytest.mark.parametrize(('kwargs', 'rule'), [
    ({'gain': 0.0}, 'gain'),
    ({'gain': float('nan')}, 'gain'),
    ({'offset': 20.0}, 'offset'),
    ({'table_raw': (0.0, 1.0), 'table': (0.0,)}, 'same length'),
    ({'table_raw': (0.0, 1.0, 0.5), 'table': (0.0, 1.0, 2.0)}, 'strictly increasing'),
    ({'gain': 2.0, 'table_raw': (0.0, 1.0), 'table': (0.0, 1.0)}, 'not both'),
])
def test_bad_sensor_calibrations_are_rejected(kwargs, rule):
    with pytest.raises(GloveError, match=rule):
        SensorCalibration('a', **kwargs)


def test_calibration_file_round_trip(tmp_path):
    profile = cyberglove()
    source = MotionSource(profile, MotionKind.CALIBRATION, noise_std_rad=0.0)
    samples = {pose: np.array([source.profile.pose(pose)] * 3) for pose in CALIBRATION_POSES}
    fits = fit_calibration(profile, samples)
    path = write_calibration(tmp_path / 'cal.yaml', profile, fits, note='test')
    loaded = load_calibration(path, profile)
    assert set(loaded) == set(profile.sensor_names)
    for fit in fits:
        assert loaded[fit.sensor].gain == pytest.approx(fit.gain, abs=1e-9)
        assert loaded[fit.sensor].offset == pytest.approx(fit.offset, abs=1e-9)
    # undistorted input: identity
    assert all(fit.gain == pytest.approx(1.0) and abs(fit.offset) < 1e-9 for fit in fits)


CAL_HEAD = 'glove_calibration:\n  profile: cyberglove_22\n  sensors:\n'
BAD_CALIBRATIONS = [
    ('wrong profile', 'glove_calibration:\n  profile: other\n', 2, "is for glove profile 'other'"),
    ('unknown sensor', CAL_HEAD + '    toe: {gain: 1.0}\n', 4, "'toe' is not a sensor"),
    ('gain text', CAL_HEAD + '    index_mcp: {gain: big}\n', 4, 'must be a number'),
    ('table order', CAL_HEAD + '    index_mcp:\n      table_raw: [0.0, 1.0, 0.5]\n'
     '      table: [0.0, 1.0, 2.0]\n', 5, 'strictly increasing'),
    ('unknown key', CAL_HEAD + '    index_mcp: {gain: 1.0, scale: 2.0}\n', 4, 'unknown key'),
    ('missing top key', 'calibration: {}\n', 1, "missing top-level key 'glove_calibration'"),
]


@pytest.mark.parametrize(('case', 'text', 'line', 'rule'), BAD_CALIBRATIONS,
                         ids=[case[0] for case in BAD_CALIBRATIONS])
def test_bad_calibration_files_name_file_line_and_rule(tmp_path, case, text, line, rule):
    path = tmp_path / 'cal.yaml'
    path.write_text(text)
    with pytest.raises(GloveFileError) as info:
        load_calibration(path, cyberglove())
    assert str(info.value).startswith(f'{path}:{line}:'), str(info.value)
    assert rule in str(info.value)


def _record_calibration(source: MotionSource, frames_per_pose: int) -> dict[str, np.ndarray]:
    """Sample the last second of each pose's 2.5 s hold (the 1.2 s move is over by then)."""
    samples: dict[str, np.ndarray] = {}
    t_ns = 0
    for pose in CALIBRATION_POSES:
        t_ns += 1_200_000_000 + 1_500_000_000
        samples[pose] = np.array([source.poll(t_ns + k * 10_000_000)[0].values
                                  for k in range(frames_per_pose)])
        t_ns += 1_000_000_000
    return samples


def test_fit_recovers_a_per_sensor_distortion():
    # The glove reports raw = g * angle + o; the fit must return gain 1/g and offset -o/g.
    profile = cyberglove()
    gain = np.linspace(0.85, 1.2, profile.size)
    offset = np.linspace(-0.04, 0.06, profile.size)
    source = MotionSource(profile, MotionKind.CALIBRATION, loop=False, noise_std_rad=0.002,
                          seed=11, distortion_gain=gain.tolist(),
                          distortion_offset_rad=offset.tolist())
    fits = fit_calibration(profile, _record_calibration(source, 80))
    by_name = {fit.sensor: fit for fit in fits}
    for index, sensor in enumerate(profile.sensors):
        fit = by_name[sensor.name]
        if sensor.finger == 'wrist':
            # the four poses do not move the wrist: only an offset is identifiable, and it makes
            # the calibrated value at the poses (0) right: raw o -> o + offset = 0
            assert fit.fit == FitKind.OFFSET_ONLY
            assert fit.offset == pytest.approx(-offset[index], abs=1e-3)
            continue
        # noise 0.002 rad over 320 samples: standard errors ~1e-4; 3e-3 is a wide margin that
        # still fails for a wrong sign, a missing inverse or a bias from unsettled poses
        assert fit.fit == FitKind.GAIN_OFFSET
        assert fit.gain == pytest.approx(1.0 / gain[index], abs=3e-3), sensor.name
        assert fit.offset == pytest.approx(-offset[index] / gain[index], abs=3e-3), sensor.name
        assert fit.residual_rms < 0.004


def test_fit_rejects_a_dead_sensor_and_missing_data():
    profile = cyberglove()
    source = MotionSource(profile, MotionKind.CALIBRATION, loop=False)
    samples = _record_calibration(source, 5)
    column = profile.index('index_pip')
    for frames in samples.values():
        frames[:, column] = 0.3  # stuck sensor
    with pytest.raises(GloveError, match="sensor 'index_pip' hardly changed"):
        fit_calibration(profile, samples)
    with pytest.raises(GloveError, match='no pose samples'):
        fit_calibration(profile, {})
    with pytest.raises(GloveError, match="has no pose 'wave'"):
        fit_calibration(profile, {'wave': np.zeros((3, profile.size))})
