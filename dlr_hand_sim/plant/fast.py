"""A compiled (numba) mirror of :meth:`HandPlant.step` and :meth:`HandPlant.measure`.

:class:`~dlr_hand_sim.plant.model.HandPlant` is the reference implementation: vectorised numpy
over the joints, readable, and what the nodes run. Stepping it costs about 150 µs per period,
almost all numpy's per-call overhead on 12-element arrays. For offline work that runs millions
of periods (benchmarks, sweeps) this module packs the plant's derived constants into one
``(PLANT_FIELDS, n)`` float64 array and steps each joint with scalar arithmetic inside compiled
code, so a whole closed loop can run without returning to Python
(:mod:`dlr_hand_control.experiments.fast_loop`).

The scalar code repeats the numpy expressions operation by operation, in the same order, so in
IEEE arithmetic it produces the same bits (``test/test_fast_loop.py`` holds it to that, up to
the ulps a different ``cos`` implementation may give). Two design points of the numpy step
carry over exactly:

* the numpy step re-solves every joint when any joint's mode changed; re-solving a joint whose
  mode did not change reproduces its result, so here each joint re-solves on its own;
* the stop reductions run for every joint when any joint touches a stop; for a joint that
  touches nothing they add zeros, so a joint without contact takes the free branch here.

Not mirrored: sensor noise (numpy's generator); :func:`supported` says so and callers then
use the reference plant. Without numba installed the functions run as plain Python (correct,
slow); :data:`COMPILED` tells which.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, cast

import numpy as np

from dlr_hand_sim.plant.params import FloatArray

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from dlr_hand_sim.plant.model import HandPlant

_numba: Any
try:
    import numba as _numba
except ImportError:  # pragma: no cover - numba is pinned in requirements.txt
    _numba = None

#: True when the kernels are compiled by numba (else they are plain Python).
COMPILED = _numba is not None

_F = TypeVar('_F', bound='Callable[..., Any]')


def compiled(func: _F) -> _F:
    """``numba.njit(cache=True)`` when numba is available.

    No fastmath: the IEEE order of operations is kept. numpy's error model: x / 0 gives inf or
    NaN as in the reference (which then takes the run over), not ZeroDivisionError; it also
    saves a zero test per division.
    """
    if _numba is None:  # pragma: no cover
        return func
    return cast('_F', _numba.njit(cache=True, nogil=True, error_model='numpy')(func))


def refresh_cache(kernels: Sequence[Any], sources: Sequence[str | Path]) -> None:
    """Drop the cached machine code of ``kernels`` when any file of ``sources`` changed.

    numba checks a cached function against its *own* file only, but the code of the compiled
    functions it calls from other modules (and their module constants) is embedded in it: a
    change of the controller kernel would otherwise leave the loop running the old law. The
    digest of all ``sources`` is kept beside numba's cache; call this at import, before the
    kernels are first called.
    """
    if _numba is None:  # pragma: no cover
        return
    digest = hashlib.sha256(b''.join(Path(source).read_bytes() for source in sources))
    text = digest.hexdigest()
    for kernel in kernels:
        cache = kernel._cache
        stamp = Path(cache._cache_path) / f'{kernel.py_func.__qualname__}.sources.sha256'
        try:
            if stamp.read_text() == text:
                continue
        except OSError:
            pass
        cache.flush()
        try:
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(text)
        except OSError:  # a read-only cache directory: numba will not write there either
            pass


# Rows of the packed parameter array (one column per joint). Module constants, so numba folds
# them into the compiled code.
GEAR = 0
INERTIA_M = 1          # g² J_m [kg·m²]
INERTIA_L = 2          # link inertia [kg·m²]
DAMP_M = 3             # g² B_m [N·m·s/rad]
DAMP_L = 4             # link bearing damping [N·m·s/rad]
FRICTION_M = 5         # g T_f [N·m]
FRICTION_L = 6         # link Coulomb friction [N·m]
TORQUE_PER_AMP = 7     # g K_I [N·m/A]
HALF_GAP = 8           # backlash / 2 [rad]
STIFF_TAUT = 9         # [N·m/rad]
STIFF_SLACK = 10       # [N·m/rad]
SLACK_DEFLECTION = 11  # [rad]
TENDON_DAMPING = 12    # B_t [N·m·s/rad]
GRAVITY = 13           # [N·m]
GRAVITY_PHASE = 14     # [rad]
DECAY = 15             # exp(-R/L·h) of the current loop over one substep [1]
RESISTANCE = 16        # [Ω]
BACK_EMF = 17          # [V·s/rad]
SUPPLY = 18            # [V]
CURRENT_LIMIT = 19     # [A]
HALL_STEP = 20         # Hall quantum in joint units [rad], 0 = ideal
SAFE_QUANTUM = 21      # HALL_STEP where > 0, else 1 [rad]
PSD_OFFSET = 22        # [rad]
TORQUE_OFFSET = 23     # [N·m]
ENV_LOWER = 24         # obstacle angles [rad] (±inf = none)
ENV_UPPER = 25
ENV_STIFFNESS = 26     # [N·m/rad]
ENV_DAMPING = 27       # [N·m·s/rad]
STOP_POSITION = 28     # 8 rows: body-major (motor, link) × surface (4), as _StepConstants
STOP_SIGN = 36         # 8 rows
STOP_STIFFNESS = 44    # 8 rows
STOP_DAMPING = 52      # 8 rows
PLANT_FIELDS = 60

# Entries of the packed flag array.
FLAG_SUBSTEPS = 0
FLAG_GRAVITY = 1
FLAG_QUANTISED = 2
FLAG_OFFSETS = 3
FLAG_OBSTACLES = 4
PLANT_FLAGS = 5

# Rows of a joint state array (5, n) and of a measurement array (MEAS_FIELDS, n).
S_CURRENT = 0
S_MOTOR_ANGLE = 1
S_MOTOR_VELOCITY = 2
S_JOINT_ANGLE = 3
S_JOINT_VELOCITY = 4
STATE_FIELDS = 5

M_MOTOR_ANGLE = 0
M_MOTOR_VELOCITY = 1
M_JOINT_ANGLE = 2
M_JOINT_VELOCITY = 3
M_JOINT_TORQUE = 4
M_MOTOR_CURRENT = 5
M_ENVIRONMENT_TORQUE = 6
MEAS_FIELDS = 7


def supported(plant: HandPlant) -> str | None:
    """Why ``plant`` cannot be stepped by the kernels, or None when it can."""
    if plant._noisy:
        return "sensor noise is configured (the kernels do not reproduce numpy's generator)"
    return None


def pack(plant: HandPlant, dt_s: float) -> tuple[FloatArray, np.ndarray[Any, Any]]:
    """The plant's constants for a period of ``dt_s`` as (params (PLANT_FIELDS, n), flags).

    The values are taken from the reference plant's own derived arrays, so both paths start
    from the same bits.
    """
    d, c, flags = plant._d, plant._c, plant._sensor_flags
    params_in, sensors, env = plant.params, plant.params.sensors, plant.params.environment
    h = dt_s / params_in.substeps
    electrical = plant._electrical_step(h)
    count = params_in.joint_count
    packed = np.zeros((PLANT_FIELDS, count))
    rows = {
        GEAR: d.gear, INERTIA_M: c.inertia[0], INERTIA_L: c.inertia[1],
        DAMP_M: c.body_damping[0], DAMP_L: c.body_damping[1],
        FRICTION_M: c.friction[0], FRICTION_L: c.friction[1],
        TORQUE_PER_AMP: c.torque_per_amp, HALF_GAP: d.half_gap, STIFF_TAUT: d.stiff_taut,
        STIFF_SLACK: d.stiff_slack, SLACK_DEFLECTION: d.slack_deflection,
        TENDON_DAMPING: c.tendon_damping, GRAVITY: c.gravity_torque,
        GRAVITY_PHASE: c.gravity_phase, DECAY: electrical._decay,
        RESISTANCE: electrical._resistance, BACK_EMF: electrical._back_emf,
        SUPPLY: electrical._supply, CURRENT_LIMIT: params_in.motor.current_limit_a,
        HALL_STEP: d.hall_step, SAFE_QUANTUM: flags.safe_quantum,
        PSD_OFFSET: sensors.psd_offset_rad, TORQUE_OFFSET: sensors.torque_offset_nm,
        ENV_LOWER: env.lower_obstacle_rad, ENV_UPPER: env.upper_obstacle_rad,
        ENV_STIFFNESS: env.stiffness_nm_per_rad, ENV_DAMPING: env.damping_nm_s_per_rad,
    }
    for row, values in rows.items():
        packed[row] = values
    packed[STOP_POSITION:STOP_POSITION + 8] = c.stop_position.reshape(8, count)
    packed[STOP_SIGN:STOP_SIGN + 8] = c.stop_sign.reshape(8, count)
    packed[STOP_STIFFNESS:STOP_STIFFNESS + 8] = c.stop_stiffness.reshape(8, count)
    packed[STOP_DAMPING:STOP_DAMPING + 8] = c.stop_damping.reshape(8, count)
    flag_values = np.array([params_in.substeps, c.has_gravity, flags.quantised, flags.offsets,
                            flags.obstacles], dtype=np.int64)
    return packed, flag_values


@compiled
def _touching(p: FloatArray, j: int, body: int, surface: int, position: float) -> bool:
    row = body * 4 + surface
    return bool(p[STOP_SIGN + row, j] * (p[STOP_POSITION + row, j] - position) > 0.0)


@compiled
def _mode_code(p: FloatArray, j: int, motor: float, link: float) -> int:
    """The mode of ``HandPlant._mode`` for one joint as bits (equal code = ``same_as``).

    Bits 0-1: tendon sign (0, +1 → 1, -1 → 2); bit 2: slack; bits 3-10: touching per surface.
    """
    motor_minus_joint = motor - link
    magnitude = abs(motor_minus_joint) - p[HALF_GAP, j]
    code = 0
    if magnitude > 0.0:
        code = 1 if motor_minus_joint >= 0.0 else 2
        # copysign(1, -0.0) = -1 would need motor_minus_joint = -0.0 with magnitude > 0,
        # impossible: magnitude > 0 means |motor_minus_joint| > half_gap >= 0.
    if magnitude > p[SLACK_DEFLECTION, j]:
        code |= 4
    for surface in range(4):
        if _touching(p, j, 0, surface, motor):
            code |= 8 << surface
        if _touching(p, j, 1, surface, link):
            code |= 8 << (4 + surface)
    return code


@compiled
def _solve(p: FloatArray, j: int, h: float, current: float, q0: float, q1: float, v0: float,
           v1: float, code: int, has_gravity: bool) -> tuple[float, float, float, float]:
    """``HandPlant._solve`` for joint ``j`` in mode ``code``: (q_motor, q_link, v_m, v_l)."""
    tendon = code & 3
    sign = 0.0 if tendon == 0 else (1.0 if tendon == 1 else -1.0)
    engaged = abs(sign)
    slack = (1.0 if code & 4 else 0.0) * engaged
    stiff_taut = p[STIFF_TAUT, j]
    stiff_slack = p[STIFF_SLACK, j]
    k_t = engaged * stiff_taut + slack * (stiff_slack - stiff_taut)
    offset_nm = sign * (slack * p[SLACK_DEFLECTION, j] * (stiff_taut - stiff_slack)
                        - k_t * p[HALF_GAP, j])
    c_t = engaged * p[TENDON_DAMPING, j]
    transmitted_nm = k_t * (q0 - q1) + offset_nm + c_t * (v0 - v1)
    if code >> 3:
        k_stop0 = 0.0
        k_stop1 = 0.0
        c_stop0 = 0.0
        c_stop1 = 0.0
        force0 = 0.0
        force1 = 0.0
        for surface in range(4):
            touch0 = 1.0 if code & (8 << surface) else 0.0
            touch1 = 1.0 if code & (8 << (4 + surface)) else 0.0
            row0 = surface
            row1 = 4 + surface
            k_stop0 += p[STOP_STIFFNESS + row0, j] * touch0
            k_stop1 += p[STOP_STIFFNESS + row1, j] * touch1
            c_stop0 += p[STOP_DAMPING + row0, j] * touch0
            c_stop1 += p[STOP_DAMPING + row1, j] * touch1
            force0 += p[STOP_STIFFNESS + row0, j] * (p[STOP_POSITION + row0, j] - q0) * touch0
            force1 += p[STOP_STIFFNESS + row1, j] * (p[STOP_POSITION + row1, j] - q1) * touch1
        c_stop0 += p[DAMP_M, j]
        c_stop1 += p[DAMP_L, j]
        force0 -= c_stop0 * v0
        force1 -= c_stop1 * v1
    else:
        k_stop0 = 0.0
        k_stop1 = 0.0
        c_stop0 = p[DAMP_M, j]
        c_stop1 = p[DAMP_L, j]
        force0 = -c_stop0 * v0
        force1 = -c_stop1 * v1
    force0 += p[TORQUE_PER_AMP, j] * current - transmitted_nm
    force1 += transmitted_nm
    if has_gravity:
        force1 -= p[GRAVITY, j] * math.cos(q1 + p[GRAVITY_PHASE, j])
    hh = h * h
    coupling = h * c_t + hh * k_t
    diagonal0 = p[INERTIA_M, j] + h * c_stop0 + hh * k_stop0 + coupling
    diagonal1 = p[INERTIA_L, j] + h * c_stop1 + hh * k_stop1 + coupling
    rhs0 = h * force0 + hh * (k_t * v1 - (k_t + k_stop0) * v0)
    rhs1 = h * force1 + hh * (k_t * v0 - (k_t + k_stop1) * v1)
    det = diagonal0 * diagonal1 - coupling * coupling
    new_v0 = v0 + (rhs0 * diagonal1 + coupling * rhs1) / det
    new_v1 = v1 + (rhs1 * diagonal0 + coupling * rhs0) / det
    slowed0 = max(abs(new_v0) - h * p[FRICTION_M, j] / diagonal0, 0.0)
    slowed1 = max(abs(new_v1) - h * p[FRICTION_L, j] / diagonal1, 0.0)
    new_v0 = math.copysign(slowed0, new_v0)
    new_v1 = math.copysign(slowed1, new_v1)
    return q0 + h * new_v0, q1 + h * new_v1, new_v0, new_v1


@compiled
def step_joints(p: FloatArray, flags: np.ndarray[Any, Any], state: FloatArray,
                command: FloatArray, dt_s: float, applied: FloatArray) -> None:
    """``HandPlant.step`` for every joint, in place on ``state`` (STATE_FIELDS, n).

    ``command`` must be finite (the loop's controller guarantees it; the reference plant
    handles faulted commands). The clipped command is written to ``applied``.
    """
    substeps = flags[FLAG_SUBSTEPS]
    has_gravity = flags[FLAG_GRAVITY] != 0
    h = dt_s / substeps
    for j in range(state.shape[1]):
        limit = p[CURRENT_LIMIT, j]
        cmd = min(max(command[j], -limit), limit)
        applied[j] = cmd
        current = state[S_CURRENT, j]
        q0 = state[S_MOTOR_ANGLE, j]
        v0 = state[S_MOTOR_VELOCITY, j]
        q1 = state[S_JOINT_ANGLE, j]
        v1 = state[S_JOINT_VELOCITY, j]
        resistance = p[RESISTANCE, j]
        supply = p[SUPPLY, j]
        emf_gain = p[BACK_EMF, j] * p[GEAR, j]
        decay = p[DECAY, j]
        code = _mode_code(p, j, q0, q1)
        for _ in range(substeps):
            emf_v = emf_gain * v0
            voltage = min(max(resistance * cmd + emf_v, -supply), supply)
            target = (voltage - emf_v) / resistance
            current = target + (current - target) * decay
            n0, n1, w0, w1 = _solve(p, j, h, current, q0, q1, v0, v1, code, has_gravity)
            end_code = _mode_code(p, j, n0, n1)
            if end_code != code:
                n0, n1, w0, w1 = _solve(p, j, h, current, q0, q1, v0, v1, end_code,
                                        has_gravity)
                end_code = _mode_code(p, j, n0, n1)
            q0, q1, v0, v1, code = n0, n1, w0, w1, end_code
        state[S_CURRENT, j] = current
        state[S_MOTOR_ANGLE, j] = q0
        state[S_MOTOR_VELOCITY, j] = v0
        state[S_JOINT_ANGLE, j] = q1
        state[S_JOINT_VELOCITY, j] = v1


@compiled
def measure_joints(p: FloatArray, flags: np.ndarray[Any, Any], state: FloatArray,
                   out: FloatArray) -> None:
    """``HandPlant.measure`` (noise-free) of ``state`` into ``out`` (MEAS_FIELDS, n)."""
    quantised = flags[FLAG_QUANTISED] != 0
    offsets = flags[FLAG_OFFSETS] != 0
    obstacles = flags[FLAG_OBSTACLES] != 0
    for j in range(state.shape[1]):
        q0 = state[S_MOTOR_ANGLE, j]
        q1 = state[S_JOINT_ANGLE, j]
        v0 = state[S_MOTOR_VELOCITY, j]
        v1 = state[S_JOINT_VELOCITY, j]
        motor_minus_joint = q0 - q1
        magnitude = abs(motor_minus_joint) - p[HALF_GAP, j]
        engaged = 1.0 if magnitude > 0.0 else 0.0
        deflection = max(magnitude, 0.0)
        slack_deflection = p[SLACK_DEFLECTION, j]
        beyond = max(deflection - slack_deflection, 0.0)
        tendon_nm = math.copysign(p[STIFF_TAUT, j] * min(deflection, slack_deflection)
                                  + p[STIFF_SLACK, j] * beyond, motor_minus_joint)
        c_t = p[TENDON_DAMPING, j] * engaged
        torque = tendon_nm + c_t * (v0 - v1)
        motor_angle = q0
        if quantised and p[HALL_STEP, j] > 0.0:
            motor_angle = np.rint(q0 / p[SAFE_QUANTUM, j]) * p[HALL_STEP, j]
        joint_angle = q1
        if offsets:
            joint_angle = joint_angle + p[PSD_OFFSET, j]
            torque = torque + p[TORQUE_OFFSET, j]
        environment = 0.0
        if obstacles:
            below = max(p[ENV_LOWER, j] - q1, 0.0)
            above = max(q1 - p[ENV_UPPER, j], 0.0)
            env_nm = p[ENV_STIFFNESS, j] * (below - above)
            c_e = p[ENV_DAMPING, j] if (below > 0.0 or above > 0.0) else 0.0
            environment = c_e * v1 - env_nm
        out[M_MOTOR_ANGLE, j] = motor_angle
        out[M_MOTOR_VELOCITY, j] = v0
        out[M_JOINT_ANGLE, j] = joint_angle
        out[M_JOINT_VELOCITY, j] = v1
        out[M_JOINT_TORQUE, j] = torque
        out[M_MOTOR_CURRENT, j] = state[S_CURRENT, j]
        out[M_ENVIRONMENT_TORQUE, j] = environment
