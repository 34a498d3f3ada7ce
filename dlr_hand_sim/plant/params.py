"""Parameters of the simulated hand: one table of specs, frozen dataclasses built from it.

Every parameter is described once in :data:`PARAM_SPECS` (key, default, unit, valid range and
source). The table drives the defaults, the validation of params files and ROS parameters, and
the check that ``config/hand_sim.yaml`` documents every key. Per-joint arrays are built from the
group defaults, the per-kind joint limits, and per-joint overrides ``joints.<joint>.<key>``.

Frames and units (REP-103): angles in rad, positive = flexion (or abduction away from the middle
finger); torques in N·m; the motor angle is reported *as a joint angle*, i.e. the motor shaft
angle divided by the gear ratio ``g = K_r / n``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant.joints import DIP_DRIVERS, JOINT_NAMES, joint_kind

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    from numpy.typing import NDArray

FloatArray = np.ndarray[Any, np.dtype[np.float64]]


@dataclass(frozen=True)
class ParamSpec:
    """One scalar parameter: dotted key, default, unit, closed valid range and source."""

    key: str
    default: float
    unit: str
    minimum: float
    maximum: float
    source: str
    per_joint: bool = True
    integer: bool = False


def _spec(key: str, default: float, unit: str, minimum: float, maximum: float, source: str,
          **kwargs: bool) -> ParamSpec:
    return ParamSpec(key, default, unit, minimum, maximum, source, **kwargs)


_INF = math.inf
_DEG = math.pi / 180.0

#: Every plant parameter. ``per_joint`` ones may be overridden per joint.
PARAM_SPECS: tuple[ParamSpec, ...] = (
    _spec('substeps', 2, '1', 1, 1000, 'chosen: 0.5 ms substeps at 1 kHz, see docs/model.md',
          per_joint=False, integer=True),
    # Motor (BLDC of the artificial muscle), Table 1.
    _spec('motor.torque_constant_nm_per_a', 9.0e-3, 'N·m/A', 1e-6, 1.0, 'Table 1 (K_I)'),
    _spec('motor.rotor_inertia_kg_m2', 1.62e-7, 'kg·m²', 1e-12, 1e-3, 'Table 1 (J_m)'),
    _spec('motor.viscous_damping_nm_s_per_rad', 1.11e-4, 'N·m·s/rad', 0.0, 1.0, 'Table 1 (B_m)'),
    _spec('motor.back_emf_v_s_per_rad', 2.0e-2, 'V·s/rad', 0.0, 10.0, 'Table 1 (K_b)'),
    _spec('motor.inductance_h', 1.0e-3, 'H', 1e-7, 1.0, 'Table 1 (L_m = 1000 µH)'),
    _spec('motor.resistance_ohm', 7.0, 'Ω', 1e-3, 1e3, 'Table 1 (R_m)'),
    _spec('motor.coulomb_friction_nm', 1.0e-5, 'N·m', 0.0, 1.0,
          'chosen: roller-screw friction at the motor shaft (T_f), 1.1 mA of current'),
    _spec('motor.current_limit_a', 5.0, 'A', 1e-3, 100.0,
          'chosen: peak current of the amplifier; 50°/s needs about 3.6 A against B_m'),
    _spec('motor.supply_voltage_v', 48.0, 'V', 1.0, 1000.0,
          'chosen: amplifier supply, clips R·i + K_b·ω'),
    _spec('motor.screw_ratio', 1.0 / 323.0, '1', 1e-5, 1.0, 'Table 1 (n = 1/323)'),
    _spec('motor.travel_margin_rad', 0.1, 'rad', 0.0, 1.0,
          'chosen: roller-screw end stops, this far beyond the joint limits (joint angle units)'),
    _spec('motor.stop_stiffness_nm_per_rad', 2000.0, 'N·m/rad', 0.0, 1e6,
          'chosen: end stops at the joint-equivalent motor angle'),
    _spec('motor.stop_damping_nm_s_per_rad', 5.0, 'N·m·s/rad', 0.0, 1e4, 'chosen'),
    # Tendon transmission, eqs (1)-(4), (7), Table 1.
    _spec('transmission.pulley_ratio', 1.05, '1', 1e-3, 1e3, 'Table 1 (K_r)'),
    _spec('transmission.tendon_stiffness_n_per_m', 2.86e4, 'N/m', 1.0, 1e8, 'Table 1 (K_t)'),
    _spec('transmission.tendon_damping_nm_s_per_rad', 5.6e-4, 'N·m·s/rad', 0.0, 10.0,
          'Table 1 (B_t)'),
    _spec('transmission.pulley_radius_m', 5.0e-3, 'm', 1e-4, 0.1,
          'chosen: joint pulley radius r_0 (not in the paper); gives 1.43 N·m/rad'),
    _spec('transmission.pretension_n', 20.0, 'N', 0.0, 1e4,
          'chosen: T10 = T20; a tendon goes slack beyond 2·T0·r0 = 0.2 N·m'),
    _spec('transmission.sensing_joint_stiffness_nm_per_rad', 27.3, 'N·m/rad', 1e-3, 1e6,
          'Table 1 (K_s)'),
    _spec('transmission.backlash_rad', 2.0 * _DEG, 'rad', 0.0, 0.5,
          'paper section 6: "about 2° backlash" between motor and joint sensor'),
    # Link (phalanges driven by the joint).
    _spec('link.inertia_kg_m2', 2.0e-5, 'kg·m²', 1e-9, 1.0,
          'chosen: two phalanges of about 20 g at 30 mm'),
    _spec('link.viscous_damping_nm_s_per_rad', 1.0e-4, 'N·m·s/rad', 0.0, 10.0,
          'chosen: bearing damping'),
    _spec('link.coulomb_friction_nm', 3.0e-4, 'N·m', 0.0, 1.0,
          'chosen: joint bearing friction (0.3 N·mm)'),
    _spec('link.gravity_torque_nm', 0.0, 'N·m', 0.0, 1.0,
          'chosen: amplitude of T_g = A·cos(q + phase); 0 = hand in a horizontal plane'),
    _spec('link.gravity_phase_rad', 0.0, 'rad', -2 * math.pi, 2 * math.pi, 'chosen'),
    _spec('link.limit_stiffness_nm_per_rad', 50.0, 'N·m/rad', 0.0, 1e6,
          'chosen: mechanical joint stops'),
    _spec('link.limit_damping_nm_s_per_rad', 0.05, 'N·m·s/rad', 0.0, 1e3, 'chosen'),
    _spec('link.dip_coupling_ratio', 1.0, '1', 0.0, 2.0,
          'chosen: DIP follows PIP 1:1 through the tendons (paper section 1)'),
    # Sensors.
    _spec('sensors.hall_counts_per_rev', 4096, '1', 0, 1 << 24,
          'chosen: tracking converter resolution at the motor shaft (0 = ideal)', integer=True),
    _spec('sensors.psd_noise_std_rad', 0.0, 'rad', 0.0, 1.0, 'chosen: off by default'),
    _spec('sensors.psd_offset_rad', 0.0, 'rad', -1.0, 1.0, 'chosen: off by default'),
    _spec('sensors.torque_noise_std_nm', 0.0, 'N·m', 0.0, 1.0, 'chosen: off by default'),
    _spec('sensors.torque_offset_nm', 0.0, 'N·m', -1.0, 1.0, 'chosen: off by default'),
    _spec('sensors.hall_noise_std_rad', 0.0, 'rad', 0.0, 1.0,
          'chosen: joint-equivalent, off by default'),
    _spec('sensors.noise_seed', 0, '1', 0, 2**31 - 1, 'chosen', per_joint=False, integer=True),
    # Environment: obstacles on both sides of each joint (none by default).
    _spec('environment.lower_obstacle_rad', -_INF, 'rad', -_INF, _INF,
          'chosen: contact when the joint angle is below it (-.inf = none)'),
    _spec('environment.upper_obstacle_rad', _INF, 'rad', -_INF, _INF,
          'chosen: contact when the joint angle is above it (.inf = none)'),
    _spec('environment.stiffness_nm_per_rad', 150.0, 'N·m/rad', 0.0, 1e6,
          'chosen: K_e of a stiff object; fig7c needs K_e ≳ 90 for a 150 ms rise'),
    _spec('environment.damping_nm_s_per_rad', 0.02, 'N·m·s/rad', 0.0, 1e3, 'chosen'),
)

#: Joint limits per kind of joint [rad], chosen for a human-like finger.
DEFAULT_LIMITS_RAD: dict[str, tuple[float, float]] = {
    'abd': (-30.0 * _DEG, 30.0 * _DEG),
    'mcp': (-10.0 * _DEG, 90.0 * _DEG),
    'pip': (-5.0 * _DEG, 110.0 * _DEG),
}

SPECS_BY_KEY: dict[str, ParamSpec] = {spec.key: spec for spec in PARAM_SPECS}
_LIMIT_KEYS = ('limits.lower_rad', 'limits.upper_rad')


@dataclass(frozen=True)
class MotorParams:
    """BLDC motor, current amplifier and roller screw, per joint (arrays of shape (n,)).

    Electrical and mechanical values are at the motor shaft as in Table 1.
    """

    torque_constant_nm_per_a: FloatArray
    rotor_inertia_kg_m2: FloatArray
    viscous_damping_nm_s_per_rad: FloatArray
    back_emf_v_s_per_rad: FloatArray
    inductance_h: FloatArray
    resistance_ohm: FloatArray
    coulomb_friction_nm: FloatArray
    current_limit_a: FloatArray
    supply_voltage_v: FloatArray
    screw_ratio: FloatArray
    travel_margin_rad: FloatArray
    stop_stiffness_nm_per_rad: FloatArray
    stop_damping_nm_s_per_rad: FloatArray


@dataclass(frozen=True)
class TransmissionParams:
    """Tendon-pulley transmission and sensing joint, per joint."""

    pulley_ratio: FloatArray
    tendon_stiffness_n_per_m: FloatArray
    tendon_damping_nm_s_per_rad: FloatArray
    pulley_radius_m: FloatArray
    pretension_n: FloatArray
    sensing_joint_stiffness_nm_per_rad: FloatArray
    backlash_rad: FloatArray


@dataclass(frozen=True)
class LinkParams:
    """The driven phalanges, joint stops, gravity and the DIP coupling, per joint."""

    inertia_kg_m2: FloatArray
    viscous_damping_nm_s_per_rad: FloatArray
    coulomb_friction_nm: FloatArray
    gravity_torque_nm: FloatArray
    gravity_phase_rad: FloatArray
    limit_stiffness_nm_per_rad: FloatArray
    limit_damping_nm_s_per_rad: FloatArray
    dip_coupling_ratio: FloatArray
    lower_limit_rad: FloatArray
    upper_limit_rad: FloatArray


@dataclass(frozen=True)
class SensorParams:
    """Hall (motor), PSD (joint) and strain-gauge (torque) sensors, per joint."""

    hall_counts_per_rev: FloatArray
    psd_noise_std_rad: FloatArray
    psd_offset_rad: FloatArray
    torque_noise_std_nm: FloatArray
    torque_offset_nm: FloatArray
    hall_noise_std_rad: FloatArray


@dataclass(frozen=True)
class EnvironmentParams:
    """Obstacles each joint meets, on the lower and the upper side, per joint."""

    lower_obstacle_rad: FloatArray
    upper_obstacle_rad: FloatArray
    stiffness_nm_per_rad: FloatArray
    damping_nm_s_per_rad: FloatArray


@dataclass(frozen=True)
class PlantParams:
    """All parameters of the simulated hand for ``len(joint_names)`` joints."""

    joint_names: tuple[str, ...]
    substeps: int
    noise_seed: int
    motor: MotorParams
    transmission: TransmissionParams
    link: LinkParams
    sensors: SensorParams
    environment: EnvironmentParams
    dip_driver_index: tuple[int, ...] = field(default=())

    @property
    def joint_count(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    @property
    def gear_ratio(self) -> FloatArray:
        """Motor shaft rad per joint rad, ``g = K_r / n`` (about 339)."""
        ratio: FloatArray = self.transmission.pulley_ratio / self.motor.screw_ratio
        return ratio

    def index_of(self, joint_name: str) -> int:
        """Index of ``joint_name`` in the arrays; raises ConfigError if unknown."""
        try:
            return self.joint_names.index(joint_name)
        except ValueError as err:
            msg = f'unknown joint {joint_name!r}; known: {", ".join(self.joint_names)}'
            raise ConfigError(msg) from err


def _group_fields(prefix: str) -> list[str]:
    return [spec.key.split('.', 1)[1] for spec in PARAM_SPECS if spec.key.startswith(prefix)]


def default_flat_params() -> dict[str, float | int]:
    """The defaults of every scalar parameter, by dotted key."""
    return {spec.key: (int(spec.default) if spec.integer else spec.default)
            for spec in PARAM_SPECS}


def validate_value(key: str, value: object) -> float | int:
    """Check one value against its spec and return it as float (or int); raise ConfigError."""
    spec = _spec_for(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        msg = f'parameter {key!r} must be a number in {spec.unit}, got {value!r}'
        raise ConfigError(msg)
    if spec.integer and float(value) != int(value):
        msg = f'parameter {key!r} must be an integer, got {value!r}'
        raise ConfigError(msg)
    number = float(value)
    if math.isnan(number) or not spec.minimum <= number <= spec.maximum:
        msg = (f'parameter {key!r} = {value!r} is out of range '
               f'[{spec.minimum:g}, {spec.maximum:g}] {spec.unit}')
        raise ConfigError(msg)
    return int(number) if spec.integer else number


def _spec_for(key: str) -> ParamSpec:
    if key in SPECS_BY_KEY:
        return SPECS_BY_KEY[key]
    if key in _LIMIT_KEYS:
        return ParamSpec(key, 0.0, 'rad', -math.pi, math.pi, 'joint limits')
    msg = f'unknown parameter {key!r}'
    raise ConfigError(msg)


def build_plant_params(
    flat: Mapping[str, object] | None = None,
    joint_names: Sequence[str] = JOINT_NAMES,
) -> PlantParams:
    """Build validated :class:`PlantParams` from dotted keys (as ROS parameters come).

    Args:
        flat: Values by dotted key, e.g. ``{'motor.current_limit_a': 3.0,
            'joints.index_pip.environment.upper_obstacle_rad': 0.26}``. Missing keys take
            their defaults. Keys may carry a leading ``plant.`` group.
        joint_names: The actuated joints, in array order.

    Raises:
        ConfigError: on an unknown key, a wrong type or an out-of-range value (named).
    """
    names = tuple(joint_names)
    if len(set(names)) != len(names) or not names:
        msg = f'joint names must be unique and non-empty, got {names!r}'
        raise ConfigError(msg)
    scalars: dict[str, float | int] = default_flat_params()
    overrides: dict[str, dict[str, float | int]] = {}
    for raw_key, value in (flat or {}).items():
        key = raw_key.removeprefix('plant.')
        if key.startswith('joints.'):
            joint, _, sub_key = key.removeprefix('joints.').partition('.')
            if joint not in names:
                msg = f'parameter {raw_key!r} names unknown joint {joint!r}'
                raise ConfigError(msg)
            spec = _spec_for(sub_key)
            if not spec.per_joint:
                msg = f'parameter {sub_key!r} cannot be set per joint ({raw_key!r})'
                raise ConfigError(msg)
            overrides.setdefault(joint, {})[sub_key] = validate_value(sub_key, value)
        else:
            scalars[key] = validate_value(key, value)
    columns = _per_joint_columns(scalars, overrides, names)
    return _assemble(names, scalars, columns)


def _per_joint_columns(
    scalars: Mapping[str, float | int],
    overrides: Mapping[str, Mapping[str, float | int]],
    names: tuple[str, ...],
) -> dict[str, FloatArray]:
    keys = [spec.key for spec in PARAM_SPECS if spec.per_joint]
    columns = {key: np.full(len(names), float(scalars[key])) for key in keys}
    lower = np.empty(len(names))
    upper = np.empty(len(names))
    for index, name in enumerate(names):
        base_name = name.split('_', 1)[1] if name.startswith('hand') else name
        lower[index], upper[index] = DEFAULT_LIMITS_RAD[joint_kind(base_name)]
        for key, value in overrides.get(name, {}).items():
            if key == 'limits.lower_rad':
                lower[index] = value
            elif key == 'limits.upper_rad':
                upper[index] = value
            else:
                columns[key][index] = float(value)
    bad = np.flatnonzero(lower >= upper)
    if bad.size:
        msg = f'joint {names[bad[0]]!r}: limits.lower_rad must be below limits.upper_rad'
        raise ConfigError(msg)
    columns['limits.lower_rad'] = lower
    columns['limits.upper_rad'] = upper
    return columns


def _assemble(
    names: tuple[str, ...],
    scalars: Mapping[str, float | int],
    columns: Mapping[str, FloatArray],
) -> PlantParams:
    def group(prefix: str) -> dict[str, FloatArray]:
        return {name: _frozen(columns[f'{prefix}.{name}']) for name in _group_fields(prefix + '.')
                if f'{prefix}.{name}' in columns}

    link = group('link')
    link['lower_limit_rad'] = _frozen(columns['limits.lower_rad'])
    link['upper_limit_rad'] = _frozen(columns['limits.upper_rad'])
    environment = EnvironmentParams(**group('environment'))
    _check_environment(names, environment)
    return PlantParams(
        joint_names=names,
        substeps=int(scalars['substeps']),
        noise_seed=int(scalars['sensors.noise_seed']),
        motor=MotorParams(**group('motor')),
        transmission=TransmissionParams(**group('transmission')),
        link=LinkParams(**link),
        sensors=SensorParams(**group('sensors')),
        environment=environment,
        dip_driver_index=_dip_drivers(names),
    )


def _check_environment(names: tuple[str, ...], environment: EnvironmentParams) -> None:
    bad = np.flatnonzero(environment.lower_obstacle_rad >= environment.upper_obstacle_rad)
    if bad.size:
        msg = (f'joint {names[bad[0]]!r}: environment.lower_obstacle_rad must be below '
               'environment.upper_obstacle_rad')
        raise ConfigError(msg)


def _dip_drivers(names: tuple[str, ...]) -> tuple[int, ...]:
    return tuple(names.index(driver) for driver in DIP_DRIVERS if driver in names)


def _frozen(values: NDArray[np.float64]) -> FloatArray:
    array: FloatArray = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


def default_plant_params(joint_names: Sequence[str] = JOINT_NAMES) -> PlantParams:
    """The default hand (Table 1 values and the documented choices)."""
    return build_plant_params({}, joint_names)


def flatten_mapping(tree: Mapping[str, Any], prefix: str = '') -> dict[str, object]:
    """Flatten nested dicts into dotted keys, the way ROS 2 reads nested params files."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        dotted = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_mapping(value, dotted + '.'))
        else:
            flat[dotted] = value
    return flat


def select_plant_keys(flat: Mapping[str, object]) -> dict[str, object]:
    """The ``plant.*`` entries of a node's flat parameters, with the prefix kept."""
    return {key: value for key, value in flat.items() if key.startswith('plant.')}


def known_keys() -> Iterable[str]:
    """Every dotted key a params file may set (without per-joint overrides)."""
    yield from SPECS_BY_KEY
    yield from _LIMIT_KEYS
