"""Perturbed plants: which parameters vary, and how samples are drawn.

Every varied parameter is multiplied by a factor ``f = lo + (hi − lo)·u``, ``u ∈ [0, 1)``; by
default ``[lo, hi] = [1 − spread, 1 + spread]``, so it lies within ±spread of its default (the
hand_sim defaults of :data:`dlr_hand_sim.plant.PARAM_SPECS`, and the experiments' obstacle
stiffness). :func:`design_bounds_ranges` gives the ranges of the controller's design bounds
instead, for the parameters the sliding mode design knows. The same factor applies to every
joint of the hand (one sampled hand). ``u`` comes from

* ``uniform``: sample ``i`` draws its own ``u`` from ``SeedSequence(seed, spawn_key=(0, i))``,
  so a sample does not depend on how many samples the sweep has, nor on who runs it;
* ``lhs`` (Latin hypercube): each parameter's range is cut into N equal strata; the strata are
  assigned to the samples by one random permutation per parameter, drawn from
  ``SeedSequence(seed, spawn_key=(1,))``, and sample ``i`` places itself inside its strata with
  its own stream ``SeedSequence(seed, spawn_key=(0, i))``. The design depends on N (that is
  the point of a Latin hypercube), never on the order in which samples run.

Samples are planned up front in the process that starts the sweep; workers only get a
sample's factors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.experiments.scenarios import OBSTACLE_STIFFNESS_NM_PER_RAD
from dlr_hand_control.sweep.errors import SweepError
from dlr_hand_sim.plant import PARAM_SPECS, PlantParams, build_plant_params

if TYPE_CHECKING:
    from collections.abc import Mapping

    from dlr_hand_control.control import PlantBounds

#: Largest spread: a factor must stay positive.
MAX_SPREAD = 0.95


class SamplingMethod(StrEnum):
    """How the factors of the samples are drawn."""

    UNIFORM = 'uniform'
    LHS = 'lhs'


class SweepParameter(StrEnum):
    """The plant parameters a sweep perturbs (paper symbols)."""

    J_M = 'J_m'
    B_M = 'B_m'
    K_I = 'K_I'
    R_M = 'R_m'
    L_M = 'L_m'
    MOTOR_FRICTION = 'T_f_motor'
    LINK_FRICTION = 'T_f_link'
    BACKLASH = 'backlash'
    TENDON_STIFFNESS = 'K_t'
    OBSTACLE_STIFFNESS = 'K_e'


@dataclass(frozen=True)
class ParameterInfo:
    """Where a sweep parameter lives and what it is.

    Attributes:
        parameter: The parameter.
        plant_key: Its dotted hand_sim key ('' for the obstacle stiffness of the experiments).
        nominal: Default value [unit].
        unit: Unit of the value.
        description: One line for reports.
    """

    parameter: SweepParameter
    plant_key: str
    nominal: float
    unit: str
    description: str


def _info(parameter: SweepParameter, key: str, description: str) -> ParameterInfo:
    spec = next(spec for spec in PARAM_SPECS if spec.key == key)
    return ParameterInfo(parameter, key, float(spec.default), spec.unit, description)


#: The swept parameters, in report order.
PARAMETERS: tuple[ParameterInfo, ...] = (
    _info(SweepParameter.J_M, 'motor.rotor_inertia_kg_m2', 'rotor inertia'),
    _info(SweepParameter.B_M, 'motor.viscous_damping_nm_s_per_rad', 'motor viscous damping'),
    _info(SweepParameter.K_I, 'motor.torque_constant_nm_per_a', 'torque constant'),
    _info(SweepParameter.R_M, 'motor.resistance_ohm', 'winding resistance'),
    _info(SweepParameter.L_M, 'motor.inductance_h', 'winding inductance'),
    _info(SweepParameter.MOTOR_FRICTION, 'motor.coulomb_friction_nm',
          'Coulomb friction at the motor shaft'),
    _info(SweepParameter.LINK_FRICTION, 'link.coulomb_friction_nm',
          'Coulomb friction of the joint bearing'),
    _info(SweepParameter.BACKLASH, 'transmission.backlash_rad', 'motor-joint backlash'),
    _info(SweepParameter.TENDON_STIFFNESS, 'transmission.tendon_stiffness_n_per_m',
          'tendon stiffness'),
    ParameterInfo(SweepParameter.OBSTACLE_STIFFNESS, '', OBSTACLE_STIFFNESS_NM_PER_RAD,
                  'N·m/rad', 'obstacle stiffness (fig7c, fig7d)'),
)
PARAMETER_INFO: dict[SweepParameter, ParameterInfo] = {info.parameter: info
                                                        for info in PARAMETERS}


@dataclass(frozen=True)
class PlantSample:
    """One perturbed plant: its index in the sweep and a factor per parameter.

    Attributes:
        index: Sample number, 0 ... N-1.
        factors: ``(parameter name, factor)`` pairs in :data:`PARAMETERS` order; the value
            is ``nominal · factor``.
    """

    index: int
    factors: tuple[tuple[str, float], ...]

    def factor(self, parameter: SweepParameter) -> float:
        """The factor of ``parameter`` (1.0 if the sample does not vary it)."""
        return dict(self.factors).get(parameter.value, 1.0)

    def values(self) -> dict[str, float]:
        """Parameter name → perturbed value (unit of :class:`ParameterInfo`)."""
        return {info.parameter.value: info.nominal * self.factor(info.parameter)
                for info in PARAMETERS}

    def plant_overrides(self) -> dict[str, float]:
        """The hand_sim keys this sample changes, with their values."""
        return {info.plant_key: info.nominal * self.factor(info.parameter)
                for info in PARAMETERS if info.plant_key}

    def plant_params(self) -> PlantParams:
        """Validated plant parameters of this sample (all 12 joints)."""
        return build_plant_params(self.plant_overrides())

    @property
    def obstacle_stiffness_nm_per_rad(self) -> float:
        """K_e of the experiment's obstacles [N·m/rad]."""
        return OBSTACLE_STIFFNESS_NM_PER_RAD * self.factor(SweepParameter.OBSTACLE_STIFFNESS)


def check_spread(spread: float) -> float:
    """``spread`` as a float in [0, :data:`MAX_SPREAD`]; raise SweepError otherwise."""
    if isinstance(spread, bool) or not isinstance(spread, int | float) or not (
            math.isfinite(spread) and 0.0 <= spread <= MAX_SPREAD):
        msg = f'spread must be a number in [0, {MAX_SPREAD}] (±fraction of the default), ' \
              f'got {spread!r}'
        raise SweepError(msg)
    return float(spread)


def _sample_stream(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, index)))


def unit_samples(count: int, seed: int, method: SamplingMethod
                 ) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``u`` of every sample, shape (count, len(PARAMETERS)), each in [0, 1)."""
    dimensions = len(PARAMETERS)
    own: np.ndarray[Any, np.dtype[np.float64]] = np.array(
        [_sample_stream(seed, i).random(dimensions) for i in range(count)]).reshape(
            count, dimensions)
    if SamplingMethod(method) is SamplingMethod.UNIFORM:
        return own
    design = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    strata = np.array([design.permutation(count) for _ in range(dimensions)]).T
    result: np.ndarray[Any, np.dtype[np.float64]] = (strata + own) / count
    return result


def draw_samples(count: int, *, spread: float, seed: int, method: SamplingMethod,
                 parameters: Mapping[SweepParameter, bool] | None = None,
                 ranges: Mapping[SweepParameter, tuple[float, float]] | None = None,
                 ) -> tuple[PlantSample, ...]:
    """Plan ``count`` perturbed plants within ±spread of the defaults.

    Args:
        count: Number of samples N (>= 1).
        spread: Relative half-width of every parameter's range, 0 ... 0.95.
        seed: Seed of the sweep (>= 0).
        method: ``uniform`` or ``lhs``.
        parameters: Which parameters vary (default all); the others keep factor 1.
        ranges: Factor ranges ``(lo, hi)`` replacing ±spread for some parameters.

    Raises:
        SweepError: on a bad count, spread or seed.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        msg = f'the number of samples must be an integer >= 1, got {count!r}'
        raise SweepError(msg)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        msg = f'the seed must be an integer >= 0, got {seed!r}'
        raise SweepError(msg)
    spread = check_spread(spread)
    chosen = parameters or {}
    bounds = {info.parameter: (ranges or {}).get(info.parameter, (1.0 - spread, 1.0 + spread))
              if chosen.get(info.parameter, True) else (1.0, 1.0) for info in PARAMETERS}
    for parameter, (low, high) in bounds.items():
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
            msg = f'factor range of {parameter.value} must be 0 <= lo <= hi, got [{low}, {high}]'
            raise SweepError(msg)
    units = unit_samples(count, seed, SamplingMethod(method))
    samples = []
    for index in range(count):
        factors = []
        for column, info in enumerate(PARAMETERS):
            low, high = bounds[info.parameter]
            factors.append((info.parameter.value,
                            low + (high - low) * float(units[index, column])))
        samples.append(PlantSample(index, tuple(factors)))
    return tuple(samples)


#: Ratios of parameters that act together, for the analysis: ``B_m/K_I`` is the motor's
#: current per speed (what the nominal feed-forward ``u_eq`` and the dither ``d`` must
#: supply at speed), ``J_m/K_I`` its current per acceleration. Name → (numerator, denominator).
DERIVED: dict[str, tuple[SweepParameter, SweepParameter]] = {
    'B_m/K_I': (SweepParameter.B_M, SweepParameter.K_I),
    'J_m/K_I': (SweepParameter.J_M, SweepParameter.K_I),
}


def analysis_factors(factors: tuple[tuple[str, float], ...]) -> dict[str, float]:
    """The factors of a sample plus the :data:`DERIVED` ratios (relative to nominal)."""
    values = {info.parameter.value: 1.0 for info in PARAMETERS}
    values.update(dict(factors))
    for name, (numerator, denominator) in DERIVED.items():
        values[name] = values[numerator.value] / values[denominator.value]
    return values


#: Sweep parameters the sliding mode design has bounds for (``bounds.*`` of the params file).
DESIGN_BOUND_KEYS: dict[SweepParameter, str] = {
    SweepParameter.J_M: 'inertia_kg_m2',
    SweepParameter.B_M: 'damping_nm_s_per_rad',
    SweepParameter.K_I: 'torque_constant_nm_per_a',
    SweepParameter.R_M: 'resistance_ohm',
    SweepParameter.L_M: 'inductance_h',
}


def design_bounds_ranges(bounds: PlantBounds) -> dict[SweepParameter, tuple[float, float]]:
    """Factor ranges of the parameters the design knows, from its bounds.

    J_m, B_m, K_I, R_m and L_m span their intervals; the motor's Coulomb friction (a magnitude
    in the plant) spans ``[0, max |T_f|]`` of the signed friction bound.
    """
    ranges = {}
    for parameter, name in DESIGN_BOUND_KEYS.items():
        interval = getattr(bounds, name)
        nominal = PARAMETER_INFO[parameter].nominal
        ranges[parameter] = (interval.lower / nominal, interval.upper / nominal)
    friction = bounds.friction_nm
    largest = max(abs(friction.lower), abs(friction.upper))
    ranges[SweepParameter.MOTOR_FRICTION] = (
        0.0, largest / PARAMETER_INFO[SweepParameter.MOTOR_FRICTION].nominal)
    return ranges
