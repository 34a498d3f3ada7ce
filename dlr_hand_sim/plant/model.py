"""The tendon-driven joint model of the DLR hand, stepped for all joints at once.

State per joint (all angles in joint units, i.e. the motor shaft angle divided by ``g``):

* ``current_a`` -- motor current [A] behind the current amplifier,
* ``motor_angle_rad``, ``motor_velocity_rad_s`` -- motor side of the backlash,
* ``joint_angle_rad``, ``joint_velocity_rad_s`` -- the driven link (what the PSD measures).

Each control period ``dt_s`` is split into ``substeps``. In each substep the current loop is
advanced exactly (first order with the electrical time constant ``L/R``, back-EMF compensated,
clipped by the supply voltage) and the two mechanical bodies (reflected motor inertia
``g²·J_m`` and link inertia) by one linearly implicit (backward) Euler step of the coupled
system, with Coulomb friction applied as a bounded impulse. See docs/model.md for the equations,
why the implicit step is stable for the stiff contacts, and what was chosen where the paper is
silent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant.params import EnvironmentParams, FloatArray, PlantParams

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

BoolArray = np.ndarray[Any, np.dtype[np.bool_]]
_FAR_RAD = 1e6


@dataclass(frozen=True)
class PlantState:
    """Physical state of every joint (arrays of shape (n,)); see the module docstring."""

    time_ns: int
    step_count: int
    current_a: FloatArray
    motor_angle_rad: FloatArray
    motor_velocity_rad_s: FloatArray
    joint_angle_rad: FloatArray
    joint_velocity_rad_s: FloatArray


@dataclass(frozen=True)
class Measurement:
    """What the sensors of every joint report after a step (arrays of shape (n,)).

    Attributes:
        stamp_ns: Simulation time of the sample [ns].
        motor_angle_rad: Hall/tracking-converter motor angle, expressed as joint angle [rad].
        motor_velocity_rad_s: Tracking-converter motor speed, as joint speed [rad/s].
        joint_angle_rad: PSD joint angle [rad].
        joint_velocity_rad_s: Joint speed [rad/s].
        joint_torque_nm: Strain-gauge torque of the sensing joint [N·m]: the torque the drive
            transmits to the link; in static contact it equals the torque the finger exerts
            on the obstacle (positive when pressing towards +angle).
        motor_current_a: Actual motor current [A].
        applied_command_a: Current command after the amplifier's limit [A].
        command_fault: True where the command was not finite and was replaced by 0 A.
        dip_angle_rad: Angles of the coupled DIP joints [rad], one per finger present.
        environment_torque_nm: Ground truth torque the finger exerts on obstacles [N·m]
            (not a sensor; for tests and analysis).
    """

    stamp_ns: int
    motor_angle_rad: FloatArray
    motor_velocity_rad_s: FloatArray
    joint_angle_rad: FloatArray
    joint_velocity_rad_s: FloatArray
    joint_torque_nm: FloatArray
    motor_current_a: FloatArray
    applied_command_a: FloatArray
    command_fault: BoolArray
    dip_angle_rad: FloatArray
    environment_torque_nm: FloatArray


@dataclass(frozen=True)
class _Derived:
    """Constants of the joint-space model derived once from the parameters."""

    gear: FloatArray            # motor rad per joint rad
    motor_inertia: FloatArray   # g² J_m [kg·m²]
    motor_damping: FloatArray   # g² B_m [N·m·s/rad]
    motor_friction: FloatArray  # g T_f [N·m]
    torque_per_amp: FloatArray  # g K_I [N·m/A]
    electrical_decay_per_s: FloatArray  # R/L [1/s]
    half_gap: FloatArray        # backlash/2 [rad]
    stiff_taut: FloatArray      # series(2 K_t r0², K_s) [N·m/rad]
    stiff_slack: FloatArray     # series(K_t r0², K_s) [N·m/rad]
    slack_deflection: FloatArray  # deflection where one tendon goes slack [rad]
    motor_lower: FloatArray     # motor end stops [rad, joint units]
    motor_upper: FloatArray
    hall_step: FloatArray       # Hall resolution in joint units [rad]; 0 = ideal


def _derive(params: PlantParams) -> _Derived:
    motor, trans, link = params.motor, params.transmission, params.link
    gear = params.gear_ratio
    radius_sq = trans.pulley_radius_m ** 2
    taut = 2.0 * trans.tendon_stiffness_n_per_m * radius_sq
    slack = trans.tendon_stiffness_n_per_m * radius_sq
    sensing = trans.sensing_joint_stiffness_nm_per_rad
    stiff_taut = 1.0 / (1.0 / taut + 1.0 / sensing)
    counts = params.sensors.hall_counts_per_rev
    hall_step = np.where(counts > 0, 2.0 * math.pi / np.maximum(counts, 1.0) / gear, 0.0)
    return _Derived(
        gear=gear,
        motor_inertia=gear ** 2 * motor.rotor_inertia_kg_m2,
        motor_damping=gear ** 2 * motor.viscous_damping_nm_s_per_rad,
        motor_friction=gear * motor.coulomb_friction_nm,
        torque_per_amp=gear * motor.torque_constant_nm_per_a,
        electrical_decay_per_s=motor.resistance_ohm / motor.inductance_h,
        half_gap=0.5 * trans.backlash_rad,
        stiff_taut=stiff_taut,
        stiff_slack=1.0 / (1.0 / slack + 1.0 / sensing),
        # Slack when the tendon torque reaches 2·T0·r0 (one tendon's tension drops to 0).
        slack_deflection=2.0 * trans.pretension_n * trans.pulley_radius_m / stiff_taut,
        motor_lower=link.lower_limit_rad - motor.travel_margin_rad,
        motor_upper=link.upper_limit_rad + motor.travel_margin_rad,
        hall_step=hall_step,
    )


class HandPlant:
    """The simulated hand: ``step(state, current_command_a, dt_s) -> (state, measurement)``.

    Stateless apart from its parameters: the state is passed in and returned, so a step is a
    pure function and runs are reproducible.
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self._d = _derive(params)
        self._noisy = bool(
            np.any(params.sensors.psd_noise_std_rad > 0)
            or np.any(params.sensors.torque_noise_std_nm > 0)
            or np.any(params.sensors.hall_noise_std_rad > 0)
        )
        self._dip_index = np.asarray(params.dip_driver_index, dtype=np.intp)
        self._c = _StepConstants.build(params, self._d)
        self._sensor_flags = _SensorFlags.build(params, self._d)
        self._electrical_cache: tuple[float, _ElectricalStep] | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The actuated joints, in array order."""
        return self.params.joint_names

    def with_environment(self, **values: ArrayLike) -> HandPlant:
        """A plant with some environment fields replaced (scalars broadcast to every joint).

        Keyword names are the fields of :class:`EnvironmentParams`, e.g.
        ``plant.with_environment(upper_obstacle_rad=np.radians(15.0))``.
        """
        env = self.params.environment
        count = self.params.joint_count
        updates: dict[str, FloatArray] = {}
        for name, value in values.items():
            if not hasattr(env, name):
                msg = f'unknown environment field {name!r}'
                raise ConfigError(msg)
            array = np.broadcast_to(np.asarray(value, dtype=np.float64), (count,)).copy()
            if np.any(np.isnan(array)):
                msg = f'environment field {name!r} must not be NaN'
                raise ConfigError(msg)
            if name.endswith(('stiffness_nm_per_rad', 'damping_nm_s_per_rad')) and np.any(
                    array < 0):
                msg = f'environment field {name!r} must be >= 0'
                raise ConfigError(msg)
            array.setflags(write=False)
            updates[name] = array
        new_env: EnvironmentParams = replace(env, **updates)
        if np.any(new_env.lower_obstacle_rad >= new_env.upper_obstacle_rad):
            msg = 'lower_obstacle_rad must be below upper_obstacle_rad for every joint'
            raise ConfigError(msg)
        return HandPlant(replace(self.params, environment=new_env))

    def initial_state(self, joint_angle_rad: ArrayLike | None = None) -> PlantState:
        """A state at rest at ``joint_angle_rad`` (default 0), motor centred in the backlash."""
        count = self.params.joint_count
        angle = (np.zeros(count) if joint_angle_rad is None
                 else np.broadcast_to(np.asarray(joint_angle_rad, dtype=np.float64),
                                      (count,)).copy())
        angle = np.clip(angle, self.params.link.lower_limit_rad, self.params.link.upper_limit_rad)
        return PlantState(
            time_ns=0,
            step_count=0,
            current_a=np.zeros(count),
            motor_angle_rad=angle.copy(),
            motor_velocity_rad_s=np.zeros(count),
            joint_angle_rad=angle,
            joint_velocity_rad_s=np.zeros(count),
        )

    def step(
        self, state: PlantState, current_command_a: ArrayLike, dt_s: float
    ) -> tuple[PlantState, Measurement]:
        """Advance every joint by ``dt_s`` seconds with the current command held (ZOH).

        Args:
            state: State at the start of the period.
            current_command_a: Motor current command per joint [A]; clipped to the current
                limit; non-finite entries are treated as 0 A and flagged.
            dt_s: Length of the period [s], split into ``params.substeps`` substeps.

        Returns:
            The state at the end of the period and the sensor measurement taken then.
        """
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            msg = f'dt_s must be a positive finite number of seconds, got {dt_s!r}'
            raise ValueError(msg)
        command = np.asarray(current_command_a, dtype=np.float64)
        if command.shape != (self.params.joint_count,):
            msg = (f'current_command_a must have shape ({self.params.joint_count},), '
                   f'got {command.shape}')
            raise ValueError(msg)
        fault = ~np.isfinite(command)
        if fault.any():
            command = np.where(fault, 0.0, command)
        limit = self.params.motor.current_limit_a
        command = np.minimum(np.maximum(command, -limit), limit)
        h = dt_s / self.params.substeps
        electrical = self._electrical_step(h)
        current = state.current_a
        position = np.stack((state.motor_angle_rad, state.joint_angle_rad))
        velocity = np.stack((state.motor_velocity_rad_s, state.joint_velocity_rad_s))
        mode = self._mode(position)
        for _ in range(self.params.substeps):
            current = electrical.advance(current, command, velocity[0])
            position, velocity, mode = self._mechanics(h, current, position, velocity, mode)
        new_state = PlantState(
            time_ns=state.time_ns + round(dt_s * 1e9),
            step_count=state.step_count + 1,
            current_a=current,
            motor_angle_rad=position[0],
            motor_velocity_rad_s=velocity[0],
            joint_angle_rad=position[1],
            joint_velocity_rad_s=velocity[1],
        )
        return new_state, self.measure(new_state, command, fault)

    def _electrical_step(self, h: float) -> _ElectricalStep:
        cached = self._electrical_cache
        if cached is None or cached[0] != h:
            cached = (h, _ElectricalStep(self.params, self._d, h))
            self._electrical_cache = cached
        return cached[1]

    def _mechanics(
        self,
        h: float,
        current: FloatArray,
        position: FloatArray,
        velocity: FloatArray,
        mode: _Mode,
    ) -> tuple[FloatArray, FloatArray, _Mode]:
        """One backward Euler substep of the motor/link pair (see docs/model.md).

        ``position`` and ``velocity`` are stacked (2, n): row 0 the motor, row 1 the link.
        Every spring is piecewise linear, so the step is solved linearised in the mode (which
        springs act, on which side) of the start; if the mode at the end differs -- a contact
        made or released, the backlash closed -- it is solved again in the end's mode, which
        then satisfies the backward Euler equations exactly and keeps the step dissipative.
        ``mode`` is the mode of ``position``; the mode of the result is returned with it.
        """
        new_position, new_velocity = self._solve(h, current, position, velocity, mode)
        end_mode = self._mode(new_position)
        if not mode.same_as(end_mode):
            new_position, new_velocity = self._solve(h, current, position, velocity, end_mode)
            end_mode = self._mode(new_position)
        return new_position, new_velocity, end_mode

    def _mode(self, position: FloatArray) -> _Mode:
        d, c = self._d, self._c
        motor_minus_joint = position[0] - position[1]
        magnitude = np.abs(motor_minus_joint) - d.half_gap
        sign = np.copysign(magnitude > 0.0, motor_minus_joint)
        touching = c.stop_sign * (c.stop_position - position[:, None, :]) > 0.0
        return _Mode(sign, magnitude > d.slack_deflection, touching, bool(touching.any()))

    def _solve(
        self,
        h: float,
        current: FloatArray,
        position: FloatArray,
        velocity: FloatArray,
        mode: _Mode,
    ) -> tuple[FloatArray, FloatArray]:
        d, c = self._d, self._c
        # Tendon torque as the linear law of its mode: k·δ + τ0 (0 inside the backlash gap).
        engaged = np.abs(mode.tendon_sign)
        slack = mode.tendon_slack * engaged
        k_t = engaged * d.stiff_taut + slack * (d.stiff_slack - d.stiff_taut)
        offset_nm = mode.tendon_sign * (slack * d.slack_deflection * (d.stiff_taut - d.stiff_slack)
                                        - k_t * d.half_gap)
        c_t = engaged * c.tendon_damping
        transmitted_nm = k_t * (position[0] - position[1]) + offset_nm + c_t * (
            velocity[0] - velocity[1])
        # Unilateral stops of both bodies at once, shape (2 bodies, 4 surfaces, n joints).
        if mode.any_touching:
            touching = mode.touching
            k_stop = np.add.reduce(c.stop_stiffness * touching, axis=1)
            c_stop = np.add.reduce(c.stop_damping * touching, axis=1) + c.body_damping
            signed_depth = c.stop_position - position[:, None, :]
            force = np.add.reduce(c.stop_stiffness * signed_depth * touching, axis=1)
            force -= c_stop * velocity
        else:  # free motion, the common case: skip the reductions
            k_stop = c.zero_stiffness
            c_stop = c.body_damping
            force = -c_stop * velocity
        force[0] += c.torque_per_amp * current - transmitted_nm
        force[1] += transmitted_nm
        if c.has_gravity:
            force[1] -= c.gravity_torque * np.cos(position[1] + c.gravity_phase)
        # (M - hC - h²K) Δv = h F + h² K v: a symmetric positive definite 2x2 system per joint.
        coupling = h * c_t + h * h * k_t
        diagonal = c.inertia + h * c_stop + h * h * k_stop + coupling
        rhs = h * force + h * h * (k_t * velocity[::-1] - (k_t + k_stop) * velocity)
        det = diagonal[0] * diagonal[1] - coupling * coupling
        new_velocity = velocity + (rhs * diagonal[::-1] + coupling * rhs[::-1]) / det
        # Coulomb friction as an impulse bounded by h·T_f: it stops a body (stiction) when it
        # can and never reverses its velocity, so it only ever removes energy.
        slowed = np.maximum(np.abs(new_velocity) - h * c.friction / diagonal, 0.0)
        new_velocity = np.copysign(slowed, new_velocity)
        return position + h * new_velocity, new_velocity

    def _transmission(
        self, motor_minus_joint_rad: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Backlash + two pretensioned tendons + sensing joint: torque, stiffness, damping."""
        d = self._d
        magnitude = np.abs(motor_minus_joint_rad) - d.half_gap
        engaged = magnitude > 0.0
        deflection = np.maximum(magnitude, 0.0)
        beyond = np.maximum(deflection - d.slack_deflection, 0.0)
        torque = np.copysign(
            d.stiff_taut * np.minimum(deflection, d.slack_deflection) + d.stiff_slack * beyond,
            motor_minus_joint_rad)
        stiffness = (d.stiff_taut + (d.stiff_slack - d.stiff_taut) * (beyond > 0.0)) * engaged
        damping = self.params.transmission.tendon_damping_nm_s_per_rad * engaged
        return torque, stiffness, damping

    def measure(
        self,
        state: PlantState,
        applied_command_a: FloatArray | None = None,
        command_fault: BoolArray | None = None,
    ) -> Measurement:
        """Sensor readings of ``state`` (Hall quantisation, noise and offsets as configured)."""
        d, sensors, env = self._d, self.params.sensors, self.params.environment
        count = self.params.joint_count
        tendon_nm, _, c_t = self._transmission(state.motor_angle_rad - state.joint_angle_rad)
        transmitted_nm = tendon_nm + c_t * (state.motor_velocity_rad_s
                                            - state.joint_velocity_rad_s)
        flags = self._sensor_flags
        motor_angle = state.motor_angle_rad
        if flags.quantised:
            quantum = d.hall_step
            motor_angle = np.where(quantum > 0, np.round(motor_angle / flags.safe_quantum)
                                   * quantum, motor_angle)
        joint_angle = state.joint_angle_rad
        torque = transmitted_nm
        if flags.offsets:
            joint_angle = joint_angle + sensors.psd_offset_rad
            torque = torque + sensors.torque_offset_nm
        if self._noisy:
            rng = np.random.default_rng((self.params.noise_seed, state.step_count))
            motor_angle = motor_angle + sensors.hall_noise_std_rad * rng.standard_normal(count)
            joint_angle = joint_angle + sensors.psd_noise_std_rad * rng.standard_normal(count)
            torque = torque + sensors.torque_noise_std_nm * rng.standard_normal(count)
        if flags.obstacles:
            env_nm, _, c_e = _unilateral(
                state.joint_angle_rad, env.lower_obstacle_rad, env.upper_obstacle_rad,
                env.stiffness_nm_per_rad, env.damping_nm_s_per_rad)
            # Newton's third law: what the obstacle does to the link, the finger does back.
            env_on_obstacle = c_e * state.joint_velocity_rad_s - env_nm
        else:
            env_on_obstacle = np.zeros(count)
        return Measurement(
            stamp_ns=state.time_ns,
            motor_angle_rad=motor_angle,
            motor_velocity_rad_s=state.motor_velocity_rad_s.copy(),
            joint_angle_rad=joint_angle,
            joint_velocity_rad_s=state.joint_velocity_rad_s.copy(),
            joint_torque_nm=torque,
            motor_current_a=state.current_a.copy(),
            applied_command_a=(np.zeros(count) if applied_command_a is None
                               else applied_command_a),
            command_fault=(np.zeros(count, dtype=bool) if command_fault is None
                           else command_fault),
            dip_angle_rad=(self.params.link.dip_coupling_ratio[self._dip_index]
                           * state.joint_angle_rad[self._dip_index]),
            environment_torque_nm=env_on_obstacle,
        )

    def energy_j(self, state: PlantState) -> FloatArray:
        """Stored plus kinetic energy of every joint [J] (springs, stops, contacts, masses).

        The magnetic energy ``L·i²/2`` is at the motor shaft and included too.
        """
        d, link, env, motor = self._d, self.params.link, self.params.environment, self.params.motor
        kinetic = 0.5 * (d.motor_inertia * state.motor_velocity_rad_s ** 2
                         + link.inertia_kg_m2 * state.joint_velocity_rad_s ** 2)
        magnetic = 0.5 * motor.inductance_h * state.current_a ** 2
        deflection = np.maximum(np.abs(state.motor_angle_rad - state.joint_angle_rad)
                                - d.half_gap, 0.0)
        taut = np.minimum(deflection, d.slack_deflection)
        beyond = np.maximum(deflection - d.slack_deflection, 0.0)
        tendon = (0.5 * d.stiff_taut * taut ** 2 + d.stiff_taut * d.slack_deflection * beyond
                  + 0.5 * d.stiff_slack * beyond ** 2)
        q_m, q_j = state.motor_angle_rad, state.joint_angle_rad
        stops = 0.5 * motor.stop_stiffness_nm_per_rad * (
            np.maximum(d.motor_lower - q_m, 0.0) ** 2 + np.maximum(q_m - d.motor_upper, 0.0) ** 2)
        limits = 0.5 * link.limit_stiffness_nm_per_rad * (
            np.maximum(link.lower_limit_rad - q_j, 0.0) ** 2
            + np.maximum(q_j - link.upper_limit_rad, 0.0) ** 2)
        contact = 0.5 * env.stiffness_nm_per_rad * (
            np.maximum(env.lower_obstacle_rad - q_j, 0.0) ** 2
            + np.maximum(q_j - env.upper_obstacle_rad, 0.0) ** 2)
        total: FloatArray = kinetic + magnetic + tendon + stops + limits + contact
        return total


class _SensorFlags(NamedTuple):
    """Which optional sensor effects are configured, so ``measure`` skips the others."""

    quantised: bool
    safe_quantum: FloatArray
    offsets: bool
    obstacles: bool

    @staticmethod
    def build(params: PlantParams, d: _Derived) -> _SensorFlags:
        sensors, env = params.sensors, params.environment
        return _SensorFlags(
            quantised=bool(np.any(d.hall_step > 0)),
            safe_quantum=np.where(d.hall_step > 0, d.hall_step, 1.0),
            offsets=bool(np.any(sensors.psd_offset_rad != 0)
                         or np.any(sensors.torque_offset_nm != 0)),
            obstacles=bool(np.any(np.isfinite(env.lower_obstacle_rad))
                           or np.any(np.isfinite(env.upper_obstacle_rad))),
        )


class _Mode(NamedTuple):
    """Which piece of every piecewise-linear spring acts (see ``HandPlant._mechanics``)."""

    tendon_sign: FloatArray   # (n,) +1/-1 engaged on that side, 0 inside the backlash gap
    tendon_slack: BoolArray   # (n,) one tendon slack (torque beyond 2·T0·r0)
    touching: BoolArray       # (2, 4, n) stops, limits and obstacles in contact
    any_touching: bool

    def same_as(self, other: _Mode) -> bool:
        if not (np.array_equal(self.tendon_sign, other.tendon_sign)
                and np.array_equal(self.tendon_slack, other.tendon_slack)):
            return False
        if not (self.any_touching or other.any_touching):
            return True
        return bool(np.array_equal(self.touching, other.touching))


@dataclass(frozen=True)
class _StepConstants:
    """Arrays laid out for the stacked (motor, link) substep; built once per plant."""

    inertia: FloatArray          # (2, n) reflected motor inertia, link inertia
    body_damping: FloatArray     # (2, n) g² B_m, link bearing damping
    friction: FloatArray         # (2, n) Coulomb friction of motor (reflected) and link [N·m]
    torque_per_amp: FloatArray   # (n,)
    stop_position: FloatArray    # (2, 4, n) surfaces: motor stops, then limits and obstacles
    stop_sign: FloatArray        # (2, 4, n) +1 for a lower surface, -1 for an upper one
    stop_stiffness: FloatArray   # (2, 4, n)
    stop_damping: FloatArray
    zero_stiffness: FloatArray   # (2, n) zeros
    tendon_damping: FloatArray   # (n,) B_t
    has_gravity: bool
    gravity_torque: FloatArray
    gravity_phase: FloatArray

    @staticmethod
    def build(params: PlantParams, d: _Derived) -> _StepConstants:
        motor, link, env = params.motor, params.link, params.environment
        count = params.joint_count
        zeros, inf = np.zeros(count), np.full(count, np.inf)
        # Motor rows: end stops plus two inert surfaces so both bodies have 4 rows.
        position = np.array([
            [d.motor_lower, d.motor_upper, -inf, inf],
            [link.lower_limit_rad, link.upper_limit_rad,
             env.lower_obstacle_rad, env.upper_obstacle_rad],
        ])
        # "No surface" is ±inf in the parameters; a far finite value keeps k·(P − q)·0 at 0.
        position = np.clip(position, -_FAR_RAD, _FAR_RAD)
        sign = np.broadcast_to(np.array([1.0, -1.0, 1.0, -1.0])[None, :, None],
                               position.shape).copy()
        stiffness = np.array([
            [motor.stop_stiffness_nm_per_rad, motor.stop_stiffness_nm_per_rad, zeros, zeros],
            [link.limit_stiffness_nm_per_rad, link.limit_stiffness_nm_per_rad,
             env.stiffness_nm_per_rad, env.stiffness_nm_per_rad],
        ])
        damping = np.array([
            [motor.stop_damping_nm_s_per_rad, motor.stop_damping_nm_s_per_rad, zeros, zeros],
            [link.limit_damping_nm_s_per_rad, link.limit_damping_nm_s_per_rad,
             env.damping_nm_s_per_rad, env.damping_nm_s_per_rad],
        ])
        return _StepConstants(
            inertia=np.stack((d.motor_inertia, link.inertia_kg_m2)),
            body_damping=np.stack((d.motor_damping, link.viscous_damping_nm_s_per_rad)),
            friction=np.stack((d.motor_friction, link.coulomb_friction_nm)),
            torque_per_amp=d.torque_per_amp,
            stop_position=position,
            stop_sign=sign,
            stop_stiffness=stiffness,
            stop_damping=damping,
            zero_stiffness=np.zeros((2, count)),
            tendon_damping=params.transmission.tendon_damping_nm_s_per_rad,
            has_gravity=bool(np.any(link.gravity_torque_nm != 0.0)),
            gravity_torque=link.gravity_torque_nm,
            gravity_phase=link.gravity_phase_rad,
        )


class _ElectricalStep:
    """Exact discretisation of the current loop over one substep of length ``h``.

    The amplifier applies ``v = R·i_cmd + K_b·ω`` (back-EMF feed-forward) clipped to the
    supply; with ``L di/dt = v - R i - K_b ω`` and ω held over the substep the current
    relaxes exponentially with time constant ``L/R`` towards ``(v - K_b ω)/R``.
    """

    def __init__(self, params: PlantParams, derived: _Derived, h: float) -> None:
        motor = params.motor
        self._decay = np.exp(-derived.electrical_decay_per_s * h)
        self._resistance = motor.resistance_ohm
        self._back_emf = motor.back_emf_v_s_per_rad
        self._supply = motor.supply_voltage_v
        self._gear = derived.gear

    def advance(self, current: FloatArray, command: FloatArray,
                motor_velocity_rad_s: FloatArray) -> FloatArray:
        emf_v = self._back_emf * self._gear * motor_velocity_rad_s
        voltage = np.minimum(np.maximum(self._resistance * command + emf_v, -self._supply),
                             self._supply)
        target = (voltage - emf_v) / self._resistance
        result: FloatArray = target + (current - target) * self._decay
        return result


def _unilateral(
    angle: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    stiffness: FloatArray,
    damping: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Spring torque on the link from stops at ``lower``/``upper``, its stiffness and damping.

    The damping is returned as a coefficient and applied by the caller on the link velocity.
    """
    below = np.maximum(lower - angle, 0.0)
    above = np.maximum(angle - upper, 0.0)
    touching = (below > 0.0) | (above > 0.0)
    torque = stiffness * (below - above)
    return torque, np.where(touching, stiffness, 0.0), np.where(touching, damping, 0.0)
