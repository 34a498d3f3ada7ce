"""The parallel torque/position controller (Fig. 5): one pure step per control period.

Per cycle and for all joints at once (numpy arrays of shape (n,), no per-joint loop):

1. check the inputs; joints with non-finite (or misshapen) measurements or references get
   0 A and a fault flag, and are re-initialised from the measurement when the inputs recover;
2. estimate the motor and joint accelerations (filtered differences of the speeds);
3. the parallel observer chooses FREE or CONTACT per joint (:mod:`.observer`);
4. on a switch, the new law's state is initialised bumplessly: entering free motion, the
   dynamic reference is aligned so that the motor reference equals the measured motor angle;
   entering contact, the PI integrator starts from zero;
5. the dynamic variable reference follows the motor-joint offset (:mod:`.dynref`);
6. both laws are evaluated (:mod:`.smc`, :mod:`.impedance`), the active one selected;
7. after a switch the command is low-passed (first order, from the previous command) for a
   few time constants, so the current stays continuous; then saturated;
8. the impedance integrator is advanced with back-calculation anti-windup.

The step never raises for bad numbers: it returns a safe command and says why in the status.
"""

from __future__ import annotations

import math
from enum import IntFlag
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from dlr_hand_control.control.arrays import (
    BoolArray,
    FloatArray,
    IntArray,
    clip,
    low_pass_coefficient,
)
from dlr_hand_control.control.dynref import aligned_correction, update_correction
from dlr_hand_control.control.impedance import (
    ImpedanceInput,
    impedance_current,
    update_integrator,
)
from dlr_hand_control.control.observer import (
    ControlMode,
    ObserverState,
    initial_observer_state,
    observe,
)
from dlr_hand_control.control.reference import JointReference
from dlr_hand_control.control.smc import MotorReference, estimate_acceleration, smc_current
from dlr_hand_control.errors import ConfigError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from dlr_hand_control.control.settings import ControllerConfig


class FaultFlag(IntFlag):
    """Why a joint got the safe (zero) command this cycle; bits of ``ControllerStatus.fault``."""

    NONE = 0
    MEASUREMENT = 1   #: a measurement of the joint was not finite (or the array misshapen)
    REFERENCE = 2     #: the joint's reference was not finite (or the array misshapen)
    PERIOD = 4        #: dt_s was not a positive finite number (all joints)
    NUMERIC = 8       #: the laws overflowed (finite but absurd inputs, e.g. 1e300 rad)


class MeasurementLike(Protocol):
    """What the controller reads per cycle; the plant's ``Measurement`` satisfies it."""

    @property
    def motor_angle_rad(self) -> ArrayLike:
        """Hall motor angle as joint angle q_m [rad]."""

    @property
    def motor_velocity_rad_s(self) -> ArrayLike:
        """Tracking-converter motor speed as joint speed [rad/s]."""

    @property
    def joint_angle_rad(self) -> ArrayLike:
        """PSD joint angle θ [rad]."""

    @property
    def joint_velocity_rad_s(self) -> ArrayLike:
        """Joint speed [rad/s]."""

    @property
    def joint_torque_nm(self) -> ArrayLike:
        """Joint torque sensor [N·m], + when the finger presses towards +θ."""


class ControllerInput(NamedTuple):
    """Sensor values of every joint for one cycle (arrays of shape (n,))."""

    motor_angle_rad: FloatArray
    motor_velocity_rad_s: FloatArray
    joint_angle_rad: FloatArray
    joint_velocity_rad_s: FloatArray
    joint_torque_nm: FloatArray


class ControllerState(NamedTuple):
    """Memory of the controller between cycles (arrays of shape (n,)).

    Attributes:
        observer: Mode, time in mode, contact angle and sign per joint.
        correction_rad: Dynamic reference correction c [rad].
        integrator_a: PI integrator of the impedance law [A].
        motor_velocity_rad_s: Last measured motor speed (for the difference) [rad/s].
        motor_acceleration_rad_s2: Motor acceleration estimate (SMC) [rad/s²].
        joint_velocity_rad_s: Last measured joint speed [rad/s].
        filtered_joint_velocity_rad_s: Low-passed joint speed of the impedance law [rad/s].
        joint_acceleration_rad_s2: Joint acceleration estimate (impedance, J_d) [rad/s²].
        observer_acceleration_rad_s2: Joint acceleration estimate (observer) [rad/s²].
        command_a: Last current command sent [A].
        blend_remaining_s: Time the post-switch low pass stays active [s].
        saturated: Whether the last command was clipped.
        needs_init: Joints to re-initialise from the next valid measurement.
    """

    observer: ObserverState
    correction_rad: FloatArray
    integrator_a: FloatArray
    motor_velocity_rad_s: FloatArray
    motor_acceleration_rad_s2: FloatArray
    joint_velocity_rad_s: FloatArray
    filtered_joint_velocity_rad_s: FloatArray
    joint_acceleration_rad_s2: FloatArray
    observer_acceleration_rad_s2: FloatArray
    command_a: FloatArray
    blend_remaining_s: FloatArray
    saturated: BoolArray
    needs_init: BoolArray


class ControllerStatus(NamedTuple):
    """What happened this cycle, per joint (for /hand/controller/state and analysis).

    Attributes:
        mode: ControlMode values (0 FREE, 1 CONTACT).
        target_rad: θ_d [rad].
        target_velocity_rad_s: dθ_d/dt [rad/s].
        desired_torque_nm: τ_d of (21) [N·m] (computed in both modes).
        surface: Sliding surface s [motor rad/s²] (computed in both modes).
        current_command_a: u, the command sent [A].
        law_current_a: Output of the active law before blending and saturation [A].
        motor_reference_rad: θ_d + c, the SMC's motor reference (joint units) [rad].
        correction_rad: c of the dynamic reference [rad].
        contact_torque_nm: τ̂ the observer used [N·m].
        saturated: The command was clipped at the current limit.
        switched: The mode changed this cycle.
        fault: FaultFlag bits (0 = healthy).
    """

    mode: IntArray
    target_rad: FloatArray
    target_velocity_rad_s: FloatArray
    desired_torque_nm: FloatArray
    surface: FloatArray
    current_command_a: FloatArray
    law_current_a: FloatArray
    motor_reference_rad: FloatArray
    correction_rad: FloatArray
    contact_torque_nm: FloatArray
    saturated: BoolArray
    switched: BoolArray
    fault: IntArray


def _as_joint_array(value: object, count: int) -> tuple[FloatArray, BoolArray]:
    """``value`` as a float (n,) array with non-finite entries zeroed, and the finite mask."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return np.zeros(count), np.zeros(count, dtype=bool)
    if array.shape != (count,):
        return np.zeros(count), np.zeros(count, dtype=bool)
    finite = np.isfinite(array)
    if not finite.all():
        array = np.where(finite, array, 0.0)
    return array, finite


def _read_fields(source: object, names: tuple[str, ...], count: int
                 ) -> tuple[list[FloatArray], BoolArray]:
    """The ``names`` attributes of ``source`` as (n,) arrays (non-finite entries zeroed) and
    the per-joint mask of all-finite; one stacked check in the common, well-formed case."""
    try:
        block = np.array([getattr(source, name, None) for name in names], dtype=np.float64)
    except (TypeError, ValueError):
        block = None
    if block is None or block.shape != (len(names), count):
        pairs = [_as_joint_array(getattr(source, name, None), count) for name in names]
        every: BoolArray = np.logical_and.reduce([ok for _, ok in pairs])
        return [array for array, _ in pairs], every
    finite = np.isfinite(block)
    ok: BoolArray = np.all(finite, axis=0)
    if not ok.all():
        block = np.where(finite, block, 0.0)
    return list(block), ok


def _read_measurement(measurement: MeasurementLike, count: int
                      ) -> tuple[ControllerInput, BoolArray]:
    values, ok = _read_fields(measurement, ControllerInput._fields, count)
    return ControllerInput(*values), ok


def _read_reference(reference: JointReference, count: int) -> tuple[JointReference, BoolArray]:
    values, ok = _read_fields(reference, JointReference._fields, count)
    return JointReference(*values), ok


def _select(mask: BoolArray, chosen: ControllerState, other: ControllerState
            ) -> ControllerState:
    """Field by field ``chosen`` where ``mask``, else ``other`` (dtypes of ``other`` kept)."""
    def pick(first: Any, second: Any) -> Any:
        return np.where(mask, first, second).astype(np.asarray(second).dtype)

    observer = ObserverState(*(pick(first, second) for first, second
                               in zip(chosen.observer, other.observer, strict=True)))
    return ControllerState(observer, *(pick(first, second) for first, second
                                       in zip(chosen[1:], other[1:], strict=True)))


class _FilterWeights(NamedTuple):
    """``1 - exp(-dt/T)`` of every first-order filter of the step."""

    motor_acceleration: FloatArray
    joint_velocity: FloatArray
    joint_acceleration: FloatArray
    observer_acceleration: FloatArray
    blend: FloatArray


class ParallelController:
    """Sliding mode position control, impedance torque control and the parallel observer.

    Stateless apart from its (frozen) configuration: :meth:`step` takes and returns the
    state, so a cycle is a pure function.
    """

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self._c = config.arrays
        self._n = config.joint_count
        self._weights: tuple[float, _FilterWeights] | None = None

    def _filter_weights(self, dt_s: float) -> _FilterWeights:
        """Low-pass weights for this period (cached: the period rarely changes)."""
        cached = self._weights
        if cached is None or cached[0] != dt_s:
            c = self._c
            cached = (dt_s, _FilterWeights(*(low_pass_coefficient(dt_s, constant) for constant in (
                c.smc_acceleration_time_constant_s, c.joint_velocity_time_constant_s,
                c.joint_acceleration_time_constant_s, c.observer_acceleration_time_constant_s,
                c.blend_time_constant_s))))
            self._weights = cached
        return cached[1]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints, in array order."""
        return self.config.joint_names

    def initial_state(self, measurement: MeasurementLike,
                      reference: JointReference | None = None) -> ControllerState:
        """A state that takes the measured state as reference (no jump).

        Args:
            measurement: The present sensor values.
            reference: The reference the first step will get; default: hold the measured
                joint angle (``JointReference.hold(measurement.joint_angle_rad)``).

        The command memory starts at 0 A and the post-switch low pass is armed, so the first
        commands ramp in from zero current. Joints with non-finite measurements are marked
        for re-initialisation.
        """
        meas, ok = _read_measurement(measurement, self._n)
        if reference is None:
            reference = JointReference.hold(meas.joint_angle_rad)
        ref, ref_ok = _read_reference(reference, self._n)
        with np.errstate(over='ignore', invalid='ignore'):
            state = self._fresh_state(meas, ref)
        return state._replace(needs_init=~(ok & ref_ok))

    def with_config(self, config: ControllerConfig, state: ControllerState
                    ) -> tuple[ParallelController, ControllerState]:
        """A controller with new settings and the state to continue with, bumplessly.

        The laws keep their memories (integrator in amperes, correction, estimates, mode) and
        the post-switch low pass is armed from the last command, so a gain change does not
        jump the current.

        Raises:
            ConfigError: if ``config`` is for other joints.
        """
        if config.joint_names != self.config.joint_names:
            msg = (f'new config is for joints {config.joint_names!r}, the controller runs '
                   f'{self.config.joint_names!r}')
            raise ConfigError(msg)
        controller = ParallelController(config)
        window = config.arrays.blend_window_s
        return controller, state._replace(blend_remaining_s=np.array(window, copy=True))

    def _fresh_state(self, meas: ControllerInput, ref: JointReference) -> ControllerState:
        c = self._c
        zeros = np.zeros(self._n)
        observer = initial_observer_state(c.observer, meas.joint_torque_nm, meas.joint_angle_rad)
        return ControllerState(
            observer=observer,
            correction_rad=aligned_correction(c.dynamic_reference, meas.motor_angle_rad,
                                              ref.position_rad),
            integrator_a=zeros.copy(),
            motor_velocity_rad_s=meas.motor_velocity_rad_s.copy(),
            motor_acceleration_rad_s2=zeros.copy(),
            joint_velocity_rad_s=meas.joint_velocity_rad_s.copy(),
            filtered_joint_velocity_rad_s=meas.joint_velocity_rad_s.copy(),
            joint_acceleration_rad_s2=zeros.copy(),
            observer_acceleration_rad_s2=zeros.copy(),
            command_a=zeros.copy(),
            blend_remaining_s=np.array(c.blend_window_s, copy=True),
            saturated=np.zeros(self._n, dtype=bool),
            needs_init=np.zeros(self._n, dtype=bool),
        )

    def _reinitialise(self, state: ControllerState, mask: BoolArray, meas: ControllerInput,
                      ref: JointReference) -> ControllerState:
        """Replace the state of the ``mask`` joints by a fresh one (after a fault)."""
        return _select(mask, self._fresh_state(meas, ref), state)

    def step(
        self,
        state: ControllerState,
        measurement: MeasurementLike,
        reference: JointReference,
        dt_s: float,
    ) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        """One control cycle for every joint.

        Args:
            state: State returned by the previous step (or :meth:`initial_state`).
            measurement: Sensor values of this cycle.
            reference: Joint reference of this cycle (e.g. sampled from a quintic).
            dt_s: Time since the previous cycle [s].

        Returns:
            The current command per joint [A] (saturated, 0 for faulted joints), the new
            state, and the status of this cycle.
        """
        # Absurd finite inputs may overflow; that is caught and flagged, not warned about.
        with np.errstate(over='ignore', invalid='ignore'):
            return self._step(state, measurement, reference, dt_s)

    def _step(
        self,
        state: ControllerState,
        measurement: MeasurementLike,
        reference: JointReference,
        dt_s: float,
    ) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        meas, meas_ok = _read_measurement(measurement, self._n)
        ref, ref_ok = _read_reference(reference, self._n)
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            return self._period_fault(state, meas, ref)
        ok = meas_ok & ref_ok
        restart = state.needs_init & ok
        if restart.any():
            state = self._reinitialise(state, restart, meas, ref)
        command, new_state, status = self._cycle(state, meas, ref, float(dt_s))
        # One sum tells whether any law output or memory overflowed to inf/NaN.
        numeric_ok = np.isfinite(
            status.law_current_a + status.surface + status.desired_torque_nm
            + new_state.integrator_a + new_state.correction_rad
            + new_state.motor_acceleration_rad_s2 + new_state.joint_acceleration_rad_s2
            + new_state.observer_acceleration_rad_s2 + new_state.filtered_joint_velocity_rad_s)
        if ok.all() and numeric_ok.all():
            return command, new_state, status
        return self._mask_faults(state, new_state, status, meas_ok, ref_ok, numeric_ok)

    def _cycle(self, state: ControllerState, meas: ControllerInput, ref: JointReference,
               dt_s: float) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        c = self._c
        weights = self._filter_weights(dt_s)
        motor_acc = estimate_acceleration(
            meas.motor_velocity_rad_s, state.motor_velocity_rad_s,
            state.motor_acceleration_rad_s2, dt_s, weights.motor_acceleration)
        # The link rings on a stiff obstacle far above the loop's Nyquist frequency; B_d (large)
        # must not act on that ringing, so the impedance law sees a low-passed joint speed.
        joint_speed = state.filtered_joint_velocity_rad_s + weights.joint_velocity * (
            meas.joint_velocity_rad_s - state.filtered_joint_velocity_rad_s)
        joint_acc = estimate_acceleration(
            joint_speed, state.filtered_joint_velocity_rad_s,
            state.joint_acceleration_rad_s2, dt_s, weights.joint_acceleration)
        observer_acc = estimate_acceleration(
            meas.joint_velocity_rad_s, state.joint_velocity_rad_s,
            state.observer_acceleration_rad_s2, dt_s, weights.observer_acceleration)
        # The link's own inertia is not contact: subtract it (backlash impacts, see observer).
        contact_torque = meas.joint_torque_nm - c.observer_link_inertia_kg_m2 * observer_acc
        decision = observe(c.observer, state.observer, contact_torque, ref.position_rad,
                           meas.joint_angle_rad, dt_s)
        contact = decision.state.mode == ControlMode.CONTACT
        correction = np.where(decision.to_free, aligned_correction(
            c.dynamic_reference, meas.motor_angle_rad, ref.position_rad), state.correction_rad)
        integrator = np.where(contact & ~decision.to_contact, state.integrator_a, 0.0)
        step = update_correction(c.dynamic_reference, correction, meas.motor_angle_rad,
                                 meas.joint_angle_rad, ~contact & ~state.saturated, dt_s)
        # The correction's rate is not fed forward (dynref: it carries the backlash impacts).
        motor_ref = MotorReference(ref.position_rad + step.correction_rad, ref.velocity_rad_s,
                                   ref.acceleration_rad_s2, ref.jerk_rad_s3)
        smc = smc_current(c.smc, motor_ref, meas.motor_angle_rad, meas.motor_velocity_rad_s,
                          motor_acc)
        imp = impedance_current(c.impedance, ImpedanceInput(
            ref.position_rad, ref.velocity_rad_s, ref.acceleration_rad_s2, ref.effort_nm,
            meas.joint_angle_rad, joint_speed, joint_acc, meas.joint_torque_nm,
            meas.motor_velocity_rad_s), integrator)
        law = np.where(contact, imp.current_a, smc.current_a)
        switched = decision.to_contact | decision.to_free
        blend = np.where(switched, c.blend_window_s, np.maximum(state.blend_remaining_s - dt_s,
                                                                0.0))
        limit = c.current_limit_a
        # First-order low pass from the previous command while the blend window is open; it
        # filters the *saturated* law output, so one cycle moves at most (1 - e^(-dt/T))·2·limit.
        bounded = clip(law, -limit, limit)
        smoothed = state.command_a + weights.blend * (bounded - state.command_a)
        unsaturated = np.where(blend > 0.0, smoothed, law)
        command = clip(unsaturated, -limit, limit)
        saturated = np.abs(unsaturated) > limit
        integrator = np.where(contact, update_integrator(
            c.impedance, integrator, imp.torque_error_nm, imp.current_a,
            clip(imp.current_a, -limit, limit), dt_s), 0.0)
        new_state = ControllerState(
            observer=decision.state,
            correction_rad=step.correction_rad,
            integrator_a=integrator,
            motor_velocity_rad_s=meas.motor_velocity_rad_s,
            motor_acceleration_rad_s2=motor_acc,
            joint_velocity_rad_s=meas.joint_velocity_rad_s,
            filtered_joint_velocity_rad_s=joint_speed,
            joint_acceleration_rad_s2=joint_acc,
            observer_acceleration_rad_s2=observer_acc,
            command_a=command,
            blend_remaining_s=blend,
            saturated=saturated,
            needs_init=state.needs_init,
        )
        status = ControllerStatus(
            mode=decision.state.mode,
            target_rad=ref.position_rad,
            target_velocity_rad_s=ref.velocity_rad_s,
            desired_torque_nm=imp.desired_torque_nm,
            surface=smc.surface,
            current_command_a=command,
            law_current_a=law,
            motor_reference_rad=motor_ref.position_rad,
            correction_rad=step.correction_rad,
            contact_torque_nm=contact_torque,
            saturated=saturated,
            switched=switched,
            fault=np.zeros(self._n, dtype=np.int8),
        )
        return command, new_state, status

    def _mask_faults(
        self,
        old: ControllerState,
        new: ControllerState,
        status: ControllerStatus,
        meas_ok: BoolArray,
        ref_ok: BoolArray,
        numeric_ok: BoolArray,
    ) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        """Zero the command of faulted joints, keep their old state, mark them for restart."""
        bad = ~(meas_ok & ref_ok & numeric_ok)
        fault = (np.where(meas_ok, 0, int(FaultFlag.MEASUREMENT))
                 | np.where(ref_ok, 0, int(FaultFlag.REFERENCE))
                 | np.where(numeric_ok | ~(meas_ok & ref_ok), 0, int(FaultFlag.NUMERIC))
                 ).astype(np.int8)
        command = np.where(bad, 0.0, status.current_command_a)

        state = _select(bad, old, new)._replace(command_a=command,
                                                 needs_init=bad | new.needs_init)
        zero = np.zeros(self._n)
        status = status._replace(
            current_command_a=command,
            law_current_a=np.where(bad, 0.0, status.law_current_a),
            desired_torque_nm=np.where(bad, 0.0, status.desired_torque_nm),
            surface=np.where(bad, 0.0, status.surface),
            motor_reference_rad=np.where(bad, 0.0, status.motor_reference_rad),
            correction_rad=np.where(bad, 0.0, status.correction_rad),
            contact_torque_nm=np.where(bad, zero, status.contact_torque_nm),
            saturated=status.saturated & ~bad,
            switched=status.switched & ~bad,
            fault=fault,
        )
        return command, state, status

    def _period_fault(self, state: ControllerState, meas: ControllerInput,
                      ref: JointReference) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        """A bad dt_s: every joint gets 0 A and restarts from the next valid cycle."""
        zeros = np.zeros(self._n)
        falses = np.zeros(self._n, dtype=bool)
        new_state = state._replace(command_a=zeros.copy(),
                                   needs_init=np.ones(self._n, dtype=bool))
        status = ControllerStatus(
            mode=state.observer.mode.copy(),
            target_rad=ref.position_rad,
            target_velocity_rad_s=ref.velocity_rad_s,
            desired_torque_nm=zeros.copy(),
            surface=zeros.copy(),
            current_command_a=zeros.copy(),
            law_current_a=zeros.copy(),
            motor_reference_rad=ref.position_rad + state.correction_rad,
            correction_rad=state.correction_rad,
            contact_torque_nm=meas.joint_torque_nm,
            saturated=falses,
            switched=falses.copy(),
            fault=np.full(self._n, int(FaultFlag.PERIOD), dtype=np.int8),
        )
        return zeros, new_state, status
