"""Quintic reference generation: boundary conditions, derivatives, retargeting, bounds."""

from __future__ import annotations

import numpy as np
import pytest

from dlr_hand_control.control import (
    JointReference,
    QuinticTrajectory,
    evaluate,
    quintic_coefficients,
    rest_to_rest_duration_s,
    retarget,
)


def _random_boundaries(rng: np.random.Generator, count: int):
    start = tuple(rng.uniform(-1.0, 1.0, count) * scale for scale in (1.0, 2.0, 20.0))
    end = tuple(rng.uniform(-1.0, 1.0, count) * scale for scale in (1.0, 2.0, 20.0))
    return start, end, rng.uniform(0.02, 2.0, count)


def test_quintic_meets_position_speed_and_acceleration_at_both_ends():
    rng = np.random.default_rng(11)
    start, end, duration = _random_boundaries(rng, 12)
    trajectory = QuinticTrajectory(quintic_coefficients(start, end, duration), np.zeros(12),
                                   duration, np.zeros(12))
    at_start = evaluate(trajectory, 0.0)
    # At τ = T exactly (the segment's last sample, not the hold after it).
    c = trajectory.coefficients
    powers = np.stack([duration**k for k in range(6)])
    end_position = np.sum(c * powers, axis=0)
    end_velocity = np.sum(c[1:] * np.arange(1, 6)[:, None] * powers[:5], axis=0)
    end_acceleration = np.sum(c[2:] * np.array([2, 6, 12, 20])[:, None] * powers[:4], axis=0)
    # Tolerance 1e-9: the values are O(1..20) and the coefficients exact to rounding.
    for got, want in zip(at_start[:3], start, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    for got, want in zip((end_position, end_velocity, end_acceleration), end, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_speed_acceleration_and_jerk_are_the_derivatives_of_position():
    start = (np.array([0.1]), np.array([0.5]), np.array([-3.0]))
    end = (np.array([0.4]), np.array([-0.2]), np.array([1.0]))
    duration = np.array([0.3])
    trajectory = QuinticTrajectory(quintic_coefficients(start, end, duration), np.zeros(1),
                                   duration, np.zeros(1))
    h = 1e-6
    for t in (0.05, 0.15, 0.25):
        before, now, after = (evaluate(trajectory, t + dt) for dt in (-h, 0.0, h))
        # Central differences: error O(h²·d³x) ≈ 1e-12·1e4, so 1e-5 relative is generous.
        for lower, upper, derivative in (
                (before.position_rad, after.position_rad, now.velocity_rad_s),
                (before.velocity_rad_s, after.velocity_rad_s, now.acceleration_rad_s2),
                (before.acceleration_rad_s2, after.acceleration_rad_s2, now.jerk_rad_s3)):
            np.testing.assert_allclose((upper - lower) / (2 * h), derivative, rtol=1e-5)


def test_after_the_segment_the_reference_rests_at_its_end_and_carries_the_effort():
    trajectory = QuinticTrajectory.hold(np.zeros(2))
    target = JointReference(np.array([0.2, -0.1]), np.zeros(2), np.zeros(2), np.zeros(2),
                            np.array([0.01, 0.0]))
    trajectory = retarget(trajectory, 1.0, target, 0.5)
    after = evaluate(trajectory, 2.0)
    np.testing.assert_allclose(after.position_rad, [0.2, -0.1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(after.velocity_rad_s, 0.0)
    np.testing.assert_array_equal(after.effort_nm, [0.01, 0.0])
    before = evaluate(trajectory, 0.5)
    np.testing.assert_array_equal(before.position_rad, 0.0)


def test_retarget_mid_segment_continues_smoothly_and_masks_joints():
    trajectory = retarget(QuinticTrajectory.hold(np.zeros(3)), 0.0,
                          JointReference.hold([0.3, 0.3, 0.3]), 0.4)
    present = evaluate(trajectory, 0.1)
    moved = retarget(trajectory, 0.1, JointReference.hold([-0.1, -0.1, -0.1]), 0.2,
                     mask=np.array([True, False, True]))
    continued = evaluate(moved, 0.1)
    for got, want in zip(continued[:3], present[:3], strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    end = evaluate(moved, 0.3)
    np.testing.assert_allclose(end.position_rad[[0, 2]], -0.1, atol=1e-12)
    # The unmasked joint keeps its original segment.
    np.testing.assert_allclose(end.position_rad[1], evaluate(trajectory, 0.3).position_rad[1])


def test_zero_duration_is_stretched_instead_of_dividing_by_zero():
    trajectory = retarget(QuinticTrajectory.hold(np.zeros(1)), 0.0, JointReference.hold([0.01]),
                          0.0)
    sample = evaluate(trajectory, 0.0005)
    assert np.all(np.isfinite(sample.position_rad))
    assert evaluate(trajectory, 0.002).position_rad[0] == pytest.approx(0.01)


def test_rest_to_rest_duration_respects_every_bound():
    bounds = {'max_velocity_rad_s': 0.8, 'max_acceleration_rad_s2': 5.0, 'max_jerk_rad_s3': 100.0}
    for distance in (0.01, 0.35, 1.5):
        duration = float(rest_to_rest_duration_s(distance, **bounds))
        trajectory = retarget(QuinticTrajectory.hold(np.zeros(1)), 0.0,
                              JointReference.hold([distance]), duration)
        samples = [evaluate(trajectory, t) for t in np.linspace(0.0, duration, 2001)[:-1]]
        peak = [max(abs(float(getattr(s, name)[0])) for s in samples)
                for name in ('velocity_rad_s', 'acceleration_rad_s2', 'jerk_rad_s3')]
        limits = list(bounds.values())
        # 1e-9 relative slack for rounding; the binding bound is met with equality.
        assert all(p <= limit * (1 + 1e-9) for p, limit in zip(peak, limits, strict=True))
        assert max(p / limit for p, limit in zip(peak, limits, strict=True)) > 0.99
