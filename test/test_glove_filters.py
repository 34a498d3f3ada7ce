"""Bridge signal conditioning against hand-computed values: deadband, low-pass, differences,
rate limiter (dlr_hand_control.glove.filters)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.filters import (
    BUTTERWORTH_DAMPING,
    Deadband,
    DifferenceEstimator,
    FilterOrder,
    LowPassFilter,
    RateLimiter,
    first_order_alpha,
    second_order_transition,
)

# Exact discretisations are compared with closed forms at double precision; 1e-12 leaves room
# for a few roundings only.
EXACT = 1e-12


def test_first_order_alpha_and_step_response_by_hand():
    # fc = 10 Hz, dt = 10 ms: alpha = 1 - exp(-2 pi 10 0.01) = 1 - exp(-0.2 pi) = 0.4665119...
    alpha = first_order_alpha(10.0, 0.01)
    assert alpha == pytest.approx(1.0 - math.exp(-0.2 * math.pi), abs=EXACT)
    assert alpha == pytest.approx(0.466512, abs=1e-6)
    lowpass = LowPassFilter(2, FilterOrder.FIRST, 10.0)
    first = lowpass.step(np.array([1.0, -2.0]), 0.01)
    second = lowpass.step(np.array([1.0, -2.0]), 0.01)
    np.testing.assert_allclose(first, [0.466512, -0.933024], atol=1e-6)
    # after k steps of a unit step: 1 - (1 - alpha)^k; (1 - alpha)^2 = exp(-0.4 pi) = 0.2846...
    np.testing.assert_allclose(second, [1 - math.exp(-0.4 * math.pi),
                                        -2 * (1 - math.exp(-0.4 * math.pi))], atol=EXACT)


def _butterworth_step(t_s: float, cutoff_hz: float, zeta: float) -> float:
    omega = 2 * math.pi * cutoff_hz
    sigma, omega_d = zeta * omega, omega * math.sqrt(1 - zeta**2)
    return 1 - math.exp(-sigma * t_s) * (math.cos(omega_d * t_s)
                                         + sigma / omega_d * math.sin(omega_d * t_s))


def test_second_order_step_response_equals_the_continuous_one_at_the_samples():
    # A step is a zero-order-hold input, so the exact discretisation must hit the continuous
    # step response 1 - e^(-sigma t)(cos wd t + sigma/wd sin wd t) at every sample.
    lowpass = LowPassFilter(1, FilterOrder.SECOND, 8.0, BUTTERWORTH_DAMPING)
    for k in range(1, 40):
        out = lowpass.step(np.array([1.0]), 0.01)
        assert out[0] == pytest.approx(_butterworth_step(0.01 * k, 8.0, BUTTERWORTH_DAMPING),
                                       abs=EXACT)
    # Butterworth overshoot is exp(-pi zeta / sqrt(1 - zeta^2)) = 4.32 %
    peak = max(_butterworth_step(t, 8.0, BUTTERWORTH_DAMPING) for t in np.linspace(0, 0.2, 2001))
    assert peak == pytest.approx(1.0432, abs=1e-4)


def test_second_order_is_exact_for_any_frame_interval():
    # Semigroup property: steps of 7 ms then 13 ms equal one step of 20 ms (glove jitter does
    # not change the filter's response, only when it is sampled).
    a = LowPassFilter(3, FilterOrder.SECOND, 10.0)
    b = LowPassFilter(3, FilterOrder.SECOND, 10.0)
    u = np.array([1.0, 0.5, -0.25])
    a.step(u, 0.007)
    a.step(u, 0.013)
    b.step(u, 0.020)
    np.testing.assert_allclose(a.position, b.position, atol=EXACT)
    np.testing.assert_allclose(a.velocity, b.velocity, atol=EXACT)


def test_critically_damped_transition_matches_its_closed_form():
    # zeta = 1: exp(A t) = e^(-w t) [[1 + w t, t], [-w^2 t, 1 - w t]]
    w, t = 2 * math.pi * 5.0, 0.01
    p11, p12, p21, p22 = second_order_transition(5.0, 1.0, t)
    decay = math.exp(-w * t)
    assert (p11, p12, p21, p22) == pytest.approx(
        (decay * (1 + w * t), decay * t, -decay * w * w * t, decay * (1 - w * t)), abs=EXACT)


def test_lowpass_rejects_bad_settings_and_reconfigures_bumplessly():
    with pytest.raises(GloveError, match='filter_cutoff_hz'):
        LowPassFilter(1, FilterOrder.SECOND, 0.0)
    with pytest.raises(GloveError, match='filter_damping'):
        LowPassFilter(1, FilterOrder.SECOND, 5.0, 1.5)
    lowpass = LowPassFilter(1, FilterOrder.SECOND, 5.0)
    for _ in range(10):
        before = lowpass.step(np.array([1.0]), 0.01)
    lowpass.configure(FilterOrder.FIRST, 20.0, BUTTERWORTH_DAMPING)
    after = lowpass.step(np.array([1.0]), 0.01)
    # The state is kept: the output continues from where it was, towards the input.
    assert before[0] < after[0] <= 1.0
    assert after[0] == pytest.approx(before[0] + first_order_alpha(20.0, 0.01) * (1 - before[0]))


def test_deadband_is_a_backlash_band():
    band = Deadband(2, 0.01)
    band.reset(np.array([0.0, 0.0]))
    np.testing.assert_allclose(band.step(np.array([0.005, -0.02])), [0.0, -0.01])
    np.testing.assert_allclose(band.step(np.array([0.03, -0.015])), [0.02, -0.01])
    np.testing.assert_allclose(band.step(np.array([0.025, 0.0])), [0.02, -0.01])


def test_difference_estimator_by_hand_and_on_a_ramp():
    # ramp of 2 rad/s sampled every 10 ms, velocity cutoff 20 Hz:
    # first estimate = alpha * 2 with alpha = 1 - exp(-0.4 pi) = 0.715390...
    estimator = DifferenceEstimator(1, 20.0)
    estimator.reset(np.array([0.0]))
    first = estimator.step(np.array([0.02]), 0.01)
    assert first[0] == pytest.approx(2 * (1 - math.exp(-0.4 * math.pi)), abs=EXACT)
    for k in range(2, 30):
        out = estimator.step(np.array([0.02 * k]), 0.01)
    assert out[0] == pytest.approx(2.0, abs=1e-9)


def test_rate_limiter_step_response_by_hand():
    # From rest towards 1 rad, v_max 2 rad/s, a_max 50 rad/s^2, T 10 ms: the speed grows by
    # a T = 0.5 rad/s per step, so r_k = a T^2 k (k + 1) / 2 = 0.005, 0.015, 0.030 rad ...
    limiter = RateLimiter(1, 2.0, 50.0, 0.01)
    limiter.reset(np.array([0.0]))
    target = np.array([1.0])
    positions = [limiter.step(target)[0] for _ in range(3)]
    assert positions == pytest.approx([0.005, 0.015, 0.030], abs=EXACT)
    assert limiter.limited
    for _ in range(200):
        positions.append(limiter.step(target)[0])
    steps = np.diff([0.0, *positions])
    speeds = steps / 0.01
    assert np.max(np.abs(steps)) <= 2.0 * 0.01 + EXACT  # speed bound
    assert np.max(np.abs(np.diff([0.0, *speeds]))) <= 50.0 * 0.01 + 1e-9  # acceleration bound
    assert positions[-1] == pytest.approx(1.0, abs=1e-9)
    # braking along the discrete braking curve does not overshoot this step at all; for any
    # gap the overshoot stays below one acceleration step a T^2 (checked over many gaps)
    assert max(positions) <= 1.0 + EXACT
    gaps = np.linspace(0.001, 3.0, 97)  # one joint per gap: the limiter is vectorised
    many = RateLimiter(gaps.size, 2.0, 50.0, 0.01)
    many.reset(np.zeros_like(gaps))
    worst = np.max([many.step(gaps) for _ in range(300)], axis=0)
    assert np.all(worst <= gaps + 50.0 * 0.01**2)
    np.testing.assert_allclose(many.position, gaps, atol=1e-9)


def test_rate_limiter_reproduces_a_feasible_target_exactly():
    # 0.3 (1 - cos 2 pi t) starts at rest and needs at most 1.9 rad/s and 12 rad/s^2: inside
    # the limits, so the limiter (which starts at rest) must not alter it at all.
    limiter = RateLimiter(1, 3.0, 40.0, 0.01)
    t = np.arange(300) * 0.01
    target = 0.3 * (1.0 - np.cos(2 * np.pi * t))
    limiter.reset(target[:1])
    out = [limiter.step(target[k : k + 1])[0] for k in range(t.size)]
    np.testing.assert_allclose(out, target, atol=1e-12)
    assert not limiter.limited


def test_rate_limiter_clamp_stops_the_joint():
    limiter = RateLimiter(2, 3.0, 40.0, 0.01)
    limiter.reset(np.array([0.0, 0.0]))
    for _ in range(20):
        limiter.step(np.array([1.0, 0.1]))
    limiter.clamp(np.array([-1.0, -1.0]), np.array([0.05, 1.0]))
    assert limiter.position[0] == 0.05
    assert limiter.velocity[0] == 0.0
