"""Robustness sweep (issue 10): sampling, the PID baseline, engines, results file and resume,
failures, the report, and the measurement itself (SMC vs PID over perturbed plants).

Cost: one fig7b run is about 0.02 s of CPU with the SMC (compiled offline loop; 0.7 s with the
numpy runner) and 0.4 s with the PID (numpy runner). The 32-plant sweep runs once (module
fixture, 2 worker processes) and several tests read it; the other sweeps are 2-16 samples.
Results are compared exactly (the simulation is deterministic; the same code runs in every
engine), except the wall time of a run, which is not part of a result.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dlr_hand_control.cli import main
from dlr_hand_control.control import JointReference, load_controller_config
from dlr_hand_control.experiments import run_experiment
from dlr_hand_control.sweep import (
    PARAMETERS,
    ControllerKind,
    DaskEngine,
    InlineEngine,
    PidController,
    PidGains,
    PlantSample,
    ProcessPoolEngine,
    ResultsFileError,
    SampleTask,
    SamplingMethod,
    SweepError,
    SweepParameter,
    SweepSpec,
    draw_samples,
    format_report,
    pid_factory,
    plan_tasks,
    read_results,
    report_json,
    run_sample,
    run_sweep,
    summarise,
)
from dlr_hand_control.sweep.pid import LIMIT_CYCLE_PP_DEG, itae_deg_s2, tail_peak_to_peak_deg
from dlr_hand_control.sweep.report import distribution, summarise_controller
from dlr_hand_control.sweep.results import ResultsWriter, check_header, result_to_json
from dlr_hand_control.sweep.sampling import analysis_factors, design_bounds_ranges
from dlr_hand_control.sweep.tasks import check_recording, worker_failure
from dlr_hand_sim.plant import build_plant_params

SMC, PID = ControllerKind.SMC, ControllerKind.PID
BOTH = (SMC, PID)
SAMPLES = 32
SPREAD = 0.3


def _spec(samples: int, *, controllers=BOTH, spread: float = SPREAD, seed: int = 0,
          method: SamplingMethod = SamplingMethod.UNIFORM, **kwargs) -> SweepSpec:
    return SweepSpec('fig7b', controllers, samples, spread, seed, method, **kwargs)


def _canonical(results):
    """Results as their JSON lines without the wall time (NaN-safe comparison)."""
    lines = []
    for result in results:
        line = result_to_json(result)
        del line['elapsed_s']
        lines.append(line)
    return lines


@pytest.fixture(scope='module')
def sweep32(tmp_path_factory):
    """fig7b, 32 plants, ±30 %, uniform, seed 0, SMC and PID, on 2 worker processes."""
    path = tmp_path_factory.mktemp('sweep32') / 'fig7b.jsonl'
    engine = ProcessPoolEngine(2)
    try:
        outcome = run_sweep(_spec(SAMPLES), engine=engine, results_path=path, progress=False)
    finally:
        engine.close()
    return outcome


@pytest.fixture(scope='module')
def nominal_fig7b():
    return run_experiment('fig7b')


@pytest.fixture(scope='module')
def nominal_pid_fig7b():
    return run_experiment('fig7b', controller_factory=pid_factory())


# --- sampling ---------------------------------------------------------------------------------


def test_uniform_samples_are_seeded_per_index_and_stay_within_the_spread():
    eight = draw_samples(8, spread=0.3, seed=7, method=SamplingMethod.UNIFORM)
    four = draw_samples(4, spread=0.3, seed=7, method=SamplingMethod.UNIFORM)
    assert eight[:4] == four           # a sample depends on (seed, index) only
    assert draw_samples(4, spread=0.3, seed=8, method=SamplingMethod.UNIFORM) != four
    factors = np.array([[f for _, f in s.factors] for s in eight])
    assert factors.shape == (8, len(PARAMETERS))
    assert np.all((factors >= 0.7) & (factors <= 1.3))
    assert len(np.unique(factors)) == factors.size
    zero = draw_samples(3, spread=0.0, seed=7, method=SamplingMethod.LHS)
    assert all(f == 1.0 for s in zero for _, f in s.factors)


def test_latin_hypercube_puts_one_sample_in_each_stratum_of_every_parameter():
    count = 16
    samples = draw_samples(count, spread=0.5, seed=3, method=SamplingMethod.LHS)
    assert samples == draw_samples(count, spread=0.5, seed=3, method=SamplingMethod.LHS)
    factors = np.array([[f for _, f in s.factors] for s in samples])
    strata = np.floor((factors - 0.5) / 1.0 * count).astype(int)   # factor range [0.5, 1.5)
    for column in range(len(PARAMETERS)):
        assert sorted(strata[:, column]) == list(range(count))


def test_a_sample_builds_the_perturbed_plant_and_fig7b_keeps_the_obstacle_nominal():
    sample = draw_samples(1, spread=0.3, seed=1, method=SamplingMethod.UNIFORM)[0]
    params = sample.plant_params()
    assert params.motor.rotor_inertia_kg_m2[0] == pytest.approx(
        1.62e-7 * sample.factor(SweepParameter.J_M), rel=1e-12)
    assert params.transmission.backlash_rad[5] == pytest.approx(
        math.radians(2.0) * sample.factor(SweepParameter.BACKLASH), rel=1e-12)
    assert sample.obstacle_stiffness_nm_per_rad == pytest.approx(
        150.0 * sample.factor(SweepParameter.OBSTACLE_STIFFNESS))
    tasks = plan_tasks(_spec(3))
    assert [t.key for t in tasks] == [(0, 'smc'), (0, 'pid'), (1, 'smc'), (1, 'pid'),
                                      (2, 'smc'), (2, 'pid')]
    assert all(t.sample.factor(SweepParameter.OBSTACLE_STIFFNESS) == 1.0 for t in tasks)
    ratios = analysis_factors(sample.factors)
    assert ratios['B_m/K_I'] == pytest.approx(
        sample.factor(SweepParameter.B_M) / sample.factor(SweepParameter.K_I))


def test_design_bounds_mode_draws_the_motor_within_the_controllers_bounds():
    bounds = load_controller_config(joint_names=('index_pip',)).joints[0].bounds
    ranges = design_bounds_ranges(bounds)
    # config/joint_controller.yaml: J_m ±10 %, B_m ±2 %, K_I ±1 %, R_m, L_m ±10 %, |T_f| ≤ 2×.
    assert ranges[SweepParameter.J_M] == pytest.approx((0.9, 1.1))
    assert ranges[SweepParameter.B_M] == pytest.approx((0.98, 1.02))
    assert ranges[SweepParameter.K_I] == pytest.approx((0.99, 1.01))
    assert ranges[SweepParameter.MOTOR_FRICTION] == pytest.approx((0.0, 2.0))
    for task in plan_tasks(_spec(8, controllers=(SMC,), design_bounds=True)):
        assert 0.99 <= task.sample.factor(SweepParameter.K_I) <= 1.01
        assert 0.7 <= task.sample.factor(SweepParameter.BACKLASH) <= 1.3


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'spread': 1.0}, 'spread'), ({'spread': -0.1}, 'spread'), ({'spread': math.nan}, 'spread'),
    ({'count': 0}, 'samples'), ({'seed': -1}, 'seed'),
])
def test_bad_sweep_options_are_clear_errors(kwargs, match):
    options = {'count': 4, 'spread': 0.3, 'seed': 0, 'method': SamplingMethod.UNIFORM} | kwargs
    count = options.pop('count')
    with pytest.raises(SweepError, match=match):
        draw_samples(count, **options)
    with pytest.raises(SweepError, match='experiment'):
        plan_tasks(SweepSpec('fig7a', BOTH, 2, 0.3, 0, SamplingMethod.UNIFORM))


# --- PID --------------------------------------------------------------------------------------


def test_pid_law_feed_forward_and_back_calculation_against_hand_computed_values():
    config = load_controller_config(joint_names=('index_pip',))
    pid = PidController(config)
    g = 1.05 * 323.0
    velocity_ff = g * 1.11e-4 / 9.0e-3        # g²B_m/(g·K_I) = 4.1829 A·s/rad
    acceleration_ff = g * 1.62e-7 / 9.0e-3    # g²J_m/(g·K_I) = 0.0061047 A·s²/rad

    class Meas:
        joint_angle_rad = np.array([0.008])
        motor_velocity_rad_s = np.array([0.09])
        joint_torque_nm = np.array([0.0])

    state = pid.initial_state(Meas())._replace(integrator_a=np.array([0.2]))
    reference = JointReference(np.array([0.01]), np.array([0.1]), np.array([2.0]),
                               np.zeros(1), np.zeros(1))
    command, new, status = pid.step(state, Meas(), reference, 1e-3)
    expected = (velocity_ff * 0.1 + acceleration_ff * 2.0 + 121.4 * 0.002 + 0.2
                + 3.017 * (0.1 - 0.09))
    assert expected == pytest.approx(0.90347, abs=1e-5)
    assert command[0] == pytest.approx(expected, rel=1e-12)
    assert new.integrator_a[0] == pytest.approx(0.2 + 1e-3 * 1925.0 * 0.002, rel=1e-12)
    assert not status.saturated[0] and status.fault[0] == 0
    # Saturated: the command is the 5 A limit and the excess is fed back with 1/T_t = Ki/Kp.
    far = reference._replace(position_rad=np.array([0.1]))
    command, new, status = pid.step(state, Meas(), far, 1e-3)
    law = expected + 121.4 * (0.1 - 0.01)
    assert command[0] == 5.0 and status.saturated[0]
    assert new.integrator_a[0] == pytest.approx(
        0.2 + 1e-3 * (1925.0 * 0.092 + (5.0 - law) * 1925.0 / 121.4), rel=1e-12)
    # A non-finite measurement gives 0 A and a fault, and the integrator holds.
    Meas.joint_angle_rad = np.array([math.nan])
    command, held, status = pid.step(state, Meas(), reference, 1e-3)
    assert command[0] == 0.0 and status.fault[0] != 0 and held.integrator_a[0] == 0.2


def test_pid_gains_are_validated():
    with pytest.raises(SweepError, match='kp_a_per_rad'):
        PidGains(kp_a_per_rad=-1.0)
    with pytest.raises(SweepError, match='ki_a_per_rad_s'):
        PidGains(ki_a_per_rad_s=math.inf)


def test_tuned_pid_meets_the_nominal_step_with_a_gain_margin_of_two(nominal_pid_fig7b):
    result, recording = nominal_pid_fig7b
    # The documented optimum of tune_pid (docs/robustness.md): ITAE 0.01457 deg·s².
    assert itae_deg_s2(recording) == pytest.approx(0.01457, rel=2e-3)
    assert result.passed
    _, doubled = run_experiment('fig7b', controller_factory=pid_factory(PidGains().scaled(2.0)))
    assert tail_peak_to_peak_deg(doubled) <= LIMIT_CYCLE_PP_DEG == 0.05


# --- failures -----------------------------------------------------------------------------------


def test_a_failing_sample_is_recorded_with_its_parameters(nominal_fig7b):
    factors = tuple((info.parameter.value, -1.0 if info.parameter is SweepParameter.J_M
                     else 1.0) for info in PARAMETERS)
    task = SampleTask('fig7b', SMC, PlantSample(5, factors))
    result = run_sample(task)
    assert result.failed and result.failure.startswith('exception: ConfigError')
    assert 'rotor_inertia' in result.failure and not result.passed
    assert result.index == 5 and result.factors == factors
    line = result_to_json(result)
    assert line['factors']['J_m'] == -1.0 and line['failure'] == result.failure
    lost = worker_failure(task, RuntimeError('killed'))
    assert lost.failure == 'worker: RuntimeError: killed' and lost.factors == factors
    # A joint at its stop and a non-finite state are failures even when metrics exist.
    _, recording = nominal_fig7b
    narrow = build_plant_params({'joints.index_pip.limits.upper_rad': math.radians(15.0)})
    assert check_recording(recording, narrow).startswith('at_stop: joint of index_pip')
    assert check_recording(recording, build_plant_params({})) == ''
    signals = dict(recording.signals)
    signals['measured.motor_current_a'] = signals['measured.motor_current_a'].copy()
    signals['measured.motor_current_a'][700, 5] = math.nan
    broken = type(recording)(**{**recording.__dict__, 'signals': signals})
    assert check_recording(broken, build_plant_params({})).startswith(
        'non_finite: measured.motor_current_a of index_pip at t = 0.700 s')
    # In the report a failed run misses every target and ranks worst.
    ok = run_sample(SampleTask('fig7b', SMC, PlantSample(0, tuple(
        (name, 1.0) for name, _ in factors))))
    summary = summarise_controller('smc', [ok, result])
    assert summary.passed_all == 1 and summary.failures == ((5, result.failure),)
    assert all(t.passed == 1 and t.total == 2 for t in summary.targets)
    assert all(t.distribution.worst_failed for t in summary.targets)


def test_distribution_ranks_by_badness_for_the_targets_direction():
    values = [float(v) for v in range(1, 21)]
    low = distribution('<=', 10.0, values, [False] * 20)
    assert (low.median, low.p95, low.worst) == (10.0, 19.0, 20.0)
    high = distribution('>=', 10.0, values, [False] * 20)
    assert (high.median, high.p95, high.worst) == (11.0, 2.0, 1.0)
    equal = distribution('==', 1.0, [1.0, 1.0, 0.0, 3.0], [False] * 4)
    assert equal.worst == 3.0
    assert distribution('<=', 1.0, [0.5, math.nan], [False, False]).worst != 0.5


# --- results file -----------------------------------------------------------------------------


def test_results_file_refuses_another_sweep_an_existing_file_and_bad_lines(tmp_path):
    path = tmp_path / 'r.jsonl'
    spec = _spec(4)
    ResultsWriter(path, spec).close()
    with pytest.raises(ResultsFileError, match='--resume'):
        ResultsWriter(path, spec)
    content = read_results(path)
    check_header(path, content.header, spec)
    with pytest.raises(ResultsFileError, match='seed is 0 there, 1 here'):
        check_header(path, content.header, _spec(4, seed=1))
    with pytest.raises(ResultsFileError, match='samples'):
        check_header(path, content.header, _spec(5))
    path.write_text(path.read_text() + '{"type": "sample", "index":\n{"type": "sample"}\n')
    with pytest.raises(ResultsFileError, match='line 2'):
        read_results(path)
    empty = tmp_path / 'empty.jsonl'
    empty.write_text('')
    with pytest.raises(ResultsFileError, match='empty'):
        read_results(empty)


# --- determinism, spread 0, resume ------------------------------------------------------------


def test_spread_zero_every_sample_equals_the_nominal_experiment(tmp_path, nominal_fig7b,
                                                               nominal_pid_fig7b):
    outcome = run_sweep(_spec(2, spread=0.0), engine=InlineEngine(),
                        results_path=tmp_path / 'zero.jsonl', progress=False)
    nominal_smc, _ = nominal_fig7b
    nominal_pid, _ = nominal_pid_fig7b
    expected = {'smc': nominal_smc, 'pid': nominal_pid}
    assert outcome.complete and len(outcome.results) == 4
    for result in outcome.results:
        nominal = expected[result.controller]
        assert all(factor == 1.0 for _, factor in result.factors)
        assert dict(result.metrics) == nominal.metrics            # bit for bit
        assert [t.value for t in result.targets] == [t.value for t in nominal.targets]
        assert result.passed == nominal.passed


def test_same_seed_same_results_with_one_worker_two_workers_and_dask(sweep32, tmp_path):
    """Uniform sampling seeds sample i from (seed, i), so the first samples of the 32-plant
    sweep (2 worker processes) are the 2-plant sweeps run in this process and on dask."""
    reference = _canonical(sweep32.results[:4])
    inline = run_sweep(_spec(2), engine=InlineEngine(), results_path=tmp_path / 'one.jsonl',
                       progress=False)
    assert _canonical(inline.results) == reference
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        engine = DaskEngine(client=client)
        assert 'dask cluster' in engine.description
        on_dask = run_sweep(_spec(2), engine=engine, results_path=tmp_path / 'dask.jsonl',
                            progress=False)
    assert _canonical(on_dask.results) == reference
    # The file holds the same lines (in completion order), the header first.
    content = read_results(tmp_path / 'dask.jsonl')
    assert sorted(_canonical(content.results), key=lambda r: (r['index'], r['controller'])) \
        == reference


def test_an_interrupted_sweep_keeps_its_samples_and_resume_completes_it(sweep32, tmp_path):
    path = tmp_path / 'partial.jsonl'
    spec = _spec(3, controllers=(SMC,))

    def interrupt(result):
        raise KeyboardInterrupt

    first = run_sweep(spec, engine=InlineEngine(), results_path=path, progress=False,
                      on_result=interrupt)
    assert first.interrupted and not first.complete and len(first.results) == 1
    assert len(path.read_text().splitlines()) == 2          # header + the finished sample
    with path.open('a') as stream:                          # a write torn by the interrupt
        stream.write('{"type": "sample", "ind')
    with pytest.raises(ResultsFileError, match='--resume'):
        run_sweep(spec, engine=InlineEngine(), results_path=path, progress=False)
    second = run_sweep(spec, engine=InlineEngine(), results_path=path, resume=True,
                       progress=False)
    assert second.complete and second.resumed == 1 and len(second.results) == 3
    expected = [r for r in sweep32.results if r.controller == 'smc'][:3]
    assert _canonical(second.results) == _canonical(expected)
    assert len(path.read_text().splitlines()) == 4          # torn line cut off, 2 appended


def test_ctrl_c_stops_the_cli_keeping_samples_and_resume_continues(sweep32, tmp_path, capsys):
    path = tmp_path / 'cli.jsonl'
    # 16 samples: enough that the sweep cannot finish before the interrupt on a quiet machine
    # (4 took ~1 s), few enough to resume quickly. The child steps the numpy reference loop:
    # the compiled one finishes 16 samples before the first result line can be seen.
    command = ['sweep', '--experiment', 'fig7b', '--controller', 'smc', '--samples', '16',
               '--spread', '0.3', '--method', 'uniform', '--results', str(path)]
    process = subprocess.Popen(
        # A shell that runs the suite in the background starts it with SIGINT ignored, and
        # Python keeps an ignored SIGINT: the child restores Ctrl-C, as a terminal has it.
        [sys.executable, '-c', 'import signal, sys; '
         'signal.signal(signal.SIGINT, signal.default_int_handler); '
         'from dlr_hand_control.cli import main; sys.exit(main(sys.argv[1:]))',
         *command, '--workers', '2'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, 'DLR_HAND_OFFLINE_ENGINE': 'reference'})
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and (
            not path.exists() or len(path.read_text().splitlines()) < 2):
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60.0)
    assert process.returncode == 130, stderr
    assert 'interrupted' in stderr and '--resume' in stderr
    assert 'sweep [' in stderr                              # the progress bar
    kept = len(path.read_text().splitlines()) - 1
    assert 1 <= kept < 16
    assert main([*command, '--workers', '1', '--resume', '--json', '--no-progress']) == 0
    payload = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert payload['complete'] and payload['controllers']['smc']['plants'] == 16
    expected = [r for r in sweep32.results if r.controller == 'smc'][:16]
    recorded = sorted(_canonical(read_results(path).results), key=lambda r: r['index'])
    assert recorded == _canonical(expected)


# --- the measurement --------------------------------------------------------------------------


def test_smc_meets_fig7b_on_95_percent_of_32_plants_at_30_percent_pid_beside_it(sweep32):
    """Issue 10's claim: on 32 plants within ±30 % (uniform, seed 0) the SMC, designed for
    the nominal bounds, meets every fig7b target on at least 95 % of them (31 of 32); the
    report shows the PID's rate beside it, a measurement asserted only to exist.

    Measured with the dynamic reference of docs/control.md (c follows q_m − θ): 32/32; before
    it (c integrating θ_d − θ, its rate fed forward) 24/32, failing at B_m/K_I > 1.16 ×.
    """
    assert sweep32.complete and len(sweep32.results) == 2 * SAMPLES
    report = summarise(sweep32)
    smc, pid = report.controllers
    assert (smc.controller, pid.controller) == ('smc', 'pid')
    for summary in (smc, pid):
        results = [r for r in sweep32.results if r.controller == summary.controller]
        assert summary.total == SAMPLES and summary.passed_all == sum(r.passed for r in results)
        assert not summary.failures                          # every run completed sanely
        assert [t.label for t in summary.targets] == [
            'final_error_deg <= 0.1', 'overshoot_deg <= 0.5',
            'settle_after_reference_end_s <= 0.3', 'motor_above_joint_over_backlash >= 0.4']
    failing = [(r.index, round(analysis_factors(r.factors)['B_m/K_I'], 3),
                [t.label for t in r.targets if not t.passed])
               for r in sweep32.results if r.controller == 'smc' and not r.passed]
    assert smc.rate >= 0.95, failing
    # The plants span the range that broke the old law: B_m/K_I from ≤ 0.75 to ≥ 1.3 ×.
    demand = [analysis_factors(r.factors)['B_m/K_I'] for r in sweep32.results]
    assert min(demand) <= 0.75 and max(demand) >= 1.3
    assert 0.0 <= pid.rate <= 1.0                            # PID: measured, not a race
    text = format_report(report)
    assert '| target | SMC | PID |' in text
    cells = [f'{s.passed_all}/32 ({100.0 * s.passed_all / SAMPLES:.0f} %)' for s in (smc, pid)]
    assert f'| all targets | {cells[0]} | {cells[1]} |' in text
    payload = report_json(report)
    assert payload['controllers']['smc']['passed_all'] == smc.passed_all
    assert payload['controllers']['pid']['passed_all'] == pid.passed_all
    print(f'\nfig7b ±30 %, 32 plants: SMC {smc.passed_all}/32, PID {pid.passed_all}/32')


def test_within_its_design_bounds_the_smc_meets_fig7b_on_95_percent_of_plants(tmp_path):
    """The paper's claim proper: J_m, B_m, K_I, R_m, L_m and T_f drawn within the bounds the
    SMC was designed for, backlash, link friction and tendon stiffness ±30 %."""
    engine = ProcessPoolEngine(2)
    try:
        outcome = run_sweep(_spec(12, controllers=(SMC,), design_bounds=True,
                                  method=SamplingMethod.LHS), engine=engine,
                            results_path=tmp_path / 'bounds.jsonl', progress=False)
    finally:
        engine.close()
    smc = summarise(outcome).controllers[0]
    assert smc.total == 12 and smc.rate >= 0.95, format_report(summarise(outcome))


def test_pid_has_no_torque_control_in_contact():
    """fig7d with the PID: position control only; it presses far beyond the impedance target
    (the SMC's parallel controller switches to impedance control and meets it)."""
    sample = PlantSample(0, tuple((info.parameter.value, 1.0) for info in PARAMETERS))
    pid = run_sample(SampleTask('fig7d', PID, sample))
    smc = run_sample(SampleTask('fig7d', SMC, sample))
    assert not pid.failed and not pid.passed
    assert pid.metrics['switches_to_contact'] == 0
    assert pid.metrics['settled_over_target'] >= 3.0
    assert smc.passed


def test_cli_reports_tables_json_and_plots_from_a_results_file(sweep32, tmp_path, capsys):
    path = tmp_path / 'copy.jsonl'
    shutil.copy(sweep32.results_path, path)
    plots = tmp_path / 'plots'
    code = main(['sweep', '--experiment', 'fig7b', '--samples', '32', '--spread', '0.3',
                 '--method', 'uniform', '--seed', '0', '--results', str(path), '--resume',
                 '--json', '--plots', str(plots), '--no-progress'])
    assert code == 0
    out = capsys.readouterr().out
    assert 'resumed' in out and '| target | SMC | PID |' in out and 'What breaks first' in out
    payload = json.loads(out.strip().splitlines()[-1])
    assert payload['complete'] and set(payload['controllers']) == {'smc', 'pid'}
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(Path(p).name for p in payload['plots'])
    assert 'fig7b_final_error_deg_le_0.1.png' in names and 'fig7b_pass_rates.png' in names
    matplotlib = pytest.importorskip('matplotlib.image')
    image = matplotlib.imread(plots / 'fig7b_final_error_deg_le_0.1.png')
    assert image.shape[1] == 1600 and image.shape[0] >= 500      # 5 columns × 320 px at 100 dpi
    assert os.path.getsize(plots / 'fig7b_pass_rates.png') > 10_000


@pytest.mark.parametrize('argv', [
    ['--spread', '1.5'], ['--samples', '0'], ['--workers', '0'], ['--seed', '-3'],
])
def test_cli_rejects_bad_options(argv, tmp_path, capsys):
    options = {'--samples': '2', '--spread': '0.3'}
    for flag, value in zip(argv[::2], argv[1::2], strict=True):
        options[flag] = value
    args = ['sweep', '--experiment', 'fig7b', '--results', str(tmp_path / 'x.jsonl')]
    for flag, value in options.items():
        args += [flag, value]
    assert main(args) == 2
    assert 'dlr-hand sweep:' in capsys.readouterr().err
    assert not (tmp_path / 'x.jsonl').exists()
