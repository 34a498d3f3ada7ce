"""Frozen, validated settings of the controller: one joint's settings and the whole config.

Every field corresponds to a key of :data:`~dlr_hand_control.control.specs.PARAM_SPECS`
(``<group>.<field>``) whose default, unit and range it takes; construction validates every
field and raises :class:`~dlr_hand_control.errors.ConfigError` naming the key. A
:class:`ControllerConfig` also designs the sliding mode gains of every joint, so a config that
violates (17) or (18) cannot be built (:class:`~dlr_hand_control.errors.DesignError`).
The defaults written here equal the table's (a test checks it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from dlr_hand_control.control.arrays import FloatArray, frozen
from dlr_hand_control.control.design import (
    Interval,
    MotorModel,
    PlantBounds,
    ReferenceBounds,
    SmcDesign,
    design_smc,
)
from dlr_hand_control.control.dynref import DynamicReferenceArrays
from dlr_hand_control.control.impedance import ImpedanceGains
from dlr_hand_control.control.observer import ObserverSettingsArrays
from dlr_hand_control.control.smc import SmcGains
from dlr_hand_control.control.specs import SPECS_BY_KEY
from dlr_hand_control.control.validation import validate_fields
from dlr_hand_control.errors import ConfigError, DesignError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence


def _bound(name: str) -> Interval:
    value = SPECS_BY_KEY[f'bounds.{name}'].default
    if not isinstance(value, tuple):
        msg = f'bounds.{name} is not an interval in the parameter table'
        raise TypeError(msg)
    return Interval(*value)


def default_plant_bounds() -> PlantBounds:
    """The bounds of config/joint_controller.yaml around the Table 1 motor."""
    return PlantBounds(
        nominal=MotorModel(),
        inertia_kg_m2=_bound('inertia_kg_m2'),
        damping_nm_s_per_rad=_bound('damping_nm_s_per_rad'),
        torque_constant_nm_per_a=_bound('torque_constant_nm_per_a'),
        resistance_ohm=_bound('resistance_ohm'),
        inductance_h=_bound('inductance_h'),
        friction_nm=_bound('friction_nm'),
        gravity_nm=_bound('gravity_nm'),
        load_torque_nm=_bound('load_torque_nm'),
    )


@dataclass(frozen=True)
class SmcSettings:
    """Sliding mode law settings (keys ``smc.*``); see the parameter table for units."""

    c1: float = 22500.0
    c2: float = 300.0
    boundary_layer_rad_s2: float = 0.0
    d_margin_a: float = 0.0
    equivalent_control: bool = True
    switching_gain: str = 'scheduled'
    acceleration_filter_time_constant_s: float = 1.0e-3

    def __post_init__(self) -> None:
        validate_fields(self, 'smc')


@dataclass(frozen=True)
class DynamicReferenceSettings:
    """Dynamic variable reference (keys ``dynamic_reference.*``)."""

    enabled: bool = True
    gain_per_s: float = 15.0
    max_rate_rad_s: float = 0.35
    max_correction_rad: float = math.radians(3.0)

    def __post_init__(self) -> None:
        validate_fields(self, 'dynamic_reference')


@dataclass(frozen=True)
class ImpedanceSettings:
    """Impedance torque control (keys ``impedance.*``)."""

    k_d_nm_per_rad: float = 0.57
    b_d_nm_s_per_rad: float = 6.0
    j_d_kg_m2: float = 0.0
    desired_velocity_weight: float = 0.0
    kp_a_per_nm: float = 300.0
    ki_a_per_nm_s: float = 6000.0
    integrator_limit_a: float = 0.05
    antiwindup_gain_per_s: float = 200.0
    inertia_feedforward: float = 1.0
    damping_feedforward: float = 0.8
    friction_feedforward: float = 0.0
    friction_velocity_rad_s: float = 0.01
    velocity_filter_time_constant_s: float = 3.0e-3
    acceleration_filter_time_constant_s: float = 2.0e-3

    def __post_init__(self) -> None:
        validate_fields(self, 'impedance')


@dataclass(frozen=True)
class ObserverSettings:
    """Parallel observer (keys ``observer.*``)."""

    enabled: bool = True
    torque_threshold_nm: float = 0.0025
    release_hysteresis_nm: float = 0.0005
    min_dwell_s: float = 0.05
    blend_time_constant_s: float = 0.03
    blend_duration_time_constants: float = 5.0
    release_margin_rad: float = 0.0
    lost_contact_margin_rad: float = math.radians(2.0)
    link_inertia_kg_m2: float = 2.0e-5
    acceleration_filter_time_constant_s: float = 0.0

    def __post_init__(self) -> None:
        validate_fields(self, 'observer')
        if self.release_hysteresis_nm >= self.torque_threshold_nm:
            msg = (f'parameter observer.release_hysteresis_nm = {self.release_hysteresis_nm:g} '
                   f'N·m must be below observer.torque_threshold_nm = '
                   f'{self.torque_threshold_nm:g} N·m (the release threshold must be > 0)')
            raise ConfigError(msg)


@dataclass(frozen=True)
class JointSettings:
    """Everything the controller needs for one joint."""

    current_limit_a: float = 5.0
    bounds: PlantBounds = field(default_factory=default_plant_bounds)
    reference_bounds: ReferenceBounds = field(default_factory=ReferenceBounds)
    smc: SmcSettings = field(default_factory=SmcSettings)
    dynamic_reference: DynamicReferenceSettings = field(default_factory=DynamicReferenceSettings)
    impedance: ImpedanceSettings = field(default_factory=ImpedanceSettings)
    observer: ObserverSettings = field(default_factory=ObserverSettings)

    def __post_init__(self) -> None:
        validate_fields(self, '')

    @property
    def motor(self) -> MotorModel:
        """The nominal motor model (``bounds.nominal``)."""
        return self.bounds.nominal

    def design(self) -> SmcDesign:
        """The sliding mode design of this joint; raises DesignError per (17)/(18)."""
        return design_smc(self.bounds, self.reference_bounds, self.smc.c1, self.smc.c2,
                          d_margin_a=self.smc.d_margin_a,
                          equivalent_control=self.smc.equivalent_control)


@dataclass(frozen=True)
class VectorisedConfig:
    """The per-joint settings laid out as arrays for the vectorised step."""

    current_limit_a: FloatArray
    gear_ratio: FloatArray
    smc: SmcGains
    smc_acceleration_time_constant_s: FloatArray
    dynamic_reference: DynamicReferenceArrays
    impedance: ImpedanceGains
    joint_velocity_time_constant_s: FloatArray
    joint_acceleration_time_constant_s: FloatArray
    observer: ObserverSettingsArrays
    observer_link_inertia_kg_m2: FloatArray
    observer_acceleration_time_constant_s: FloatArray
    blend_time_constant_s: FloatArray
    blend_window_s: FloatArray


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of a controller for ``joint_names`` (1 to any number of joints).

    Attributes:
        joint_names: The joints, in array order (unique, non-empty).
        joints: One :class:`JointSettings` per joint.
        designs: The sliding mode design of every joint (computed, not passed).
        arrays: The settings as per-joint arrays (computed, not passed).

    Raises:
        ConfigError: on mismatched lengths or duplicate names.
        DesignError: when a joint's design violates (17) or (18) (the joint is named).
    """

    joint_names: tuple[str, ...]
    joints: tuple[JointSettings, ...]
    designs: tuple[SmcDesign, ...] = field(init=False, repr=False, compare=False)
    arrays: VectorisedConfig = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names, joints = tuple(self.joint_names), tuple(self.joints)
        if not names or len(set(names)) != len(names):
            msg = f'joint names must be unique and non-empty, got {names!r}'
            raise ConfigError(msg)
        if len(joints) != len(names):
            msg = f'{len(joints)} joint settings given for {len(names)} joints {names!r}'
            raise ConfigError(msg)
        object.__setattr__(self, 'joint_names', names)
        object.__setattr__(self, 'joints', joints)
        designs = _design_all(names, joints)
        object.__setattr__(self, 'designs', designs)
        object.__setattr__(self, 'arrays', _vectorise(joints, designs))

    @staticmethod
    def uniform(joint_names: Sequence[str], settings: JointSettings | None = None,
                ) -> ControllerConfig:
        """The same settings (default: the defaults) for every joint."""
        joint = settings if settings is not None else JointSettings()
        return ControllerConfig(tuple(joint_names), tuple(joint for _ in joint_names))

    @property
    def joint_count(self) -> int:
        """Number of joints."""
        return len(self.joint_names)


def _design_all(names: tuple[str, ...], joints: tuple[JointSettings, ...]
                ) -> tuple[SmcDesign, ...]:
    cache: dict[JointSettings, SmcDesign] = {}
    designs = []
    for name, joint in zip(names, joints, strict=True):
        if joint not in cache:
            try:
                cache[joint] = joint.design()
            except DesignError as err:
                msg = f'joint {name!r}: {err}'
                raise DesignError(msg) from err
        designs.append(cache[joint])
    return tuple(designs)


def _vectorise(joints: tuple[JointSettings, ...], designs: tuple[SmcDesign, ...]
               ) -> VectorisedConfig:
    def col(getter: Callable[[JointSettings], float]) -> FloatArray:
        return frozen([getter(joint) for joint in joints])

    gear = col(lambda j: j.motor.gear_ratio)
    observer = ObserverSettingsArrays(
        enabled=np.array([j.observer.enabled for j in joints]),
        threshold_nm=col(lambda j: j.observer.torque_threshold_nm),
        release_nm=col(lambda j: j.observer.torque_threshold_nm
                       - j.observer.release_hysteresis_nm),
        min_dwell_s=col(lambda j: j.observer.min_dwell_s),
        release_margin_rad=col(lambda j: j.observer.release_margin_rad),
        lost_contact_margin_rad=col(lambda j: j.observer.lost_contact_margin_rad),
    )
    blend_tc = col(lambda j: j.observer.blend_time_constant_s)
    return VectorisedConfig(
        current_limit_a=col(lambda j: j.current_limit_a),
        gear_ratio=gear,
        smc=SmcGains.from_designs(
            designs,
            boundary_layer_rad_s2=[j.smc.boundary_layer_rad_s2 for j in joints],
            scheduled=[j.smc.switching_gain == 'scheduled' for j in joints]),
        smc_acceleration_time_constant_s=col(lambda j: j.smc.acceleration_filter_time_constant_s),
        dynamic_reference=DynamicReferenceArrays(
            enabled=np.array([j.dynamic_reference.enabled for j in joints]),
            gain_per_s=col(lambda j: j.dynamic_reference.gain_per_s),
            max_rate_rad_s=col(lambda j: j.dynamic_reference.max_rate_rad_s),
            max_correction_rad=col(lambda j: j.dynamic_reference.max_correction_rad),
        ),
        impedance=_impedance_gains(joints, gear),
        joint_velocity_time_constant_s=col(
            lambda j: j.impedance.velocity_filter_time_constant_s),
        joint_acceleration_time_constant_s=col(
            lambda j: j.impedance.acceleration_filter_time_constant_s),
        observer=observer,
        observer_link_inertia_kg_m2=col(lambda j: j.observer.link_inertia_kg_m2),
        observer_acceleration_time_constant_s=col(
            lambda j: j.observer.acceleration_filter_time_constant_s),
        blend_time_constant_s=blend_tc,
        blend_window_s=frozen(blend_tc * col(
            lambda j: j.observer.blend_duration_time_constants)),
    )


def _impedance_gains(joints: tuple[JointSettings, ...], gear: FloatArray) -> ImpedanceGains:
    def col(getter: Callable[[JointSettings], float]) -> FloatArray:
        return frozen([getter(joint) for joint in joints])

    return ImpedanceGains(
        stiffness_nm_per_rad=col(lambda j: j.impedance.k_d_nm_per_rad),
        damping_nm_s_per_rad=col(lambda j: j.impedance.b_d_nm_s_per_rad),
        inertia_kg_m2=col(lambda j: j.impedance.j_d_kg_m2),
        desired_velocity_weight=col(lambda j: j.impedance.desired_velocity_weight),
        kp_a_per_nm=col(lambda j: j.impedance.kp_a_per_nm),
        ki_a_per_nm_s=col(lambda j: j.impedance.ki_a_per_nm_s),
        integrator_limit_a=col(lambda j: j.impedance.integrator_limit_a),
        antiwindup_gain_per_s=col(lambda j: j.impedance.antiwindup_gain_per_s),
        reflected_inertia_kg_m2=frozen(gear**2 * col(
            lambda j: j.impedance.inertia_feedforward * j.motor.inertia_kg_m2)),
        reflected_damping_nm_s_per_rad=frozen(gear**2 * col(
            lambda j: j.impedance.damping_feedforward * j.motor.damping_nm_s_per_rad)),
        reflected_friction_nm=frozen(gear * col(
            lambda j: j.impedance.friction_feedforward * j.motor.coulomb_friction_nm)),
        friction_velocity_rad_s=col(lambda j: j.impedance.friction_velocity_rad_s),
        torque_per_amp_nm_per_a=frozen(gear * col(
            lambda j: j.motor.torque_constant_nm_per_a)),
    )
