"""Analysis metrics against hand-computed values, end to end on synthetic bags, and the CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from dlr_hand_control import cli
from dlr_hand_control.analysis import (
    AnalysisOptions,
    analyze,
    error_stats,
    fit_impedance,
    load_hand_data,
    mode_switches,
    saturation_time_s,
    sign_changes,
    step_metrics,
    write_plots,
)
from dlr_hand_control.analysis.metrics import hold, infer_current_limit_a
from dlr_hand_control.analysis.synthetic import SyntheticSpec, write_synthetic_bag
from dlr_hand_control.bag import BagMissingError

SPEC = SyntheticSpec(duration_s=4.0, joints=('index_mcp', 'index_pip', 'ring_pip'),
                     torque_noise_nm=0.0005)


@pytest.fixture(scope='module')
def synthetic_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    bag = tmp_path_factory.mktemp('analysis') / 'synthetic'
    return bag, write_synthetic_bag(bag, SPEC)


def test_error_stats_and_hold() -> None:
    stats = error_stats(np.array([1.0, -2.0, 2.0, np.nan]))
    assert stats is not None
    assert stats.rms == pytest.approx(np.sqrt(3.0))
    assert stats.max == 2.0
    assert stats.samples == 3
    assert error_stats(np.array([1.0, 5.0]), np.array([False, False])) is None
    held = hold(np.array([-1, 0, 5, 10, 25]), np.array([0, 10, 20]), np.array([1.0, 2.0, 3.0]))
    assert np.isnan(held[0])
    assert held[1:].tolist() == [1.0, 1.0, 2.0, 3.0]


def test_mode_switches_sign_changes_and_saturation() -> None:
    t = np.arange(6, dtype=float)
    switches = mode_switches(t, np.array([0, 0, 1, 1, 0, 1]))
    assert [(s.t_s, s.to_contact) for s in switches] == [(2.0, True), (4.0, False),
                                                          (5.0, True)]
    # signs without zeros/NaN: + - - + + -  -> three changes
    assert sign_changes(np.array([1.0, -1.0, 0.0, -2.0, 3.0, np.nan, 4.0, -1.0])) == 3
    t = np.arange(10) * 0.1
    current = np.array([0.0, 0.5, 1.0, 2.0, -2.0, 2.0, 1.0, 0.0, 0.0, 2.0])
    # four samples at the limit, each standing for 0.1 s (the last one for the median step)
    assert saturation_time_s(t, current, 2.0) == pytest.approx(0.4)
    assert infer_current_limit_a(current) == 2.0
    assert infer_current_limit_a(np.array([0.1, 0.3, 0.2])) is None


def test_first_order_step_settling_and_no_overshoot() -> None:
    dt, lag, target = 1e-3, 0.05, np.deg2rad(20.0)
    t = np.arange(0, 2.0, dt)
    theta = np.where(t >= 0.5, target * (1 - np.exp(-(t - 0.5) / lag)), 0.0)
    (step,) = step_metrics(t, theta, np.array([0.0, 0.5]), np.array([0.0, target]),
                           settle_band_deg=0.2, ref_duration_s=np.array([0.0, 0.1]))
    # |θ − target| = 20°·exp(−t/lag) ≤ 0.2°  <=>  t ≥ lag·ln(100), first sample after that
    expected = np.ceil(lag * np.log(100.0) / dt) * dt
    assert step.settling_time_s == pytest.approx(expected, abs=1e-9)
    assert step.settling_after_end_s == pytest.approx(expected - 0.1, abs=1e-9)
    assert step.overshoot_deg == 0.0
    assert step.to_deg == pytest.approx(20.0)
    assert step.final_error_deg == pytest.approx(0.0, abs=1e-9)


def test_a_single_reference_is_a_step_from_the_angle_held_at_the_start() -> None:
    dt, lag, start, target = 1e-3, 0.05, np.deg2rad(-5.0), np.deg2rad(20.0)
    t = np.arange(0, 2.0, dt)
    theta = np.where(t >= 0.5, target + (start - target) * np.exp(-(t - 0.5) / lag), start)
    one_reference = (np.array([0.5]), np.array([target]))
    assert step_metrics(t, theta, *one_reference) == ()  # nothing to step from
    (step,) = step_metrics(t, theta, *one_reference, initial_rad=float(theta[0]))
    assert (step.t_s, step.from_deg, step.to_deg) == pytest.approx((0.5, -5.0, 20.0))
    # the same response as with an explicit first reference at the start angle
    (explicit,) = step_metrics(t, theta, np.array([0.0, 0.5]), np.array([start, target]))
    assert step == explicit
    # a reference at the first sample already sets the target: nothing is prepended
    assert step_metrics(t, theta, np.array([0.0]), np.array([target]),
                        initial_rad=float(theta[0])) == ()


def test_underdamped_step_overshoot() -> None:
    dt, zeta, omega, target = 1e-4, 0.3, 40.0, np.deg2rad(10.0)
    t = np.arange(0, 1.5, dt)
    wd = omega * np.sqrt(1 - zeta**2)
    x = 1 - np.exp(-zeta * omega * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2)
                                         * np.sin(wd * t))
    theta = target * x
    (step,) = step_metrics(t, theta, np.array([-1.0, 0.0]), np.array([0.0, target]))
    expected = 10.0 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
    assert step.overshoot_deg == pytest.approx(expected, rel=1e-4)
    assert step.overshoot_percent == pytest.approx(expected * 10.0, rel=1e-4)
    # settled in ±0.2°: the envelope bound exp(−ζωt)/sqrt(1−ζ²) gives an upper limit
    bound = -np.log(0.02 * np.sqrt(1 - zeta**2)) / (zeta * omega)
    assert step.settling_time_s is not None
    assert 0.1 < step.settling_time_s <= bound


def test_steps_need_size_and_hold_and_end_at_contact() -> None:
    t = np.arange(0, 3.0, 1e-3)
    theta = np.zeros_like(t)
    ref_t = np.array([0.0, 0.5, 0.6, 1.0, 2.9])
    ref = np.deg2rad([0.0, 1.0, 5.0, 15.0, 40.0])
    steps = step_metrics(t, theta, ref_t, ref, step_min_deg=2.0, step_hold_s=0.5)
    # 0→1° too small, 1→5° held 0.4 s only, 5→15° counted, 15→40° held 0.1 s only
    assert [s.to_deg for s in steps] == pytest.approx([15.0])
    assert steps[0].settling_time_s is None  # θ never moves
    cut = step_metrics(t, theta, ref_t, ref, step_hold_s=0.5,
                       interruptions_s=np.array([1.2]))
    assert cut == ()  # the hold ends at the contact switch after 0.2 s


def test_impedance_fit_recovers_a_spring_damper_within_5_percent() -> None:
    """A joint pressing into a spring-damper environment, with 2 % torque noise."""
    rng = np.random.default_rng(11)
    dt = 1e-3
    t = np.arange(0, 3.0, dt)
    k, b = 0.57, 0.006  # N·m/rad, N·m·s/rad (570 N·mm/rad, 6 N·mm·s/rad)
    theta_d = 0.30 + 0.05 * np.sin(2 * np.pi * 1.1 * t) + 0.02 * np.sin(2 * np.pi * 3.7 * t)
    theta = 0.28 + 0.01 * np.sin(2 * np.pi * 0.7 * t + 0.4)
    theta_dot_d = np.gradient(theta_d, dt)
    theta_dot = np.gradient(theta, dt)
    tau = k * (theta_d - theta) + b * (theta_dot_d - theta_dot)
    noisy = tau + rng.normal(0.0, 0.02 * np.std(tau), t.size)
    fit = fit_impedance(noisy, theta_d, theta, theta_dot_d, theta_dot)
    assert fit is not None
    assert fit.k_nmm_per_rad == pytest.approx(570.0, rel=0.05)
    assert fit.b_nmm_s_per_rad == pytest.approx(6.0, rel=0.05)
    assert fit.r2 > 0.99
    # θ̇_d − θ̇ proportional to θ_d − θ: B is not identifiable, K alone is fitted.
    x = 0.01 * np.sin(t)
    only_k = fit_impedance(2.0 * x, x, np.zeros_like(x), 3.0 * x, np.zeros_like(x))
    assert only_k is not None
    assert only_k.b_nmm_s_per_rad is None
    assert fit_impedance(tau[:5], theta_d[:5], theta[:5], theta_dot_d[:5], theta_dot[:5]) is None


def test_synthetic_bag_metrics_equal_the_script(synthetic_bag: tuple[Path, object]) -> None:
    bag, truth = synthetic_bag
    data = load_hand_data(bag)
    assert data.problems == ()
    assert data.joints == SPEC.joints
    report = analyze(data)
    for joint in report.joints:
        assert joint.free_error_deg is not None
        assert joint.free_error_deg.rms == pytest.approx(truth.free_rms_deg, rel=1e-9)
        (step,) = joint.steps
        assert step.t_s == pytest.approx(SPEC.step_t_s)
        assert step.settling_time_s == pytest.approx(truth.settling_time_s, abs=1e-9)
        assert step.overshoot_deg == pytest.approx(0.0, abs=1e-9)
        assert [s.t_s for s in joint.mode_switches] == pytest.approx(
            list(truth.mode_switch_times_s))
        assert [s.to_contact for s in joint.mode_switches] == [True, False]
        assert joint.saturation_time_s == pytest.approx(truth.saturation_time_s, abs=1.5e-3)
        assert joint.current_limit_a == SPEC.current_limit_a
        assert joint.current_limit_source == 'bag metadata'
        assert joint.s_sign_changes_per_s == pytest.approx(truth.s_sign_changes_per_s)
        assert joint.contact_time_s == pytest.approx(SPEC.contact_s, abs=2e-3)
        assert joint.impedance is not None
        assert joint.impedance.k_nmm_per_rad == pytest.approx(truth.k_nmm_per_rad, rel=0.05)
        assert joint.impedance.b_nmm_s_per_rad == pytest.approx(truth.b_nmm_s_per_rad,
                                                                rel=0.05)
        assert joint.desired_source == 'fit of τ_d'
        assert joint.desired_impedance is not None
        assert joint.desired_impedance.k_nmm_per_rad == pytest.approx(truth.kd_nmm_per_rad,
                                                                      rel=1e-6)
        assert joint.desired_impedance.b_nmm_s_per_rad == pytest.approx(truth.bd_nmm_s_per_rad,
                                                                        rel=1e-6)
        assert joint.contact_torque_error_nmm is not None
    explicit = analyze(data, AnalysisOptions(kd_nmm_per_rad=500.0, bd_nmm_s_per_rad=5.0,
                                             current_limit_a=10.0))
    first = explicit.joints[0]
    assert first.desired_source == 'option'
    assert first.desired_impedance is not None
    assert first.desired_impedance.k_nmm_per_rad == 500.0
    assert first.saturation_time_s == 0.0
    assert data.counts == {t: c for t, c in truth.messages.items() if t.startswith('/hand')}


def test_missing_topics_are_named_and_the_rest_is_analysed(tmp_path: Path) -> None:
    bag = tmp_path / 'partial'
    write_synthetic_bag(bag, replace(SPEC, glove=False),
                        topics=['/hand/joint_states', '/hand/reference'])
    data = load_hand_data(bag)
    assert any('/hand/controller/state is missing' in p for p in data.problems)
    assert any('/hand/motor_states is missing' in p for p in data.problems)
    report = analyze(data)
    joint = report.joint('index_pip')
    assert len(joint.steps) == 1
    assert joint.free_error_deg is not None
    assert joint.mode_switches == ()
    assert joint.impedance is None
    assert any('no controller state' in n for n in joint.notes)


def test_truncated_bag_is_analysed_up_to_its_last_chunk(tmp_path: Path) -> None:
    bag = tmp_path / 'cut'
    write_synthetic_bag(bag, replace(SPEC, glove=False))
    (bag / 'metadata.yaml').unlink()
    file = next(bag.glob('*.mcap'))
    file.write_bytes(file.read_bytes()[: int(file.stat().st_size * 0.6)])
    data = load_hand_data(bag)
    assert any('no metadata.yaml' in p for p in data.problems)
    assert any('incomplete' in p or 'without DataEnd' in p for p in data.problems)
    assert 0 < data.counts['/hand/joint_states'] < 4000
    report = analyze(data)
    assert report.joint('index_pip').steps  # the step at 0.5 s is in the first part


def test_plots_are_labelled_pngs(synthetic_bag: tuple[Path, object], tmp_path: Path) -> None:
    bag, _ = synthetic_bag
    paths = write_plots(load_hand_data(bag), tmp_path / 'plots')
    assert [p.name for p in paths] == ['fig7a_hysteresis.png', 'fig7b_position.png',
                                       'fig7c_torque.png', 'fig7d_transition.png',
                                       'overview.png']
    for path in paths:
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        image = imread(path)
        assert image.shape[0] >= 250 and image.shape[1] >= 500  # overview: one row here
        assert image.std() > 0.05  # not a blank canvas


def test_cli_analyze_json_and_errors(synthetic_bag: tuple[Path, object], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    bag, truth = synthetic_bag
    assert cli.main(['analyze', str(bag), '--json', '--joints', 'index_pip']) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[1].startswith('joint')
    assert any(line.startswith('index_pip ') for line in out)
    document = json.loads(out[-1])
    joint = document['joints']['index_pip']
    assert list(document['joints']) == ['index_pip']
    assert joint['mode_switch_count'] == 2
    assert joint['k_fit_nmm_per_rad'] == pytest.approx(truth.k_nmm_per_rad, rel=0.05)
    assert joint['steps'][0]['settling_time_s'] == pytest.approx(truth.settling_time_s)
    assert document['plots'] == []
    assert cli.main(['analyze', str(tmp_path / 'missing')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    with pytest.raises(BagMissingError):
        load_hand_data(tmp_path / 'missing')


@pytest.mark.parametrize('experiment', ['fig7b', 'fig7d'])
def test_analysis_of_an_offline_experiment_agrees_with_its_own_metrics(
        experiment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The producer side (dlr-hand experiment --bag) and the analysis share the encoding."""
    bag = tmp_path / experiment
    cli.main(['experiment', experiment, '--offline', '--bag', str(bag), '--json'])
    own = json.loads(capsys.readouterr().out.strip().splitlines()[-1])['metrics']
    joint = analyze(load_hand_data(bag, joints=['index_pip'])).joint('index_pip')
    if experiment == 'fig7b':
        (step,) = joint.steps
        assert step.to_deg == pytest.approx(20.0)
        assert step.overshoot_deg == pytest.approx(own['overshoot_deg'], abs=1e-6)
        assert step.final_error_deg == pytest.approx(own['final_error_deg'], abs=1e-3)
        assert step.settling_after_end_s == pytest.approx(own['settle_after_reference_end_s'],
                                                          abs=2e-3)
        assert joint.mode_switches == ()
    else:
        switches = [(s.t_s, s.to_contact) for s in joint.mode_switches]
        assert switches == [(pytest.approx(own['switch_to_contact_s'], abs=1e-6), True),
                            (pytest.approx(own['switch_to_free_s'], abs=1e-6), False)]
        assert joint.impedance is not None
        assert joint.desired_impedance is not None
        assert joint.impedance.k_nmm_per_rad == pytest.approx(
            joint.desired_impedance.k_nmm_per_rad, rel=0.05)
