""":class:`CompiledController`: ``ParallelController.step`` per cycle through the compiled kernel.

The nodes call the controller once per 1 ms cycle. The reference
:class:`~dlr_hand_control.control.controller.ParallelController` spends 150-300 µs of that on
numpy's per-call overhead for 12-element arrays; :func:`dlr_hand_control.control.fast.step_joints`
does the same arithmetic in scalar compiled code in a few µs. This wrapper gives the kernel the
reference controller's interface, so a node swaps one for the other:

* ``step(state, measurement, reference, dt_s) -> (command, state, status)`` returns the same
  values, to the bit, as the reference (``test/test_control_compiled.py``);
* the kernel's packed state is kept between cycles: when the caller passes back the state the
  previous step returned, nothing is re-packed; any other state (a restart, a re-initialised
  controller) is packed once;
* whatever the kernel does not do -- a joint to re-initialise, a bad period, a non-finite
  measurement, reference or result -- goes to the reference controller from the state the
  caller passed in, with its fault handling (safe command, fault flags, restart). The kernel
  gives up on such a cycle before its result is used, so the reference sees the same input.

Without numba (``fast.COMPILED`` false) the kernel would be plain Python, slower than numpy:
:func:`make_controller` then returns the reference controller.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from dlr_hand_control.control import fast
from dlr_hand_control.control.arrays import FloatArray
from dlr_hand_control.control.controller import (
    ControllerInput,
    ControllerState,
    ControllerStatus,
    ParallelController,
)
from dlr_hand_control.control.observer import ObserverState
from dlr_hand_control.control.reference import JointReference
from dlr_hand_sim.plant.compiled import check_engine
from dlr_hand_sim.plant.fast import COMPILED

if TYPE_CHECKING:
    from collections.abc import Callable

    from dlr_hand_control.control.controller import MeasurementLike
    from dlr_hand_control.control.reference import QuinticTrajectory
    from dlr_hand_control.control.settings import ControllerConfig

#: Measurement rows the kernel reads, in ControllerInput field order.
_MEASUREMENT_ROWS = ('motor_angle_rad', 'motor_velocity_rad_s', 'joint_angle_rad',
                     'joint_velocity_rad_s', 'joint_torque_nm')
#: Reference rows, in JointReference field order (fast.R_POSITION ... fast.R_EFFORT).
_REFERENCE_ROWS = ('position_rad', 'velocity_rad_s', 'acceleration_rad_s2', 'jerk_rad_s3',
                   'effort_nm')


class CompiledController:
    """A :class:`ParallelController` whose healthy cycles run compiled; same results.

    Args:
        config: Controller settings (as for :class:`ParallelController`).
    """

    def __init__(self, config: ControllerConfig) -> None:
        self.reference = ParallelController(config)
        self.config = config
        arrays = config.arrays
        count = config.joint_count
        self._packed = fast.pack_config(arrays, 1e-3)
        self._packed_dt_s = 1e-3
        # The five filter time constants, stacked in the packed rows' order, so that one call
        # of the reference's own weight function refreshes them for a new period.
        self._time_constants_s = np.array([
            arrays.smc_acceleration_time_constant_s, arrays.joint_velocity_time_constant_s,
            arrays.joint_acceleration_time_constant_s,
            arrays.observer_acceleration_time_constant_s, arrays.blend_time_constant_s],
            dtype=np.float64).reshape(5, count)
        filtered = self._time_constants_s > 0.0
        self._unfiltered = ~filtered if not filtered.all() else None
        self._safe_time_constants_s = np.where(filtered, self._time_constants_s, 1.0)
        # The packed rows of the five weights (a view: refreshed in place).
        self._weights = self._packed[fast.C_W_MOTOR_ACCELERATION:fast.C_W_BLEND + 1]
        self._x = np.zeros((fast.CS_FIELDS, count))
        self._meas = np.zeros((7, count))  # the plant kernel's measurement rows; 5 are read
        self._ref = np.zeros((fast.REF_FIELDS, count))
        self._status = np.zeros((fast.ST_FIELDS, count))
        self._zero_fault = np.zeros(count, dtype=np.int8)
        self._holds: ControllerState | None = None  # the state self._x holds
        #: Cycles run by the kernel and by the reference controller (fallbacks).
        self.compiled_cycles = 0
        self.reference_cycles = 0

    def warm_up(self) -> float:
        """Run the kernels (control law, quintic) once on scratch arrays, so that the first
        real cycle is not the one that loads (or, on a fresh install, compiles: ~3 s) their
        machine code. Seconds taken."""
        started = time.perf_counter()
        count = self.config.joint_count
        scratch = fast.pack_state(self.reference.initial_state(ControllerInput(
            *(np.zeros(count) for _ in _MEASUREMENT_ROWS))))
        fast.step_joints(self._packed, scratch, np.zeros((7, count)),
                         np.zeros((fast.REF_FIELDS, count)), self._packed_dt_s,
                         np.zeros((fast.ST_FIELDS, count)))
        fast.evaluate_quintic(np.zeros((6, count)), np.zeros(count), np.ones(count),
                              np.zeros(count), 0.0, np.zeros((fast.REF_FIELDS, count)))
        return time.perf_counter() - started

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints, in array order."""
        return self.config.joint_names

    def initial_state(self, measurement: MeasurementLike,
                      reference: JointReference | None = None) -> ControllerState:
        """As :meth:`ParallelController.initial_state`."""
        return self.reference.initial_state(measurement, reference)

    def with_config(self, config: ControllerConfig, state: ControllerState
                    ) -> tuple[CompiledController, ControllerState]:
        """As :meth:`ParallelController.with_config` (bumpless), compiled again."""
        _, state = self.reference.with_config(config, state)
        return CompiledController(config), state

    def step(
        self,
        state: ControllerState,
        measurement: MeasurementLike,
        reference: JointReference,
        dt_s: float,
        on_command: Callable[[FloatArray], None] | None = None,
    ) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        """One control cycle for every joint: :meth:`ParallelController.step`'s results.

        ``on_command``, if given, is called with the command [A] as soon as it is known,
        before the new state and status are built (a node sends it from there: building them
        is a third of the cycle). The array is only valid during the call.
        """
        if not self._load(state, measurement, reference, dt_s):
            return self._fallback(state, measurement, reference, dt_s, on_command)
        x = self._x
        if not fast.step_joints(self._packed, x, self._meas, self._ref, dt_s, self._status):
            self._holds = None  # x is partly updated: re-pack from the caller's state
            return self._fallback(state, measurement, reference, dt_s, on_command)
        self.compiled_cycles += 1
        if on_command is not None:
            on_command(self._status[fast.T_COMMAND])
        new_state, status = self._unpack(x.copy(), self._status.copy(), state)
        self._holds = new_state
        return status.current_command_a, new_state, status

    def evaluate(self, trajectory: QuinticTrajectory, now_s: float
                 ) -> tuple[JointReference, bool]:
        """``reference.evaluate(trajectory, now_s)`` (same bits) and whether any joint is
        still inside its segment (False: every joint rests at its target from now on)."""
        out = np.empty((fast.REF_FIELDS, self.config.joint_count))
        inside = fast.evaluate_quintic(trajectory.coefficients, trajectory.start_s,
                                       trajectory.duration_s, trajectory.effort_nm,
                                       float(now_s), out)
        return JointReference(out[fast.R_POSITION], out[fast.R_VELOCITY],
                              out[fast.R_ACCELERATION], out[fast.R_JERK],
                              out[fast.R_EFFORT]), bool(inside)

    # -- internals --------------------------------------------------------------------------

    def _load(self, state: ControllerState, measurement: MeasurementLike,
              reference: JointReference, dt_s: float) -> bool:
        """Fill the kernel's inputs; False when this cycle is for the reference controller."""
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            return False
        if state is not self._holds:
            if state.needs_init.any():
                return False
            self._x[:] = fast.pack_state(state)
            self._holds = state
        try:
            for row, name in enumerate(_MEASUREMENT_ROWS):
                self._meas[row] = getattr(measurement, name)
            for row, name in enumerate(_REFERENCE_ROWS):
                self._ref[row] = getattr(reference, name)
        except (AttributeError, TypeError, ValueError):
            return False  # a missing field or a wrong shape: the reference reports it
        if dt_s != self._packed_dt_s:
            self._refresh_weights(float(dt_s))
            self._packed_dt_s = dt_s
        return True

    def _refresh_weights(self, dt_s: float) -> None:
        """``low_pass_coefficient(dt_s, T)`` of the five filters into the packed rows.

        The same expression, hence the same bits, in three in-place calls instead of its six:
        in realtime every period differs a little, so this runs every cycle.
        """
        weights = self._weights
        np.divide(-dt_s, self._safe_time_constants_s, out=weights)
        np.expm1(weights, out=weights)
        np.negative(weights, out=weights)
        if self._unfiltered is not None:
            weights[self._unfiltered] = 1.0

    def _fallback(self, state: ControllerState, measurement: MeasurementLike,
                  reference: JointReference, dt_s: float,
                  on_command: Callable[[FloatArray], None] | None = None,
                  ) -> tuple[FloatArray, ControllerState, ControllerStatus]:
        self.reference_cycles += 1
        command, new_state, status = self.reference.step(state, measurement, reference, dt_s)
        self._holds = None
        if on_command is not None:
            on_command(command)
        return command, new_state, status

    def _unpack(self, x: FloatArray, st: FloatArray, previous: ControllerState
                ) -> tuple[ControllerState, ControllerStatus]:
        """The kernel's rows as the reference's NamedTuples (views of private copies)."""
        mode = x[fast.X_MODE].astype(np.int8)
        saturated = x[fast.X_SATURATED] != 0.0
        observer = ObserverState(mode=mode, time_in_mode_s=x[fast.X_TIME_IN_MODE],
                                 contact_angle_rad=x[fast.X_CONTACT_ANGLE],
                                 contact_sign=x[fast.X_CONTACT_SIGN])
        state = ControllerState(
            observer=observer,
            correction_rad=x[fast.X_CORRECTION],
            integrator_a=x[fast.X_INTEGRATOR],
            motor_velocity_rad_s=x[fast.X_MOTOR_VELOCITY],
            motor_acceleration_rad_s2=x[fast.X_MOTOR_ACCELERATION],
            joint_velocity_rad_s=x[fast.X_JOINT_VELOCITY],
            filtered_joint_velocity_rad_s=x[fast.X_FILTERED_JOINT_VELOCITY],
            joint_acceleration_rad_s2=x[fast.X_JOINT_ACCELERATION],
            observer_acceleration_rad_s2=x[fast.X_OBSERVER_ACCELERATION],
            command_a=x[fast.X_COMMAND],
            blend_remaining_s=x[fast.X_BLEND_REMAINING],
            saturated=saturated,
            needs_init=previous.needs_init,
        )
        correction = st[fast.T_CORRECTION]
        status = ControllerStatus(
            mode=mode,
            target_rad=st[fast.T_TARGET],
            target_velocity_rad_s=st[fast.T_TARGET_VELOCITY],
            desired_torque_nm=st[fast.T_DESIRED_TORQUE],
            surface=st[fast.T_SURFACE],
            current_command_a=st[fast.T_COMMAND],
            law_current_a=st[fast.T_LAW],
            motor_reference_rad=st[fast.T_TARGET] + correction,
            correction_rad=correction,
            contact_torque_nm=st[fast.T_CONTACT_TORQUE],
            saturated=saturated,
            switched=st[fast.T_SWITCHED] != 0.0,
            fault=self._zero_fault.copy(),
        )
        return state, status


def make_controller(config: ControllerConfig, engine: str = 'auto'
                    ) -> ParallelController | CompiledController:
    """The controller a node runs: ``compiled``, ``reference``, or ``auto`` (compiled if numba).

    Raises:
        ValueError: an unknown engine, or ``compiled`` without numba.
    """
    check_engine(engine)
    if engine == 'reference' or (engine == 'auto' and not COMPILED):
        return ParallelController(config)
    if not COMPILED:
        msg = "engine 'compiled' needs numba, which is not installed"
        raise ValueError(msg)
    return CompiledController(config)
