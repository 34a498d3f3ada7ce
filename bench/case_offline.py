"""Case 3 (and the offline half of case 6): real-time factor of the offline closed loop.

Workload: every joint of 1, 2 or 4 hands (12, 24, 48 joints) runs the parallel controller at
1 kHz against the plant with its 2 substeps, one process. Each joint moves 0 → 20° with a
0.8 s quintic from t = 0.1 s and holds; every PIP joint meets an obstacle at 15° (K_e =
150 N·m/rad), so the observer switches it to impedance control: both laws, the observer, the
dynamic reference and the plant's contact modes all run.

* ``rtf_<n>_joints``: simulated seconds per wall second of :class:`FastClosedLoop` (compiled
  whole loop), median over repeats; ``cpu_rtf_*`` per CPU second of the thread;
  ``rtf_12_joints_recorded``: the same keeping every cycle's signals, as the experiment
  runner does (the baseline keeps nothing, so the targets use the loop without recording).
* ``numpy_rtf_12_joints``: the same loop with the numpy reference classes stepped from
  Python (the runner's path) -- for scale, not a target.
* Baseline: the same plant as a continuous ODE integrated with ``scipy.integrate.solve_ivp``,
  one call per 1 ms control period (zero-order hold of the command), the same compiled
  controller between the calls and the same sensor model at the period ends. The ODE's
  right-hand side is compiled with numba too, so the baseline pays for solve_ivp, not for
  numpy. Every method of solve_ivp is tried at decreasing tolerances; the baseline is the
  fastest (method, rtol) whose final state is within 1e-4 rad of a fine-step reference.
* Fine-step reference: the plant's own scheme at 1000 substeps (h = 1 µs) in the same closed
  loop; its own error is estimated from the difference to 500 substeps (first order: the
  error of 1000 is about that difference) and reported.

The accuracy check applies to both: ``fast_final_error_rad`` is the 2-substep loop's distance
from the reference (max over joints of motor and joint angle).
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.common import median, ratio, target
from dlr_hand_control.control import (
    JointReference,
    ParallelController,
    QuinticTrajectory,
    evaluate,
    load_controller_config,
    retarget,
)
from dlr_hand_control.control import fast as ctrl
from dlr_hand_control.experiments.fast_loop import (
    FastClosedLoop,
    Retarget,
    _evaluate,
    _reference_table,
)
from dlr_hand_sim.plant import HandPlant, build_plant_params
from dlr_hand_sim.plant import fast as plant_fast
from dlr_hand_sim.plant.fast import compiled, refresh_cache
from dlr_hand_sim.plant.joints import hand_joint_names

if TYPE_CHECKING:
    from collections.abc import Callable

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

TITLE = 'Offline closed loop: compiled plant + controller vs solve_ivp (real-time factor)'
DT_S = 1e-3
MOVE_RAD = math.radians(20.0)
OBSTACLE_RAD = math.radians(15.0)
RTF_TARGET = 200.0
RATIO_TARGET = 20.0
ACCURACY_RAD = 1e-4
METHODS = ('RK23', 'RK45', 'DOP853', 'LSODA', 'BDF', 'Radau')
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


def workload(hands: int, substeps: int = 2) -> tuple[HandPlant, Any, list[Retarget]]:
    """The plant, controller config and reference events of the benchmark workload."""
    names = hand_joint_names(hands)
    flat: dict[str, object] = {'substeps': substeps}
    for name in names:
        if name.endswith('_pip'):
            flat[f'joints.{name}.environment.upper_obstacle_rad'] = OBSTACLE_RAD
    plant = HandPlant(build_plant_params(flat, names))
    config = load_controller_config(None, names)
    count = len(names)
    target_ref = JointReference(np.full(count, MOVE_RAD), np.zeros(count), np.zeros(count),
                                np.zeros(count), np.zeros(count))
    return plant, config, [Retarget(round(0.1 / DT_S), target_ref, 0.8)]


def fast_rtf(hands: int, sim_s: float, repeats: int, *, record: bool = False
             ) -> tuple[float, float, FloatArray]:
    """Median real-time factors (wall, CPU of this thread) of the compiled loop, final state.

    The CPU figure (``time.thread_time``) is what the loop costs when it has a core to
    itself; on a shared, loaded machine the wall figure is lower by the share it got.
    ``record``: keep every cycle's signals as the experiment runner does (the baseline keeps
    nothing, so the targets use the loop without it).
    """
    plant, config, events = workload(hands)
    loop = FastClosedLoop(plant, config, DT_S)
    steps = round(sim_s / DT_S)
    start = np.zeros(plant.params.joint_count)
    loop.run(start, 10, events)  # compile or load the cache outside the timing
    wall, cpu = [], []
    result = None
    for _ in range(repeats):
        began, began_cpu = time.perf_counter(), time.thread_time()
        result = loop.run(start, steps, events, record=record)
        cpu.append(sim_s / max(time.thread_time() - began_cpu, 1e-9))
        wall.append(sim_s / (time.perf_counter() - began))
    assert result is not None
    return median(wall), median(cpu), result.plant_state


def numpy_rtf(sim_s: float) -> float:
    """Real-time factor of the numpy reference classes stepped from Python (12 joints)."""
    plant, config, events = workload(1)
    controller = ParallelController(config)
    count = plant.params.joint_count
    state = plant.initial_state(np.zeros(count))
    measurement = plant.measure(state)
    memory = controller.initial_state(measurement)
    trajectory = QuinticTrajectory.hold(np.zeros(count))
    steps = round(sim_s / DT_S)
    began = time.perf_counter()
    for k in range(steps):
        now = k * DT_S
        for event in events:
            if event.step == k:
                trajectory = retarget(trajectory, now, event.target, event.duration_s)
        reference = evaluate(trajectory, now)
        command, memory, _ = controller.step(memory, measurement, reference, DT_S)
        state, measurement = plant.step(state, command, DT_S)
    return sim_s / (time.perf_counter() - began)


def reference_final(hands: int, sim_s: float, substeps: int) -> FloatArray:
    """Final plant state of the workload with the plant's scheme at ``substeps``."""
    plant, config, events = workload(hands, substeps)
    loop = FastClosedLoop(plant, config, DT_S)
    start = np.zeros(plant.params.joint_count)
    return loop.run(start, round(sim_s / DT_S), events, record=False).plant_state


def final_error_rad(state: FloatArray, reference: FloatArray) -> float:
    """Max over joints of the motor and joint angle distance [rad]."""
    rows = (plant_fast.S_MOTOR_ANGLE, plant_fast.S_JOINT_ANGLE)
    return float(np.max(np.abs(state[rows, :] - reference[rows, :])))


# -- the solve_ivp baseline --------------------------------------------------------------------


def ode_constants(plant: HandPlant) -> FloatArray:
    """Packed plant constants plus the electrical rate R/L [1/s] as the last row."""
    packed, _ = plant_fast.pack(plant, DT_S)
    return np.vstack((packed, plant._d.electrical_decay_per_s[None, :]))


@compiled
def ode_rhs(_t: float, y: FloatArray, p: FloatArray, command: FloatArray) -> FloatArray:
    """The continuous plant (docs/model.md) for all joints; ``y`` = (5, n) rows flattened.

    Current loop ``L di/dt = v - R i - K_b g q̇_m`` with ``v`` the clipped amplifier voltage;
    the motor/link pair with the piecewise-linear tendon pair behind the backlash, stops,
    limits and obstacles (unilateral springs with damping while touching), viscous and
    Coulomb friction (``-T_f sgn(v)``), gravity.
    """
    count = command.shape[0]
    dy = np.empty(5 * count)
    rate = p[plant_fast.PLANT_FIELDS]
    for j in range(count):
        current = y[j]
        q0 = y[count + j]
        v0 = y[2 * count + j]
        q1 = y[3 * count + j]
        v1 = y[4 * count + j]
        limit = p[plant_fast.CURRENT_LIMIT, j]
        cmd = min(max(command[j], -limit), limit)
        resistance = p[plant_fast.RESISTANCE, j]
        supply = p[plant_fast.SUPPLY, j]
        emf_v = p[plant_fast.BACK_EMF, j] * p[plant_fast.GEAR, j] * v0
        voltage = min(max(resistance * cmd + emf_v, -supply), supply)
        dy[j] = rate[j] * ((voltage - emf_v) / resistance - current)
        motor_minus_joint = q0 - q1
        magnitude = abs(motor_minus_joint) - p[plant_fast.HALF_GAP, j]
        engaged = 1.0 if magnitude > 0.0 else 0.0
        deflection = max(magnitude, 0.0)
        slack_deflection = p[plant_fast.SLACK_DEFLECTION, j]
        beyond = max(deflection - slack_deflection, 0.0)
        transmitted = math.copysign(
            p[plant_fast.STIFF_TAUT, j] * min(deflection, slack_deflection)
            + p[plant_fast.STIFF_SLACK, j] * beyond, motor_minus_joint) + (
            engaged * p[plant_fast.TENDON_DAMPING, j] * (v0 - v1))
        force0 = p[plant_fast.TORQUE_PER_AMP, j] * current - transmitted
        force1 = transmitted
        for surface in range(4):
            for body in range(2):
                row = body * 4 + surface
                position = q0 if body == 0 else q1
                velocity = v0 if body == 0 else v1
                depth = p[plant_fast.STOP_POSITION + row, j] - position
                if p[plant_fast.STOP_SIGN + row, j] * depth > 0.0:
                    push = (p[plant_fast.STOP_STIFFNESS + row, j] * depth
                            - p[plant_fast.STOP_DAMPING + row, j] * velocity)
                    if body == 0:
                        force0 += push
                    else:
                        force1 += push
        force0 -= p[plant_fast.DAMP_M, j] * v0
        force1 -= p[plant_fast.DAMP_L, j] * v1
        force1 -= p[plant_fast.GRAVITY, j] * math.cos(q1 + p[plant_fast.GRAVITY_PHASE, j])
        if v0 != 0.0:
            force0 -= math.copysign(p[plant_fast.FRICTION_M, j], v0)
        if v1 != 0.0:
            force1 -= math.copysign(p[plant_fast.FRICTION_L, j], v1)
        dy[count + j] = v0
        dy[2 * count + j] = force0 / p[plant_fast.INERTIA_M, j]
        dy[3 * count + j] = v1
        dy[4 * count + j] = force1 / p[plant_fast.INERTIA_L, j]
    return dy


refresh_cache((ode_rhs,), (__file__, plant_fast.__file__))


def solve_ivp_run(hands: int, sim_s: float, method: str, rtol: float,
                  budget_s: float = math.inf) -> tuple[float, float, FloatArray, int]:
    """The workload with solve_ivp per period.

    Returns:
        (wall s, CPU s of this thread, final state (5, n), RHS evaluations).

    Raises:
        RuntimeError: when solve_ivp fails, or the run exceeds ``budget_s`` of CPU time.
    """
    from scipy.integrate import solve_ivp

    plant, config, events = workload(hands)
    count = plant.params.joint_count
    constants = ode_constants(plant)
    packed, flags = plant_fast.pack(plant, DT_S)
    config_packed = ctrl.pack_config(config.arrays, DT_S)
    controller = ParallelController(config)
    start = np.zeros(count)
    state = plant.initial_state(start)
    measurement = plant.measure(state)
    x = ctrl.pack_state(controller.initial_state(measurement))
    y = np.array([state.current_a, state.motor_angle_rad, state.motor_velocity_rad_s,
                  state.joint_angle_rad, state.joint_velocity_rad_s])
    meas = np.zeros((plant_fast.MEAS_FIELDS, count))
    plant_fast.measure_joints(packed, flags, y, meas)
    table = _reference_table(start, events, DT_S)
    ref = np.zeros((ctrl.REF_FIELDS, count))
    status = np.zeros((ctrl.ST_FIELDS, count))
    # Angles to 1e-4 rad: absolute tolerances per row scaled by rtol (current in A, speeds).
    atol = np.repeat(np.array([1e-2, 1e-2, 1.0, 1e-2, 1.0]) * rtol, count)
    ode_rhs(0.0, y.reshape(-1), constants, np.zeros(count))  # compile outside the timing
    evaluations = 0
    began, began_cpu = time.perf_counter(), time.thread_time()
    entry = 0
    for k in range(round(sim_s / DT_S)):
        if time.thread_time() - began_cpu > budget_s:
            msg = f'over the budget of {budget_s:g} CPU s at cycle {k}'
            raise RuntimeError(msg)
        while entry + 1 < table[0].size and table[0][entry + 1] <= k:
            entry += 1
        _evaluate(table[1], table[2], table[3], table[4], entry, k * DT_S, ref)
        if not ctrl.step_joints(config_packed, x, meas, ref, DT_S, status):
            msg = f'controller fault at cycle {k} with {method} rtol={rtol:g}'
            raise RuntimeError(msg)
        command = status[ctrl.T_COMMAND].copy()
        solution = solve_ivp(ode_rhs, (0.0, DT_S), y.reshape(-1), method=method, rtol=rtol,
                             atol=atol, args=(constants, command))
        if not solution.success:
            msg = f'solve_ivp {method} rtol={rtol:g} failed at cycle {k}: {solution.message}'
            raise RuntimeError(msg)
        evaluations += int(solution.nfev)
        y = np.ascontiguousarray(solution.y[:, -1].reshape(5, count))
        plant_fast.measure_joints(packed, flags, y, meas)
    return time.perf_counter() - began, time.thread_time() - began_cpu, y, evaluations


def best_baseline(sim_s: float, reference: FloatArray, log: Callable[[str], None], *,
                  methods: tuple[str, ...], rtols: tuple[float, ...], budget_s: float
                  ) -> dict[str, Any]:
    """The fastest (method, rtol) reaching the accuracy (by CPU time: wall time on a shared
    machine measures the load as much as the method).

    Each method runs from the loosest tolerance to tighter ones and stops at the first that
    is accurate (tighter ones only cost more) or when a run fails or exceeds ``budget_s``
    of CPU time.
    """
    best: dict[str, Any] = {}
    tried: list[str] = []
    solve_ivp_run(1, 0.05, methods[0], rtols[0])  # first-call costs outside the timing
    for method in methods:
        for rtol in rtols:
            # A run slower than the best so far cannot become the baseline: stop it there.
            limit = min(budget_s, best.get('cpu_s', math.inf))
            try:
                wall, cpu, final, evaluations = solve_ivp_run(1, sim_s, method, rtol, limit)
            except RuntimeError as err:
                line = f'{method} rtol={rtol:g}: {err}'
                log(line)
                tried.append(line)
                break
            error = final_error_rad(final, reference)
            line = (f'{method} rtol={rtol:g}: {wall:.2f} s wall ({cpu:.2f} s CPU) for '
                    f'{sim_s:g} s, {evaluations / round(sim_s / DT_S):.0f} RHS evaluations '
                    f'per period, final error {error:.1e} rad')
            log(line)
            tried.append(line)
            if error <= ACCURACY_RAD:
                if not best or cpu < best['cpu_s']:
                    best = {'method': method, 'rtol': rtol, 'wall_s': wall, 'cpu_s': cpu,
                            'error_rad': error, 'evaluations': evaluations}
                break
    best['tried'] = tried
    return best


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 3 and the offline half of case 6 (see the module docstring)."""
    repeats = max(1, min(repeats, 3) if smoke else repeats)
    sim_s = 1.0 if smoke else 10.0
    accuracy_s = 2.0  # the move ends at 0.9 s: the final state is at rest
    metrics: dict[str, float] = {}
    notes: list[str] = []
    for hands in (1, 2, 4):
        joints = 12 * hands
        wall, cpu, _ = fast_rtf(hands, sim_s, repeats)
        metrics[f'rtf_{joints}_joints'] = wall
        metrics[f'cpu_rtf_{joints}_joints'] = cpu
        log(f'compiled loop, {joints} joints: {wall:.0f}× real time ({cpu:.0f}× per CPU '
            'second)')
    wall, cpu, _ = fast_rtf(1, sim_s, repeats, record=True)
    metrics['rtf_12_joints_recorded'] = wall
    metrics['cpu_rtf_12_joints_recorded'] = cpu
    log(f'compiled loop, 12 joints, recording every signal: {wall:.0f}× real time '
        f'({cpu:.0f}× per CPU second)')
    metrics['numpy_rtf_12_joints'] = numpy_rtf(0.3 if smoke else 1.0)
    log(f'numpy reference loop, 12 joints: {metrics["numpy_rtf_12_joints"]:.2f}× real time')
    # Accuracy: both the compiled loop and the baseline against the fine-step reference.
    reference = reference_final(1, accuracy_s, 1000)
    half = reference_final(1, accuracy_s, 500)
    metrics['reference_self_error_rad'] = final_error_rad(half, reference)
    _, _, fast_final = fast_rtf(1, accuracy_s, 1)
    metrics['fast_final_error_rad'] = final_error_rad(fast_final, reference)
    log(f'fine-step reference (1000 substeps) vs 500 substeps: '
        f'{metrics["reference_self_error_rad"]:.1e} rad; compiled 2-substep loop: '
        f'{metrics["fast_final_error_rad"]:.1e} rad')
    if smoke:
        # An accurate solve_ivp run costs 20-40 CPU s here (full runs search them); the smoke
        # run times the cheapest one, RK23 at rtol 1e-3, which is faster than any accurate
        # one, so its ratio is a lower bound of the full run's.
        wall, cpu, final, evaluations = solve_ivp_run(1, accuracy_s, 'RK23', RTOLS[0])
        best = {'method': 'RK23', 'rtol': RTOLS[0], 'wall_s': wall, 'cpu_s': cpu,
                'error_rad': final_error_rad(final, reference), 'evaluations': evaluations,
                'tried': ['smoke: the baseline is the cheapest solve_ivp run (not accurate), '
                          'so the speed-up is a lower bound']}
    else:
        # The whole search (every method, rtol 1e-3..1e-8) costs 10-25 min; its winner on
        # this workload was RK23 (docs/benchmarks.md, section 3). `make bench` re-times
        # the winner's tolerance ladder; DLR_BENCH_SOLVE_IVP_SEARCH=1 searches everything.
        full = os.environ.get('DLR_BENCH_SOLVE_IVP_SEARCH') == '1'
        best = best_baseline(accuracy_s, reference, log,
                             methods=METHODS if full else ('RK23',),
                             rtols=RTOLS if full else RTOLS[2:5], budget_s=60.0)
    baseline: dict[str, float] = {}
    if 'wall_s' in best:
        baseline['solve_ivp_rtf_12_joints'] = accuracy_s / best['wall_s']
        baseline['solve_ivp_cpu_rtf_12_joints'] = accuracy_s / best['cpu_s']
        baseline['solve_ivp_final_error_rad'] = best['error_rad']
        baseline['solve_ivp_rhs_evaluations_per_period'] = best['evaluations'] / round(
            accuracy_s / DT_S)
        notes.append(f'baseline: solve_ivp {best["method"]} rtol={best["rtol"]:g}'
                     + ('' if smoke else f', the fastest of those tried to reach '
                        f'{ACCURACY_RAD:g} rad'))
    else:
        baseline['solve_ivp_rtf_12_joints'] = math.nan
        baseline['solve_ivp_cpu_rtf_12_joints'] = math.nan
        notes.append('no solve_ivp method reached the accuracy within the budget')
    notes.extend(best['tried'])
    ratios = {
        'rtf_12_joints': ratio(metrics['rtf_12_joints'], baseline['solve_ivp_rtf_12_joints']),
        'cpu_rtf_12_joints': ratio(metrics['cpu_rtf_12_joints'],
                                   baseline['solve_ivp_cpu_rtf_12_joints']),
        'numpy_rtf_12_joints': ratio(metrics['rtf_12_joints'],
                                     metrics['numpy_rtf_12_joints']),
        # Growth (case 6): time per simulated second relative to 12 joints (1 = flat).
        'time_24_vs_12_joints': ratio(metrics['rtf_12_joints'], metrics['rtf_24_joints']),
        'time_48_vs_12_joints': ratio(metrics['rtf_12_joints'], metrics['rtf_48_joints']),
    }
    targets = [
        target('rtf_12_joints', metrics['rtf_12_joints'], '>=', RTF_TARGET, '× real time'),
        target('speedup_vs_solve_ivp', ratios['rtf_12_joints'], '>=', RATIO_TARGET, '×'),
        target('fast_final_error_rad', metrics['fast_final_error_rad'], '<=', ACCURACY_RAD,
               'rad'),
    ]
    if not smoke:
        targets.append(target('solve_ivp_final_error_rad',
                              baseline.get('solve_ivp_final_error_rad', math.nan), '<=',
                              ACCURACY_RAD, 'rad'))
    return {'case': 'offline', 'title': TITLE, 'metrics': metrics, 'baseline': baseline,
            'ratios': ratios, 'targets': targets, 'notes': notes}
