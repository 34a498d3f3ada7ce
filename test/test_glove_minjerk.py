"""Minimum-jerk timing and the built-in glove motions (dlr_hand_sim.glove)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from dlr_hand_control.glove.bridge import BridgeConfig
from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.mapping import HandMapping, row_from_values
from dlr_hand_control.glove.profile import load_profile
from dlr_hand_sim.glove.minjerk import min_jerk, quintic_coefficients, quintic_eval
from dlr_hand_sim.glove.motions import (
    Keyframe,
    KeyframeTrajectory,
    MotionKind,
    MotionSource,
    build_keyframes,
)

ROOT = Path(__file__).resolve().parents[1]
PROFILES = sorted((ROOT / 'config' / 'glove_profiles').glob('*.yaml'))


def test_min_jerk_profile_by_hand():
    # s = 10 t^3 - 15 t^4 + 6 t^5; s(0.25) = 0.15625 - 0.05859375 + 0.005859375
    s, ds, dds = min_jerk([0.0, 0.25, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(s, [0.0, 0.103515625, 0.5, 1.0, 1.0], atol=1e-15)
    # ds = 30 t^2 (1 - t)^2: 30/16 * 9/16 = 1.0546875; peak 1.875 at t = 0.5
    np.testing.assert_allclose(ds, [0.0, 1.0546875, 1.875, 0.0, 0.0], atol=1e-15)
    # dds = 60 t (1 - t)(1 - 2 t): 60 * 0.25 * 0.75 * 0.5 = 5.625
    np.testing.assert_allclose(dds, [0.0, 5.625, 0.0, 0.0, 0.0], atol=1e-15)


def test_quintic_meets_its_boundary_conditions():
    rng = np.random.default_rng(3)
    p0, v0, a0, p1, v1, a1 = rng.normal(size=(6, 4))
    c = quintic_coefficients(p0, v0, a0, p1, v1, a1, 0.7)
    for t, expected in ((0.0, (p0, v0, a0)), (0.7, (p1, v1, a1))):
        for got, want in zip(quintic_eval(c, t), expected, strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)


def test_rest_to_rest_quintic_is_minimum_jerk():
    c = quintic_coefficients(0.2, 0.0, 0.0, 1.2, 0.0, 0.0, 2.0)
    for tau in (0.1, 0.3, 0.5, 0.8):
        s, ds, dds = min_jerk(tau)
        p, v, a = quintic_eval(c, 2.0 * tau)
        assert p == pytest.approx(0.2 + 1.0 * s)
        assert v == pytest.approx(1.0 * ds / 2.0)
        assert a == pytest.approx(1.0 * dds / 4.0)


def test_keyframe_trajectory_timing_phases_and_loop():
    frames = [Keyframe(np.array([1.0]), 1.0, 0.5, 'close'), Keyframe(np.array([0.0]), 1.0, 0.5,
                                                                      'open')]
    trajectory = KeyframeTrajectory([0.0], frames, loop=True)
    assert trajectory.duration_ns == 3_000_000_000
    p, v, _, phase = trajectory.evaluate(500_000_000)
    assert (p[0], v[0], phase) == (pytest.approx(0.5), pytest.approx(1.875), 'close')
    assert trajectory.evaluate(1_200_000_000)[0][0] == 1.0
    assert trajectory.evaluate(2_000_000_000)[3] == 'open'
    # looping: t and t + duration are the same, and the end meets the start
    np.testing.assert_allclose(trajectory.evaluate(3_500_000_000)[0],
                               trajectory.evaluate(500_000_000)[0])
    assert trajectory.evaluate(2_999_999_999)[0][0] == pytest.approx(0.0, abs=1e-12)
    assert not trajectory.finished(10**12)


def test_retarget_from_mid_motion_has_no_jump():
    trajectory = KeyframeTrajectory([0.0], [Keyframe(np.array([1.0]), 1.0, 0.0, 'a')], loop=False)
    t_ns = 400_000_000
    before = trajectory.evaluate(t_ns)
    trajectory.retarget(t_ns, [0.2], 0.8, 'b')
    after = trajectory.evaluate(t_ns)
    for got, want in zip(after[:3], before[:3], strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert after[3] == 'b'
    assert trajectory.evaluate(t_ns + 800_000_000)[0][0] == pytest.approx(0.2)
    assert trajectory.evaluate(t_ns + 5_000_000_000)[0][0] == pytest.approx(0.2)


@pytest.mark.parametrize('path', PROFILES, ids=lambda p: p.stem)
@pytest.mark.parametrize('motion', list(MotionKind))
def test_every_motion_starts_and_ends_flat_inside_the_sensor_ranges(path, motion):
    profile = load_profile(path)
    source = MotionSource(profile, motion, loop=False)
    duration = source.trajectory.duration_ns
    times = np.linspace(0, duration, 400).astype(np.int64)
    values = np.array([source.angles(int(t))[0] for t in times])
    np.testing.assert_allclose(values[0], profile.pose('flat'))
    np.testing.assert_allclose(values[-1], profile.pose('flat'), atol=1e-12)
    assert np.all(values >= profile.lower - 1e-12)
    assert np.all(values <= profile.upper + 1e-12)


def test_a_second_poll_at_the_same_time_gives_no_frame():
    """Two timer callbacks at one simulation time: one frame (the glove samples once)."""
    source = MotionSource(load_profile(PROFILES[0]), MotionKind.POWER_GRASP, loop=False)
    first = source.poll(700_000_000)
    assert len(first) == 1 and first[0].t_ns == 700_000_000
    assert source.poll(700_000_000) == []
    later = source.poll(710_000_000)
    assert len(later) == 1 and later[0].t_ns == 710_000_000
    assert not np.array_equal(later[0].values, first[0].values)  # mid-grasp: it moved


def _cyberglove_mapping() -> HandMapping:
    profile = load_profile(ROOT / 'config' / 'glove_profiles' / 'cyberglove_22.yaml')
    params = yaml.safe_load((ROOT / 'config' / 'glove_bridge.yaml').read_text())
    rows = params['glove_bridge']['ros__parameters']['mapping']['cyberglove_22']
    return HandMapping.from_rows(
        {joint: row_from_values(joint, row.get('sensors', []), row.get('weights', []),
                                row.get('offset_rad', 0.0)) for joint, row in rows.items()},
        profile)


@pytest.mark.parametrize('motion', [kind for kind in MotionKind if kind != MotionKind.SEQUENCE])
def test_motions_are_physically_trackable_after_mapping(motion):
    # Every built-in motion, mapped to the hand, stays below the bridge's default speed and
    # acceleration limits, so the rate limiter does not distort normal motion (and the hand can
    # follow it). Velocities come from the analytic quintics, sampled every 10 ms (a min-jerk
    # peak is flat to 0.1 % over +-5 ms of moves >= 0.35 s, so sampling cannot hide one).
    profile = load_profile(ROOT / 'config' / 'glove_profiles' / 'cyberglove_22.yaml')
    mapping = _cyberglove_mapping()
    trajectory = MotionSource(profile, motion, loop=False).trajectory
    times = np.arange(0, trajectory.duration_ns, 10_000_000)
    speed = max(np.max(np.abs(mapping.matrix @ trajectory.evaluate(int(t))[1])) for t in times)
    accel = max(np.max(np.abs(mapping.matrix @ trajectory.evaluate(int(t))[2])) for t in times)
    config = BridgeConfig()
    assert speed < 0.9 * config.max_joint_speed_rad_s
    assert accel < 0.9 * config.max_joint_accel_rad_s2


def test_motion_source_noise_is_seeded_and_distortion_applies():
    profile = load_profile(PROFILES[0])
    a = MotionSource(profile, MotionKind.OPEN, noise_std_rad=0.01, seed=7)
    b = MotionSource(profile, MotionKind.OPEN, noise_std_rad=0.01, seed=7)
    c = MotionSource(profile, MotionKind.OPEN, noise_std_rad=0.01, seed=8)
    frames_a = [a.poll(k * 10_000_000)[0].values for k in range(5)]
    frames_b = [b.poll(k * 10_000_000)[0].values for k in range(5)]
    frames_c = [c.poll(k * 10_000_000)[0].values for k in range(5)]
    np.testing.assert_array_equal(frames_a, frames_b)
    assert not np.allclose(frames_a, frames_c)
    distorted = MotionSource(profile, MotionKind.OPEN, distortion_gain=[1.1],
                             distortion_offset_rad=[0.05])
    flat = profile.pose('flat')
    np.testing.assert_allclose(distorted.poll(3_000_000_000)[0].values,
                               np.clip(1.1 * flat + 0.05, profile.lower, profile.upper))
    with pytest.raises(GloveError, match='distortion_gain'):
        MotionSource(profile, MotionKind.OPEN, distortion_gain=[1.0, 2.0])
    with pytest.raises(GloveError, match='noise_std_rad'):
        MotionSource(profile, MotionKind.OPEN, noise_std_rad=-1.0)


def test_sequence_concatenates_motions_and_rejects_bad_names():
    profile = load_profile(PROFILES[0])
    grasp = build_keyframes(profile, MotionKind.POWER_GRASP)
    pinch = build_keyframes(profile, MotionKind.PINCH)
    both = build_keyframes(profile, MotionKind.SEQUENCE, sequence=['power_grasp', 'pinch'])
    assert [f.phase for f in both] == [f.phase for f in grasp + pinch]
    with pytest.raises(GloveError, match="motion: 'jump' is not one of"):
        build_keyframes(profile, MotionKind.SEQUENCE, sequence=['jump'])
    with pytest.raises(GloveError, match='time_scale'):
        build_keyframes(profile, MotionKind.OPEN, time_scale=0.0)
    assert MotionKind.parse(' Power_Grasp ') == MotionKind.POWER_GRASP
