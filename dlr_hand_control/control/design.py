"""Sliding mode gain design from parameter bounds, eqs (13)-(18) of the paper.

The plant of the design is the paper's state-space model (8) of one motor, with state
``x1 = θ_m`` (motor *shaft* angle), ``x2 = dθ_m/dt``, ``x3 = d²θ_m/dt²`` and the current
command as input::

    dx3/dt = -a1·x2 - a2·x3 + b·u - (R_m/(J_m·L_m))·T_dist
    a1 = B_m·R_m/(J_m·L_m),  a2 = B_m/J_m + R_m/L_m,  b = K_I·R_m/(J_m·L_m)

With ``E = R - X``, ``s = c1·e1 + c2·e2 + e3`` and ``u = ψ1·e1 + ψ2·e2 + d·sgn(s) + u_eq``::

    ds/dt = (c2 - a2)·s + [c1·(a2 - c2) - b·ψ1]·e1 + [c1 - a1 - c2·(c2 - a2) - b·ψ2]·e2
            + F - b·(d·sgn(s) + u_eq)
    F = dr3/dt + a1·r2 + a2·r3 + (R_m/(J_m·L_m))·T_dist

so ``s·ds/dt < 0`` near ``s = 0`` when (18) ``c2 < a2`` makes the first term negative, when
``ψ_i`` is at least (e_i·s > 0: α_i, the max) or at most (e_i·s < 0: β_i, the min) the bracket's
zero over every parameter corner, and when ``b·d > |F - b·u_eq|``, eq. (13). Each expression is
monotone in each parameter separately, so its extremes over the parameter box lie on the 32
corners. Two misprints of the paper are corrected (docs/control.md): the α formulas print
``K_I/J_m`` where ``R_m/L_m`` belongs (``a2 = B_m/J_m + R_m/L_m``), and (14)/(15) print ``> 0``
for both cases.

The joint-side quantities (reference bounds, gravity and load torque) are reflected to the
motor shaft with the gear ratio ``g = K_r/n`` [motor rad per joint rad].
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from dlr_hand_control.control.arrays import FloatArray
from dlr_hand_control.control.validation import validate_fields
from dlr_hand_control.errors import ConfigError, DesignError

#: Relative tolerance of (17) so that c2 = 2·sqrt(c1) computed in floating point passes.
_EQUALITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Interval:
    """A closed interval ``[lower, upper]`` of one plant parameter (unit of that parameter)."""

    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)):
            msg = f'interval bounds must be finite, got [{self.lower!r}, {self.upper!r}]'
            raise ConfigError(msg)
        if self.lower > self.upper:
            msg = f'interval lower {self.lower:g} must not exceed upper {self.upper:g}'
            raise ConfigError(msg)

    @property
    def midpoint(self) -> float:
        """``(lower + upper) / 2``."""
        return 0.5 * (self.lower + self.upper)

    def contains(self, value: float) -> bool:
        """Whether ``lower <= value <= upper``."""
        return self.lower <= value <= self.upper


@dataclass(frozen=True)
class MotorModel:
    """Nominal motor and transmission of one joint (Table 1, motor-shaft units, SI).

    Attributes:
        inertia_kg_m2: Rotor plus screw inertia J_m [kg·m²].
        damping_nm_s_per_rad: Viscous damping B_m [N·m·s/rad].
        torque_constant_nm_per_a: Torque constant K_I [N·m/A].
        resistance_ohm: Terminal resistance R_m [Ω].
        inductance_h: Armature inductance L_m [H].
        coulomb_friction_nm: Coulomb friction T_f at the motor shaft [N·m].
        screw_ratio: Roller-screw reduction n [1] (1/323).
        pulley_ratio: Pulley radii ratio K_r [1] (1.05).
    """

    inertia_kg_m2: float = 1.62e-7
    damping_nm_s_per_rad: float = 1.11e-4
    torque_constant_nm_per_a: float = 9.0e-3
    resistance_ohm: float = 7.0
    inductance_h: float = 1.0e-3
    coulomb_friction_nm: float = 1.0e-5
    screw_ratio: float = 1.0 / 323.0
    pulley_ratio: float = 1.05

    def __post_init__(self) -> None:
        validate_fields(self, 'motor')

    @property
    def gear_ratio(self) -> float:
        """``g = K_r / n``: motor shaft rad per joint rad (339.15 for Table 1)."""
        return self.pulley_ratio / self.screw_ratio


@dataclass(frozen=True)
class PlantBounds:
    """Lower/upper bounds of the plant for the design, around a nominal motor model.

    Attributes:
        nominal: The nominal model (inside every motor interval); also gives ``g``.
        inertia_kg_m2: Bounds of J_m [kg·m²].
        damping_nm_s_per_rad: Bounds of B_m [N·m·s/rad].
        torque_constant_nm_per_a: Bounds of K_I [N·m/A].
        resistance_ohm: Bounds of R_m [Ω].
        inductance_h: Bounds of L_m [H].
        friction_nm: Signed range of the Coulomb friction T_f at the motor shaft [N·m].
        gravity_nm: Signed range of the gravity torque T_g at the joint [N·m].
        load_torque_nm: Signed range of the load torque τ_L at the joint [N·m].
    """

    nominal: MotorModel
    inertia_kg_m2: Interval
    damping_nm_s_per_rad: Interval
    torque_constant_nm_per_a: Interval
    resistance_ohm: Interval
    inductance_h: Interval
    friction_nm: Interval
    gravity_nm: Interval
    load_torque_nm: Interval

    def __post_init__(self) -> None:
        validate_fields(self, 'bounds')
        for name in ('inertia_kg_m2', 'damping_nm_s_per_rad', 'torque_constant_nm_per_a',
                     'resistance_ohm', 'inductance_h'):
            interval: Interval = getattr(self, name)
            value = getattr(self.nominal, name)
            if not interval.contains(value):
                msg = (f'parameter bounds.{name} = [{interval.lower:g}, {interval.upper:g}] '
                       f'must contain the nominal motor.{name} = {value:g}')
                raise ConfigError(msg)

    @property
    def disturbance_nm(self) -> Interval:
        """Range of ``T_f + (T_g + τ_L)/g``, the disturbance of (8) at the motor shaft [N·m]."""
        gear = self.nominal.gear_ratio
        return Interval(
            self.friction_nm.lower + (self.gravity_nm.lower + self.load_torque_nm.lower) / gear,
            self.friction_nm.upper + (self.gravity_nm.upper + self.load_torque_nm.upper) / gear,
        )


@dataclass(frozen=True)
class ReferenceBounds:
    """Largest magnitudes of the joint reference the design must cover (joint side).

    Attributes:
        velocity_rad_s: max |dθ_d/dt| [rad/s].
        acceleration_rad_s2: max |d²θ_d/dt²| [rad/s²].
        jerk_rad_s3: max |d³θ_d/dt³| [rad/s³].
    """

    velocity_rad_s: float = 1.0
    acceleration_rad_s2: float = 80.0
    jerk_rad_s3: float = 800.0

    def __post_init__(self) -> None:
        validate_fields(self, 'reference_bounds')


@dataclass(frozen=True)
class SmcDesign:
    """Result of :func:`design_smc`; gains at the motor shaft (motor rad, motor rad/s).

    The law is ``u = ψ1·e1 + ψ2·e2 + d·sgn(s) + u_eq`` [A] with ``e`` in motor-shaft units.

    Attributes:
        c1: Surface weight of e1 [1/s²].
        c2: Surface weight of e2 [1/s] (c3 = 1).
        alpha1_a_per_rad: ψ1 when e1·s > 0 [A per motor rad].
        beta1_a_per_rad: ψ1 when e1·s < 0 [A per motor rad].
        alpha2_a_s_per_rad: ψ2 when e2·s > 0 [A per motor rad/s].
        beta2_a_s_per_rad: ψ2 when e2·s < 0 [A per motor rad/s].
        d_a: Dither gain of (13) at the reference bounds (worst case) [A].
        d0_a: Part of d that does not depend on the reference (disturbances, margin) [A].
        d_velocity_a_s_per_rad: Part of d per |r2| [A per motor rad/s].
        d_acceleration_a_s2_per_rad: Part of d per |r3| [A per motor rad/s²].
        d_jerk_a_s3_per_rad: Part of d per |dr3/dt| [A per motor rad/s³].
        equivalent_control: Whether u_eq (nominal model) is part of the law.
        ueq_velocity_a_s_per_rad: u_eq per r2, ``B_m/K_I`` [A per motor rad/s].
        ueq_acceleration_a_s2_per_rad: u_eq per r3, ``a2/b`` [A per motor rad/s²].
        ueq_jerk_a_s3_per_rad: u_eq per dr3/dt, ``1/b`` [A per motor rad/s³].
        ueq_disturbance_a: u_eq for the nominal (mid-range) disturbance [A].
        stability_margin_per_s: ``c2 - 2·sqrt(c1)`` of (17) [1/s], >= 0.
        hitting_margin_per_s: ``min(a2) - c2`` of (18) over the corners [1/s], > 0.
        min_a2_per_s: ``min(B_m/J_m + R_m/L_m)`` over the corners [1/s].
        gear_ratio: ``g`` [motor rad per joint rad].
    """

    c1: float
    c2: float
    alpha1_a_per_rad: float
    beta1_a_per_rad: float
    alpha2_a_s_per_rad: float
    beta2_a_s_per_rad: float
    d_a: float
    d0_a: float
    d_velocity_a_s_per_rad: float
    d_acceleration_a_s2_per_rad: float
    d_jerk_a_s3_per_rad: float
    equivalent_control: bool
    ueq_velocity_a_s_per_rad: float
    ueq_acceleration_a_s2_per_rad: float
    ueq_jerk_a_s3_per_rad: float
    ueq_disturbance_a: float
    stability_margin_per_s: float
    hitting_margin_per_s: float
    min_a2_per_s: float
    gear_ratio: float

    def as_dict(self) -> dict[str, float | bool]:
        """All fields by name (for JSON reports)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass(frozen=True)
class _Corners:
    """The 32 corners of the (J_m, B_m, K_I, R_m, L_m) box and the model terms there."""

    inertia: FloatArray
    damping: FloatArray
    torque_constant: FloatArray
    resistance: FloatArray
    inductance: FloatArray

    @staticmethod
    def of(bounds: PlantBounds) -> _Corners:
        intervals = (bounds.inertia_kg_m2, bounds.damping_nm_s_per_rad,
                     bounds.torque_constant_nm_per_a, bounds.resistance_ohm, bounds.inductance_h)
        grid = np.array(list(itertools.product(*((i.lower, i.upper) for i in intervals))))
        return _Corners(*(grid[:, column] for column in range(5)))

    @property
    def a1(self) -> FloatArray:
        result: FloatArray = (self.damping * self.resistance / (self.inertia * self.inductance))
        return result

    @property
    def a2(self) -> FloatArray:
        result: FloatArray = self.damping / self.inertia + self.resistance / self.inductance
        return result

    @property
    def b(self) -> FloatArray:
        result: FloatArray = (self.torque_constant * self.resistance
                              / (self.inertia * self.inductance))
        return result

    def describe(self, index: int) -> str:
        return (f'J_m={self.inertia[index]:.4g} kg·m², B_m={self.damping[index]:.4g} N·m·s/rad,'
                f' K_I={self.torque_constant[index]:.4g} N·m/A, R_m={self.resistance[index]:.4g}'
                f' Ω, L_m={self.inductance[index]:.4g} H')


def check_conditions(c1: float, c2: float, bounds: PlantBounds) -> tuple[float, float, float]:
    """Check (17) and (18); return (stability margin, hitting margin, min a2) [1/s].

    Raises:
        DesignError: naming the violated condition with its numbers.
    """
    if not (math.isfinite(c1) and math.isfinite(c2)):
        msg = f'c1 and c2 must be finite, got c1={c1!r}, c2={c2!r}'
        raise DesignError(msg)
    if c1 <= 0.0 or c2 < 0.0:
        msg = (f'condition (17) requires c1, c2 >= 0, and c1 > 0 for the position error to '
               f'converge on the surface (16); got c1 = {c1:g} 1/s², c2 = {c2:g} 1/s')
        raise DesignError(msg)
    limit = 2.0 * math.sqrt(c1)
    if c2 < limit * (1.0 - _EQUALITY_TOLERANCE):
        msg = (f'condition (17) c2 >= 2·sqrt(c1) violated: c2 = {c2:g} 1/s < 2·sqrt(c1) = '
               f'{limit:g} 1/s (c1 = {c1:g} 1/s²); the sliding motion would overshoot')
        raise DesignError(msg)
    corners = _Corners.of(bounds)
    a2 = corners.a2
    worst = int(np.argmin(a2))
    if not c2 < a2[worst]:
        msg = (f'condition (18) c2 < B_m/J_m + R_m/L_m violated: c2 = {c2:g} 1/s >= '
               f'{a2[worst]:g} 1/s at the corner {corners.describe(worst)}')
        raise DesignError(msg)
    return c2 - limit, float(a2[worst] - c2), float(a2[worst])


def design_smc(
    bounds: PlantBounds,
    reference: ReferenceBounds,
    c1: float,
    c2: float,
    *,
    d_margin_a: float = 0.0,
    equivalent_control: bool = True,
) -> SmcDesign:
    """Design the sliding mode gains α1, β1, α2, β2 and d from plant and reference bounds.

    Args:
        bounds: Plant parameter bounds and the nominal model.
        reference: Largest reference speed, acceleration and jerk (joint side).
        c1: Surface weight of the position error [1/s²], > 0.
        c2: Surface weight of the speed error [1/s].
        d_margin_a: Extra dither added to the bound of (13) [A], >= 0.
        equivalent_control: With the nominal u_eq in the law, d covers only
            ``|F/b - u_eq|`` (the spread of the bounds); without, d covers ``|F/b|`` as (13).

    Returns:
        The gains (motor-shaft units) and the margins of (17) and (18).

    Raises:
        DesignError: if (17) or (18) is violated (the message names the condition), or the
            margin is negative.
    """
    if not (math.isfinite(d_margin_a) and d_margin_a >= 0.0):
        msg = f'd_margin_a must be a finite number >= 0 A, got {d_margin_a!r}'
        raise DesignError(msg)
    stability, hitting, min_a2 = check_conditions(c1, c2, bounds)
    corners = _Corners.of(bounds)
    a1, a2, b = corners.a1, corners.a2, corners.b
    # Zeros of the e1 and e2 brackets of ds/dt, per corner (see the module docstring).
    psi1 = c1 * (a2 - c2) / b
    psi2 = (c1 - a1 - c2 * (c2 - a2)) / b
    nominal = _Corners.of(_point_bounds(bounds))
    # F/b = jerk·(1/b) + r2·(a1/b) + r3·(a2/b) + T/K_I : coefficients per corner and nominal.
    coefficients = (1.0 / b, a1 / b, a2 / b)
    nominal_coefficients = (float(1.0 / nominal.b[0]), float(nominal.a1[0] / nominal.b[0]),
                            float(nominal.a2[0] / nominal.b[0]))
    scale = 1.0 if equivalent_control else 0.0
    spreads = [float(np.max(np.abs(c - scale * n)))
               for c, n in zip(coefficients, nominal_coefficients, strict=True)]
    disturbance = bounds.disturbance_nm
    nominal_disturbance_a = disturbance.midpoint / bounds.nominal.torque_constant_nm_per_a
    torque_terms = np.concatenate((disturbance.lower / corners.torque_constant,
                                   disturbance.upper / corners.torque_constant))
    d0 = float(np.max(np.abs(torque_terms - scale * nominal_disturbance_a))) + d_margin_a
    gear = bounds.nominal.gear_ratio
    jerk_spread, velocity_spread, acceleration_spread = spreads
    worst_d = (d0 + velocity_spread * gear * reference.velocity_rad_s
               + acceleration_spread * gear * reference.acceleration_rad_s2
               + jerk_spread * gear * reference.jerk_rad_s3)
    return SmcDesign(
        c1=c1, c2=c2,
        alpha1_a_per_rad=float(np.max(psi1)), beta1_a_per_rad=float(np.min(psi1)),
        alpha2_a_s_per_rad=float(np.max(psi2)), beta2_a_s_per_rad=float(np.min(psi2)),
        d_a=worst_d, d0_a=d0,
        d_velocity_a_s_per_rad=velocity_spread,
        d_acceleration_a_s2_per_rad=acceleration_spread,
        d_jerk_a_s3_per_rad=jerk_spread,
        equivalent_control=equivalent_control,
        ueq_velocity_a_s_per_rad=scale * nominal_coefficients[1],
        ueq_acceleration_a_s2_per_rad=scale * nominal_coefficients[2],
        ueq_jerk_a_s3_per_rad=scale * nominal_coefficients[0],
        ueq_disturbance_a=scale * nominal_disturbance_a,
        stability_margin_per_s=stability, hitting_margin_per_s=hitting, min_a2_per_s=min_a2,
        gear_ratio=gear,
    )


def _point_bounds(bounds: PlantBounds) -> PlantBounds:
    """Bounds collapsed onto the nominal model (one corner)."""
    nominal = bounds.nominal

    def point(value: float) -> Interval:
        return Interval(value, value)

    return PlantBounds(
        nominal=nominal,
        inertia_kg_m2=point(nominal.inertia_kg_m2),
        damping_nm_s_per_rad=point(nominal.damping_nm_s_per_rad),
        torque_constant_nm_per_a=point(nominal.torque_constant_nm_per_a),
        resistance_ohm=point(nominal.resistance_ohm),
        inductance_h=point(nominal.inductance_h),
        friction_nm=bounds.friction_nm,
        gravity_nm=bounds.gravity_nm,
        load_torque_nm=bounds.load_torque_nm,
    )
