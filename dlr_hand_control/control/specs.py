"""The table of every controller parameter: key, default, unit, valid range and source.

One table drives the defaults of the settings dataclasses, their validation (a wrong value is a
:class:`~dlr_hand_control.errors.ConfigError` naming the key and the rule), the loader of
ROS-style flat parameters and the comments of ``config/joint_controller.yaml``.

Units are SI. Angles, speeds and torques are on the joint side unless the key says ``motor``;
the motor model (``motor.*``) is at the motor shaft, as in the paper's Table 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from dlr_hand_control.errors import ConfigError

Kind = Literal['float', 'bool', 'choice', 'interval']
_DEG = math.pi / 180.0
_INF = math.inf


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of ``joint_controller`` (all of them may be overridden per joint)."""

    key: str
    default: float | bool | str | tuple[float, float]
    unit: str
    minimum: float
    maximum: float
    source: str
    kind: Kind = 'float'
    choices: tuple[str, ...] = ()
    #: Strict lower bound: the value must be > minimum (e.g. a period or a gain that divides).
    exclusive_minimum: bool = False


def _f(key: str, default: float, unit: str, minimum: float, maximum: float, source: str,
       *, exclusive: bool = False) -> ParamSpec:
    return ParamSpec(key, default, unit, minimum, maximum, source, exclusive_minimum=exclusive)


def _b(key: str, default: bool, source: str) -> ParamSpec:
    return ParamSpec(key, default, '1', 0.0, 1.0, source, kind='bool')


def _i(key: str, lower: float, upper: float, unit: str, minimum: float, maximum: float,
       source: str) -> ParamSpec:
    return ParamSpec(key, (lower, upper), unit, minimum, maximum, source, kind='interval')


_J, _B, _K, _R, _L = 1.62e-7, 1.11e-4, 9.0e-3, 7.0, 1.0e-3


def _around(nominal: float, fraction: float) -> tuple[float, float]:
    # Rounded to 6 digits so the params file shows clean numbers.
    return (float(f'{nominal * (1.0 - fraction):.6g}'), float(f'{nominal * (1.0 + fraction):.6g}'))


def _pm(key: str, nominal: float, fraction: float, unit: str, source: str) -> ParamSpec:
    return _i(key, *_around(nominal, fraction), unit, 0.0, 1e3, source)

#: Every parameter, in the order of config/joint_controller.yaml.
PARAM_SPECS: tuple[ParamSpec, ...] = (
    _f('current_limit_a', 5.0, 'A', 0.0, 100.0,
       'chosen: the amplifier limit of hand_sim (motor.current_limit_a); 50°/s needs 3.6 A',
       exclusive=True),
    # Nominal motor model (Table 1): used by the equivalent control and the feed-forwards.
    _f('motor.inertia_kg_m2', _J, 'kg·m²', 0.0, 1e-3, 'Table 1 (J_m)', exclusive=True),
    _f('motor.damping_nm_s_per_rad', _B, 'N·m·s/rad', 0.0, 1.0, 'Table 1 (B_m)'),
    _f('motor.torque_constant_nm_per_a', _K, 'N·m/A', 0.0, 1.0, 'Table 1 (K_I)', exclusive=True),
    _f('motor.resistance_ohm', _R, 'Ω', 0.0, 1e3, 'Table 1 (R_m)', exclusive=True),
    _f('motor.inductance_h', _L, 'H', 0.0, 1.0, 'Table 1 (L_m)', exclusive=True),
    _f('motor.coulomb_friction_nm', 1.0e-5, 'N·m', 0.0, 1.0,
       'chosen: roller-screw friction T_f at the motor shaft, as hand_sim'),
    _f('motor.screw_ratio', 1.0 / 323.0, '1', 0.0, 1.0, 'Table 1 (n = 1/323)', exclusive=True),
    _f('motor.pulley_ratio', 1.05, '1', 0.0, 1e3, 'Table 1 (K_r); gear g = K_r/n = 339.15',
       exclusive=True),
    # Bounds of the plant for the sliding mode design, eqs (13)-(15), (18).
    _pm('bounds.inertia_kg_m2', _J, 0.10, 'kg·m²',
        'chosen: J_m ±10 % (rotor plus screw, estimated)'),
    _pm('bounds.damping_nm_s_per_rad', _B, 0.02, 'N·m·s/rad',
        'chosen: B_m ±2 %: B_m/K_I is identified on the bench from the no-load current at speed'),
    _pm('bounds.torque_constant_nm_per_a', _K, 0.01, 'N·m/A',
        'chosen: K_I ±1 % (with B_m: B_m/K_I within ±3 %, which sets the dither d at speed)'),
    _pm('bounds.resistance_ohm', _R, 0.10, 'Ω', 'chosen: R_m ±10 % (winding temperature)'),
    _pm('bounds.inductance_h', _L, 0.10, 'H', 'chosen: L_m ±10 %'),
    _i('bounds.friction_nm', -2.0e-5, 2.0e-5, 'N·m', -1.0, 1.0,
       'chosen: T_f at the motor shaft, twice the nominal either way'),
    _i('bounds.gravity_nm', -5.0e-3, 5.0e-3, 'N·m', -10.0, 10.0,
       'chosen: T_g at the joint (20 g at 25 mm), reflected through g'),
    _i('bounds.load_torque_nm', -2.0e-2, 2.0e-2, 'N·m', -10.0, 10.0,
       'chosen: τ_L at the joint in free motion (backlash impacts, contact before the switch)'),
    # Bounds of the reference (joint side) for the worst-case dither and the design report.
    _f('reference_bounds.velocity_rad_s', 1.0, 'rad/s', 0.0, 100.0,
       'chosen: 57°/s, above the 50°/s of Fig. 7(d)'),
    _f('reference_bounds.acceleration_rad_s2', 80.0, 'rad/s²', 0.0, 1e5,
       'chosen: glove points retargeted every 10 ms need ~50 rad/s²; the hand can do ~800'),
    _f('reference_bounds.jerk_rad_s3', 800.0, 'rad/s³', 0.0, 1e7,
       'chosen: a 20° quintic in 0.3 s starts with 780 rad/s³'),
    # Sliding mode position control, eqs (8)-(18), on the motor side.
    _f('smc.c1', 22500.0, '1/s²', 0.0, 1e9,
       'chosen: surface s = c1·e1 + c2·e2 + e3 with a double pole at 150 rad/s', exclusive=True),
    _f('smc.c2', 300.0, '1/s', 0.0, 1e6, 'chosen: c2 = 2·sqrt(c1), the limit of (17)'),
    _f('smc.boundary_layer_rad_s2', 0.0, 'rad/s²', 0.0, 1e12,
       'chosen: width φ of sat(s/φ) in motor-shaft units; 0 = sgn(s) as in (11)'),
    _f('smc.d_margin_a', 0.0, 'A', 0.0, 100.0, 'chosen: extra dither on top of (13)'),
    _b('smc.equivalent_control', True,
       'gap fill: nominal u_eq so that d only covers the spread of the bounds (docs/control.md)'),
    ParamSpec('smc.switching_gain', 'scheduled', '1', 0.0, 0.0,
              'gap fill: d of (13) at the present reference (scheduled) or at its bounds',
              kind='choice', choices=('scheduled', 'worst_case')),
    _f('smc.acceleration_filter_time_constant_s', 1.0e-3, 's', 0.0, 1.0,
       'chosen: low pass on the differenced motor speed (x3 estimate)'),
    # Dynamic variable reference, section 6 / Fig. 7(b).
    _b('dynamic_reference.enabled', True, 'paper section 6 (off: --no-backlash-compensation)'),
    _f('dynamic_reference.gain_per_s', 15.0, '1/s', 0.0, 1e4,
       'chosen: gain of c towards the motor-joint offset, k·((q_m - θ) - c); 67 ms'),
    _f('dynamic_reference.max_rate_rad_s', 0.35, 'rad/s', 0.0, 100.0,
       'chosen: 20°/s, crosses the 2° backlash in 0.1 s'),
    _f('dynamic_reference.max_correction_rad', 3.0 * _DEG, 'rad', 0.0, 1.0,
       'chosen: backlash 2° + tendon stretch at the 0.02 N·m load bound (0.85°), rounded up'),
    # Impedance torque control, section 4, eqs (19)-(22), Fig. 4.
    _f('impedance.k_d_nm_per_rad', 0.57, 'N·m/rad', 0.0, 1e4, 'paper Fig. 7(c): 570 N·mm/rad'),
    _f('impedance.b_d_nm_s_per_rad', 6.0, 'N·m·s/rad', 0.0, 1e4,
       'paper Fig. 7(c): 6000 N·mm·s/rad'),
    _f('impedance.j_d_kg_m2', 0.0, 'kg·m²', 0.0, 10.0, 'paper Fig. 7(c): J_d = 0'),
    _f('impedance.desired_velocity_weight', 0.0, '1', 0.0, 1.0,
       'gap fill: weight of dθ_d/dt in the damping of (21); 1 = (21) literally'),
    _f('impedance.kp_a_per_nm', 300.0, 'A/(N·m)', 0.0, 1e6,
       'chosen: torque loop gain g·K_I·kp = 915, about 100 rad/s'),
    _f('impedance.ki_a_per_nm_s', 6000.0, 'A/(N·m·s)', 0.0, 1e8,
       'chosen: integral corner ki/kp = 20 rad/s'),
    _f('impedance.integrator_limit_a', 0.05, 'A', 0.0, 100.0,
       'chosen: anti-windup clamp, 0.15 N·m at the joint'),
    _f('impedance.antiwindup_gain_per_s', 200.0, '1/s', 0.0, 1e6,
       'chosen: back-calculation of the saturation excess into the integrator'),
    _f('impedance.inertia_feedforward', 1.0, '1', 0.0, 1.0,
       'chosen: fraction of g²·J_m·θ̈_d fed forward (Fig. 4 finger dynamics, as (20))'),
    _f('impedance.damping_feedforward', 0.8, '1', 0.0, 1.0,
       'chosen: fraction of g²·B_m·q̇_m fed forward; < 1 keeps damping for the impact'),
    _f('impedance.friction_feedforward', 0.0, '1', 0.0, 1.0,
       'chosen: fraction of g·T_f·tanh(q̇_m/v) fed forward; the integrator handles friction'),
    _f('impedance.friction_velocity_rad_s', 0.01, 'rad/s', 0.0, 100.0,
       'chosen: width v of the tanh friction model', exclusive=True),
    _f('impedance.velocity_filter_time_constant_s', 3.0e-3, 's', 0.0, 1.0,
       'chosen: low pass on the joint speed the damping B_d acts on (the link rings on a stiff '
       'obstacle above the loop Nyquist frequency); 13 times faster than B_d/(K_d + K_e)'),
    _f('impedance.acceleration_filter_time_constant_s', 2.0e-3, 's', 0.0, 1.0,
       'chosen: low pass on the differenced (filtered) joint speed (for J_d)'),
    # Parallel observer, section 5 / Fig. 6.
    _b('observer.enabled', True, 'paper section 5 (off: --no-observer, position control only)'),
    _f('observer.torque_threshold_nm', 0.0025, 'N·m', 0.0, 10.0,
       'paper Fig. 7(d): τ_th = 2.5 N·mm', exclusive=True),
    _f('observer.release_hysteresis_nm', 0.0005, 'N·m', 0.0, 10.0,
       'chosen: leave contact only below τ_th - 0.5 N·mm'),
    _f('observer.min_dwell_s', 0.05, 's', 0.0, 10.0,
       'chosen: minimum time in a mode before the next switch (no chattering)'),
    _f('observer.blend_time_constant_s', 0.03, 's', 0.0, 10.0,
       'chosen: first-order low pass on the command after a switch; any jump within the '
       '±5 A limit moves at most 0.33 A per 1 ms cycle'),
    _f('observer.blend_duration_time_constants', 5.0, '1', 0.0, 100.0,
       'chosen: the low pass is active for this many time constants after a switch'),
    _f('observer.release_margin_rad', 0.0, 'rad', 0.0, 1.0,
       'chosen: how far θ_d must be on the free side of the contact angle to release'),
    _f('observer.lost_contact_margin_rad', 2.0 * _DEG, 'rad', 0.0, 10.0,
       'chosen: release also when the joint moved this far into the obstacle without torque'),
    _f('observer.link_inertia_kg_m2', 2.0e-5, 'kg·m²', 0.0, 1.0,
       'chosen: link inertia subtracted from the torque (J·θ̈) so backlash impacts in free '
       'motion do not look like contact; as hand_sim link.inertia_kg_m2'),
    _f('observer.acceleration_filter_time_constant_s', 0.0, 's', 0.0, 1.0,
       'chosen: low pass on the differenced joint speed for J·θ̈ (0 = raw difference)'),
)

SPECS_BY_KEY: dict[str, ParamSpec] = {spec.key: spec for spec in PARAM_SPECS}
GROUPS: tuple[str, ...] = ('motor', 'bounds', 'reference_bounds', 'smc', 'dynamic_reference',
                           'impedance', 'observer')


def spec_for(key: str) -> ParamSpec:
    """The spec of ``key``; raises ConfigError for an unknown key."""
    spec = SPECS_BY_KEY.get(key)
    if spec is None:
        msg = f'unknown parameter {key!r}'
        raise ConfigError(msg)
    return spec


def check_value(key: str, value: object) -> float | bool | str | tuple[float, float]:
    """Validate ``value`` for ``key`` and return it in its canonical Python type.

    Raises:
        ConfigError: naming the key and the rule (type, range, choices, lower <= upper).
    """
    spec = spec_for(key)
    if spec.kind == 'bool':
        if not isinstance(value, bool):
            msg = f'parameter {key!r} must be a bool (true/false), got {value!r}'
            raise ConfigError(msg)
        return value
    if spec.kind == 'choice':
        if not isinstance(value, str) or value not in spec.choices:
            msg = f'parameter {key!r} must be one of {", ".join(spec.choices)}, got {value!r}'
            raise ConfigError(msg)
        return value
    if spec.kind == 'interval':
        return _check_interval(spec, value)
    return _check_number(spec, key, value)


def _check_number(spec: ParamSpec, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        msg = f'parameter {key!r} must be a number in {spec.unit}, got {value!r}'
        raise ConfigError(msg)
    number = float(value)
    low_ok = number > spec.minimum if spec.exclusive_minimum else number >= spec.minimum
    if not (math.isfinite(number) and low_ok and number <= spec.maximum):
        bracket = '(' if spec.exclusive_minimum else '['
        msg = (f'parameter {key!r} = {value!r} is out of range '
               f'{bracket}{spec.minimum:g}, {spec.maximum:g}] {spec.unit}')
        raise ConfigError(msg)
    return number


def _check_interval(spec: ParamSpec, value: object) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        msg = (f'parameter {spec.key!r} must be a pair [lower, upper] in {spec.unit}, '
               f'got {value!r}')
        raise ConfigError(msg)
    lower = _check_number(spec, spec.key + '[0]', value[0])
    upper = _check_number(spec, spec.key + '[1]', value[1])
    if lower > upper:
        msg = f'parameter {spec.key!r}: lower {lower:g} must not exceed upper {upper:g}'
        raise ConfigError(msg)
    return (lower, upper)
