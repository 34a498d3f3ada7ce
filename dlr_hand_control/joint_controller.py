"""``joint_controller``: the parallel torque/position controller for a set of joints, as a node.

Thin wrapper around :class:`~dlr_hand_control.control.controller.ParallelController` (or,
with ``engine:=compiled``, its compiled twin :mod:`dlr_hand_control.control.compiled`). One
control cycle per hand state: when ``/hand/joint_states`` and ``/hand/motor_states`` of the
same stamp have arrived, it starts the references that are due, samples the quintic reference,
steps the controller and publishes ``/hand/motor_current_command`` (stamped with the state it
answers, which is what hand_sim's lockstep waits for) and ``/hand/controller/state``.

The per-cycle path avoids rclpy's message conversions: the two state topics are subscribed raw
and read with :class:`~dlr_hand_control.joint_state_cdr.JointStateDecoder`, and both outputs
are preallocated serialized messages rewritten in place. References are scheduled by their
``header.stamp`` (:mod:`dlr_hand_control.reference_schedule`). See docs/interfaces.md.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections import Counter
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np
import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_control.control.compiled import CompiledController, make_controller
from dlr_hand_control.control.config import config_from_parameters
from dlr_hand_control.control.controller import ControllerInput
from dlr_hand_control.control.observer import ControlMode
from dlr_hand_control.control.reference import (
    MIN_DURATION_S,
    JointReference,
    QuinticTrajectory,
    evaluate,
    retarget,
)
from dlr_hand_control.control.specs import PARAM_SPECS
from dlr_hand_control.controller_state import FIELDS, state_names
from dlr_hand_control.errors import ConfigError
from dlr_hand_control.joint_io import (
    NameIndex,
    ReferenceUpdate,
    Rejected,
    Rejection,
    gather_state,
    is_actuated_name,
    joint_limits_rad,
    parse_reference,
)
from dlr_hand_control.joint_state_cdr import (
    CdrError,
    DecodedJointState,
    JointStateDecoder,
    JointStateWriter,
)
from dlr_hand_control.reference_schedule import (
    ReferenceSchedule,
    ScheduledTarget,
    feasible_duration_s,
    remaining_duration_s,
)
from dlr_hand_control.ros_common import (
    CONTROL_SUB_QOS,
    ERROR,
    OK,
    REFERENCE_QOS,
    STATE_QOS,
    WARN,
    DiagnosticsPublisher,
    RateCounter,
    add_realtime_priority_argument,
    diagnostic_status,
    rcl_init_error_text,
    set_realtime_priority,
    stamp_to_ns,
    steady_clock,
    strip_ros_args,
)
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.parameter import Parameter

    from dlr_hand_control.control.controller import ControllerState, ControllerStatus

NS_PER_S = 1_000_000_000
#: The node's own parameters (not controller settings).
NODE_KEYS = ('joints', 'state_timeout', 'stop_ramp_time', 'nominal_period',
             'enforce_reference_bounds', 'engine')
#: Parameters every rclpy node has; they are not controller settings.
ROS_BUILTIN_KEYS = ('use_sim_time', 'start_type_description_service')
_FIXED_KEYS = ('joints', 'nominal_period', 'engine')


class Activity(IntEnum):
    """Whether the controller drives its joints."""

    ENABLED = 0
    STOPPING = 1   #: ramping the current to zero, then DISABLED
    DISABLED = 2   #: commands 0 A and follows the measured state (no jump on re-enable)


class JointControllerNode(Node):
    """One ParallelController for the joints in the ``joints`` parameter."""

    def __init__(self) -> None:
        super().__init__('joint_controller',
                         automatically_declare_parameters_from_overrides=True)
        self._declare_parameters()
        joints = self._param('joints')
        if not isinstance(joints, list | tuple) or not all(isinstance(n, str) for n in joints):
            msg = f"parameter 'joints' must be a list of joint names, got {joints!r}"
            raise ConfigError(msg)
        self._joints = tuple(joints)
        if not self._joints or len(set(self._joints)) != len(self._joints):
            msg = f'parameter joints must name distinct hand joints, got {self._joints!r}'
            raise ConfigError(msg)
        foreign = [name for name in self._joints if not is_actuated_name(name)]
        if foreign:
            # Found by the parameter matrix: 'pinky_pip' used to start a controller that
            # waited forever for a joint no hand has.
            msg = (f"parameter 'joints': {foreign[0]!r} is not an actuated joint of the hand "
                   '(<thumb|index|middle|ring>_<abd|mcp|pip>)')
            raise ConfigError(msg)
        self._state_timeout_ns = _positive_ns('state_timeout', self._param('state_timeout'))
        self._stop_ramp_ns = _positive_ns('stop_ramp_time', self._param('stop_ramp_time'))
        self._period_ns = _positive_ns('nominal_period', self._param('nominal_period'))
        self._period_s = self._period_ns / NS_PER_S
        self._enforce_bounds = bool(self._param('enforce_reference_bounds'))
        controller_config = config_from_parameters(self._controller_parameters(),
                                                   self._joints)
        self._engine = str(self._param('engine'))
        try:
            self._controller = make_controller(controller_config, self._engine)
        except ValueError as err:
            msg = f'parameter engine: {err}'
            raise ConfigError(msg) from err
        self._warm_up()
        self._index = NameIndex(self._joints)
        self._limits = joint_limits_rad(self._joints)
        self._read_reference_bounds()
        count = len(self._joints)
        self._state: ControllerState | None = None
        self._trajectory: QuinticTrajectory | None = None
        #: (time after which the reference rests, its sample) once every segment has ended.
        self._resting: tuple[float, JointReference] | None = None
        self._status: ControllerStatus | None = None
        self._last_stamp_ns: int | None = None
        self._epoch_ns: int | None = None  # stamp of the first state: controller time 0
        self._last_state_wall_s = -math.inf
        self._restart_pending = False
        self._joint_sample: DecodedJointState | None = None
        self._motor_sample: DecodedJointState | None = None
        self._decoder = JointStateDecoder()
        self._schedule = ReferenceSchedule()
        self._activity = Activity.ENABLED
        self._stop_started_ns = 0
        self._stop_from_a = np.zeros(count)
        self._command_a = np.zeros(count)
        self._rejected: Counter[str] = Counter()
        self._counts: Counter[str] = Counter()
        self._cycles = RateCounter()

        self._command_out = JointStateWriter(self._joints, effort=count)
        self._state_out = JointStateWriter(state_names(self._joints),
                                           position=len(FIELDS) * count)
        # Joint-major (joint, field) view of the state message's values.
        self._state_fields = self._state_out.position.reshape(count, len(FIELDS))
        self._command_pub = self.create_publisher(
            JointState, '/hand/motor_current_command', STATE_QOS)
        self._state_pub = self.create_publisher(JointState, '/hand/controller/state', STATE_QOS)
        self.create_subscription(JointState, '/hand/joint_states', self._on_joint_states,
                                 CONTROL_SUB_QOS, raw=True)
        self.create_subscription(JointState, '/hand/motor_states', self._on_motor_states,
                                 CONTROL_SUB_QOS, raw=True)
        self.create_subscription(JointTrajectory, '/hand/reference', self._on_reference,
                                 REFERENCE_QOS)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Wall-clock timers: diagnostics keep coming while simulation time stands still.
        steady = steady_clock()
        self._diagnostics = DiagnosticsPublisher(self, self._collect_diagnostics, clock=steady)
        self.create_timer(0.5, self._roll_rates, clock=steady)
        joint = controller_config.joints[0]
        self.get_logger().info(
            f'controlling {count} joints ({", ".join(self._joints)}); '
            f'K_d={joint.impedance.k_d_nm_per_rad:g} N·m/rad, '
            f'tau_th={joint.observer.torque_threshold_nm * 1e3:g} N·mm, '
            f'current limit {joint.current_limit_a:g} A, '
            f'reference bounds {"enforced" if self._enforce_bounds else "not enforced"}, '
            f'{self._engine_label()} control law')

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        node_defaults: tuple[tuple[str, Any, str], ...] = (
            ('joints', list(JOINT_NAMES), 'joints this controller drives'),
            ('state_timeout', 0.05, 's: a jump of the hand state stamps by more than this (or '
             'backwards) is a gap; the controller re-initialises from the next state'),
            ('stop_ramp_time', 0.1, 's over which ~/stop ramps the current to zero'),
            ('nominal_period', 0.001, 's, the control period assumed for the first cycle'),
            ('enforce_reference_bounds', True, 'stretch reference segments that would exceed '
             'reference_bounds.* (speed, acceleration, jerk of the SMC design)'),
            ('engine', 'reference', 'control law code: reference (numpy, the default), compiled '
             '(numba kernel, same results, ~10x cheaper per cycle; opt-in, see '
             'docs/benchmarks.md), or auto (compiled when numba is there)'),
        )
        for name, default, description in node_defaults:
            if not self.has_parameter(name):
                self.declare_parameter(name, default,
                                       ParameterDescriptor(description=description))
        for spec in PARAM_SPECS:
            if self.has_parameter(spec.key):
                continue
            default: Any = spec.default
            if spec.kind == 'interval':
                default = [float(spec.default[0]), float(spec.default[1])]  # type: ignore[index]
            descriptor = ParameterDescriptor(
                description=f'[{spec.unit}] {spec.source}')
            if spec.kind == 'float' and math.isfinite(spec.maximum):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(spec.minimum), to_value=float(spec.maximum))]
            self.declare_parameter(spec.key, default, descriptor)

    def _param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _read_reference_bounds(self) -> None:
        self._max_velocity = float(self._param('reference_bounds.velocity_rad_s'))
        self._max_acceleration = float(self._param('reference_bounds.acceleration_rad_s2'))
        self._max_jerk = float(self._param('reference_bounds.jerk_rad_s3'))

    def _controller_parameters(self, changes: Sequence[Parameter] = ()) -> dict[str, object]:
        flat: dict[str, object] = {}
        for name, parameter in self._parameters.items():
            if name in NODE_KEYS or name in ROS_BUILTIN_KEYS or name.startswith('qos_overrides'):
                continue
            flat[name] = _plain(parameter.value)
        for parameter in changes:
            flat[parameter.name] = _plain(parameter.value)
        return flat

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a runtime change with the full design checks; apply it bumplessly."""
        fixed = [p.name for p in parameters if p.name in _FIXED_KEYS]
        if fixed:
            return self._rejected_change(f'{", ".join(fixed)} cannot change at runtime')
        node_values: dict[str, Any] = {}
        try:
            for parameter in parameters:
                if parameter.name in ('state_timeout', 'stop_ramp_time'):
                    node_values[parameter.name] = _positive_ns(parameter.name, parameter.value)
                elif parameter.name == 'enforce_reference_bounds':
                    if not isinstance(parameter.value, bool):
                        msg = 'parameter enforce_reference_bounds must be a bool'
                        raise ConfigError(msg)
                    node_values[parameter.name] = parameter.value
            controller_changes = [p for p in parameters
                                  if p.name not in NODE_KEYS and p.name not in ROS_BUILTIN_KEYS]
            config = (config_from_parameters(self._controller_parameters(controller_changes),
                                             self._joints) if controller_changes else None)
        except (ConfigError, ValueError) as err:
            return self._rejected_change(str(err))
        self._state_timeout_ns = node_values.get('state_timeout', self._state_timeout_ns)
        self._stop_ramp_ns = node_values.get('stop_ramp_time', self._stop_ramp_ns)
        self._enforce_bounds = node_values.get('enforce_reference_bounds',
                                               self._enforce_bounds)
        if config is not None:
            if self._state is not None:
                self._controller, self._state = self._controller.with_config(config,
                                                                             self._state)
            else:
                self._controller = make_controller(config, self._engine)
                self._warm_up()
            bounds = config.joints[0].reference_bounds
            self._max_velocity = bounds.velocity_rad_s
            self._max_acceleration = bounds.acceleration_rad_s2
            self._max_jerk = bounds.jerk_rad_s3
        names = ', '.join(f'{p.name}={p.value}' for p in parameters)
        self.get_logger().info(f'applied {names}' + (' (bumpless)' if config else ''))
        return SetParametersResult(successful=True)

    def _rejected_change(self, reason: str) -> SetParametersResult:
        self._counts['rejected_parameter_changes'] += 1
        self.get_logger().warning(f'rejected parameter change: {reason}')
        return SetParametersResult(successful=False, reason=reason)

    # --- inputs -----------------------------------------------------------------------------

    def _on_joint_states(self, blob: bytes) -> None:
        sample = self._decode(blob)
        if sample is not None:
            self._joint_sample = sample
            self._try_cycle()

    def _on_motor_states(self, blob: bytes) -> None:
        sample = self._decode(blob)
        if sample is not None:
            self._motor_sample = sample
            self._try_cycle()

    def _decode(self, blob: bytes) -> DecodedJointState | None:
        try:
            return self._decoder.decode(blob)
        except CdrError as err:
            self._reject(Rejected(Rejection.MALFORMED, str(err)))
            return None

    def _on_reference(self, msg: JointTrajectory) -> None:
        if not msg.points:
            self._reject(Rejected(Rejection.EMPTY, 'trajectory without points'))
            return
        if self._activity is not Activity.ENABLED:
            self._reject(Rejected(Rejection.DISABLED, f'controller {self._activity.name.lower()}'
                                                      ': reference ignored'))
            return
        point = msg.points[-1]
        duration_s = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        update = parse_reference(self._index, msg.joint_names, point.positions,
                                 point.velocities, point.accelerations, point.effort,
                                 duration_s, self._limits)
        if update is None:
            return
        if isinstance(update, Rejected):
            self._reject(update)
            return
        rejected = self._schedule.add(stamp_to_ns(msg.header.stamp), update,
                                      self._last_stamp_ns)
        if rejected is not None:
            self._reject(rejected)

    def _reject(self, rejected: Rejected) -> None:
        self._rejected[rejected.reason.value] += 1
        self.get_logger().warning(f'rejected message ({rejected.reason.value}): '
                                  f'{rejected.detail}', throttle_duration_sec=1.0)

    # --- the control cycle --------------------------------------------------------------------

    def _try_cycle(self) -> None:
        joint, motor = self._joint_sample, self._motor_sample
        if joint is None or motor is None or joint.stamp_ns != motor.stamp_ns:
            return
        self._joint_sample = self._motor_sample = None
        if joint.stamp_ns == self._last_stamp_ns:
            # The same state again (lockstep re-publishes when no answer arrived): answer again.
            self._counts['repeated_states'] += 1
            self._publish(joint.stamp_ns)
            return
        measurement = self._measurement(joint, motor)
        if measurement is not None:
            self._cycle(joint.stamp_ns, measurement)

    def _measurement(self, joint: DecodedJointState, motor: DecodedJointState
                     ) -> ControllerInput | None:
        joint_fields = gather_state(self._index, joint.names, joint.position, joint.velocity,
                                    joint.effort)
        if isinstance(joint_fields, Rejected):
            self._reject(joint_fields)
            return None
        motor_fields = gather_state(self._index, motor.names, motor.position, motor.velocity,
                                    motor.effort)
        if isinstance(motor_fields, Rejected):
            self._reject(motor_fields)
            return None
        return ControllerInput(motor_fields.position, motor_fields.velocity,
                               joint_fields.position, joint_fields.velocity,
                               joint_fields.effort)

    def _cycle(self, stamp_ns: int, measurement: ControllerInput) -> None:
        previous_ns = self._last_stamp_ns
        self._last_stamp_ns = stamp_ns
        self._last_state_wall_s = time.monotonic()
        backwards = previous_ns is not None and stamp_ns < previous_ns
        if backwards:  # a new time base (hand_sim restarted in lockstep): start over
            self._epoch_ns = None
        now_s = self._time_s(stamp_ns)
        gap = (previous_ns is not None and not backwards
               and stamp_ns - previous_ns > self._state_timeout_ns)
        if gap and not self._restart_pending and self._activity is Activity.ENABLED:
            self._counts['state_gaps'] += 1
            self.get_logger().info(
                f'hand states resumed after {(stamp_ns - previous_ns) / 1e6:.0f} ms '  # type: ignore[operator]
                'without: re-initialised from the measured state, continuing to the targets',
                throttle_duration_sec=1.0)
            self._resume(now_s, measurement)
            dt_s = self._period_s
        elif (gap or backwards or self._restart_pending or self._state is None
              or self._trajectory is None):
            if backwards:
                self._counts['state_gaps'] += 1
                self.get_logger().info('hand state stamps went back (hand_sim restarted?): '
                                       're-initialising from the measured state')
            self._restart(now_s, measurement)
            dt_s = self._period_s
        else:
            dt_ns = stamp_ns - previous_ns  # type: ignore[operator]
            dt_s = dt_ns / NS_PER_S
            if 2 * dt_ns > 3 * self._period_ns:
                self._counts['late_cycles'] += 1
        if self._schedule:
            self._start_due_references(stamp_ns, now_s)
        assert self._state is not None and self._trajectory is not None
        reference = self._reference(now_s)
        controller = self._controller
        if self._activity is Activity.ENABLED and isinstance(controller, CompiledController):
            # The command leaves before the kernel's rows become the state and status
            # objects: that third of the cycle is off the state -> command latency.
            command, self._state, self._status = controller.step(
                self._state, measurement, reference, dt_s, on_command=self._send_command)
        else:
            command, self._state, self._status = controller.step(
                self._state, measurement, reference, dt_s)
            if self._activity is not Activity.ENABLED:
                command = self._inactive_command(stamp_ns, command, now_s, measurement)
            self._send_command(command)
        self._command_a = command
        self._cycles.tick()
        self._fill_state(command)
        self._publish_state(stamp_ns)

    def _send_command(self, command_a: np.ndarray) -> None:
        """Publish this cycle's command, stamped with the state it answers (the latest)."""
        stamp_ns = self._last_stamp_ns
        assert stamp_ns is not None  # set by _cycle before the controller steps
        self._command_out.effort[:] = command_a
        self._command_pub.publish(self._command_out.serialized(stamp_ns))

    def _reference(self, now_s: float) -> JointReference:
        """The quintic sampled at ``now_s``; after every segment's end, the cached rest.

        Most of the time every joint rests at its target, and the sample is then the same
        every cycle; reusing it saves the polynomial evaluation (about 25 µs of the cycle).
        """
        trajectory = self._trajectory
        assert trajectory is not None
        if self._resting is not None and now_s >= self._resting[0]:
            return self._resting[1]
        if isinstance(self._controller, CompiledController):
            reference, inside = self._controller.evaluate(trajectory, now_s)
        else:
            reference = evaluate(trajectory, now_s)
            # The very comparison evaluate() makes (now - start < duration: inside), so that
            # the cache starts exactly where every joint's sample becomes constant.
            inside = bool(np.any(now_s - trajectory.start_s < trajectory.duration_s))
        if not inside:
            self._resting = (now_s, reference)
        return reference

    def _time_s(self, stamp_ns: int) -> float:
        """Controller time [s]: since the first state, ``k·period`` exactly on the period grid.

        Segment starts and ends are compared in floating point; counting time from the first
        state the way ``experiments.runner`` does (``k * dt_s``) makes a lockstep run take the
        same branch at every segment boundary as the offline run of the same scenario (and
        keeps full precision with realtime stamps of about 1.8e9 s).
        """
        if self._epoch_ns is None:
            self._epoch_ns = stamp_ns
        ticks, rest = divmod(stamp_ns - self._epoch_ns, self._period_ns)
        return ticks * self._period_s if rest == 0 else (stamp_ns - self._epoch_ns) / NS_PER_S

    def _restart(self, now_s: float, measurement: ControllerInput) -> None:
        """Take the measured state as the reference: no jump on start, re-enable or a gap.

        A joint that starts in contact (the observer's rule: |τ| > τ_th) also keeps its
        measured torque: its reference is θ + τ/K_d, so that the impedance law's τ_d equals
        the torque it finds instead of unloading the finger at once.
        """
        self._restart_pending = False
        state = self._controller.initial_state(measurement)
        target = measurement.joint_angle_rad
        contact = state.observer.mode == ControlMode.CONTACT
        if contact.any():
            k_d = self._controller.config.arrays.impedance.stiffness_nm_per_rad
            offset = np.divide(measurement.joint_torque_nm, k_d,
                               out=np.zeros_like(target), where=k_d > 0.0)
            target = np.where(contact, target + offset, target)
            state = self._controller.initial_state(measurement, JointReference.hold(target))
        self._state = state
        self._trajectory = QuinticTrajectory.hold(target, now_s)
        self._resting = None

    def _resume(self, now_s: float, measurement: ControllerInput) -> None:
        """After a gap in the states: restart from the measurement, keep going to the goals.

        The laws restart bumplessly from the measured state (their memories are stale); the
        reference starts from the measured angle too and reaches each joint's goal (the end
        of its segment) when the segment would have ended, or later if the reference bounds
        require it. A controller starved for a while thus resumes its task instead of
        dropping it.
        """
        old = self._trajectory
        self._restart(now_s, measurement)
        if old is None or self._trajectory is None:
            return
        end_s = old.start_s + old.duration_s
        goal = evaluate(old, float(np.max(end_s)))  # every segment at its end
        present = evaluate(self._trajectory, now_s)
        mask = np.abs(goal.position_rad - present.position_rad) > 1e-9
        if not mask.any():
            return
        update = ReferenceUpdate(mask, goal.position_rad, goal.velocity_rad_s,
                                 goal.acceleration_rad_s2, old.effort_nm, 0.0)
        durations = np.maximum(end_s - now_s, 0.0)
        if self._enforce_bounds:
            durations = feasible_duration_s(
                present, update, durations, max_velocity_rad_s=self._max_velocity,
                max_acceleration_rad_s2=self._max_acceleration, max_jerk_rad_s3=self._max_jerk)
        target = present._replace(position_rad=goal.position_rad, velocity_rad_s=np.zeros_like(
            goal.position_rad), acceleration_rad_s2=np.zeros_like(goal.position_rad),
            effort_nm=old.effort_nm)
        self._trajectory = retarget(self._trajectory, now_s, target, durations, mask=mask)
        self._resting = None

    def _start_due_references(self, now_ns: int, now_s: float) -> None:
        half_period_ns = self._period_ns // 2
        for target in self._schedule.due(now_ns, half_period_ns):
            duration_s, late = remaining_duration_s(target, now_ns, half_period_ns)
            if late:
                self._counts['late_references'] += 1
            self._retarget(target, now_s, duration_s)

    def _retarget(self, target: ScheduledTarget, now_s: float, duration_s: float) -> None:
        assert self._trajectory is not None
        update = target.update
        present = evaluate(self._trajectory, now_s)
        durations: Any = duration_s
        if self._enforce_bounds:
            durations = feasible_duration_s(
                present, update, duration_s, max_velocity_rad_s=self._max_velocity,
                max_acceleration_rad_s2=self._max_acceleration,
                # Not the jerk: a quintic retargeted every glove period (10 ms) has end jerks of
                # 1e4-1e5 rad/s³ even on a smooth motion; bounding them stretched every glove
                # segment to ~80 ms and made the joint trail the glove by ~60 ms.
                max_jerk_rad_s3=math.inf)
            if np.any(durations > duration_s * (1.0 + 1e-9)):
                self._counts['stretched_references'] += 1
        # A stretched segment must also arrive slower: keeping the sender's end speed over a
        # longer segment makes the quintic run backwards in between to cover the short
        # distance (a glove point 10 ms ahead at 2 rad/s, stretched to 0.3 s, dips to -5 rad/s).
        scale = np.minimum(duration_s / np.maximum(durations, MIN_DURATION_S), 1.0)
        goal = present._replace(
            position_rad=update.position_rad, velocity_rad_s=update.velocity_rad_s * scale,
            acceleration_rad_s2=update.acceleration_rad_s2 * scale * scale,
            effort_nm=update.effort_nm)
        self._trajectory = retarget(self._trajectory, now_s, goal, durations, mask=update.mask)
        self._resting = None
        self._counts['references_started'] += 1

    def _inactive_command(self, stamp_ns: int, command: np.ndarray, now_s: float,
                          measurement: ControllerInput) -> np.ndarray:
        if self._activity is Activity.STOPPING:
            remaining = 1.0 - (stamp_ns - self._stop_started_ns) / self._stop_ramp_ns
            if remaining > 0.0:
                return self._stop_from_a * min(remaining, 1.0)
            self._activity = Activity.DISABLED
            self.get_logger().info('stopped: current ramped to zero, controller disabled')
        # Disabled: follow the measured state so that enabling starts without a jump.
        self._restart(now_s, measurement)
        return np.zeros_like(command)

    def _fill_state(self, command: np.ndarray) -> None:
        """Write this cycle's controller state into its outgoing message."""
        status = self._status
        if status is not None:
            fields = self._state_fields  # columns in controller_state.FIELDS order
            fields[:, 0] = status.mode
            fields[:, 1] = status.target_rad
            fields[:, 2] = status.target_velocity_rad_s
            fields[:, 3] = status.desired_torque_nm
            fields[:, 4] = status.surface
            fields[:, 5] = command

    def _publish(self, stamp_ns: int) -> None:
        """The last command and controller state again, stamped ``stamp_ns`` (a repeat)."""
        self._command_pub.publish(self._command_out.serialized(stamp_ns))
        self._publish_state(stamp_ns)

    def _publish_state(self, stamp_ns: int) -> None:
        if self._status is not None:
            self._state_pub.publish(self._state_out.serialized(stamp_ns))

    # --- services ---------------------------------------------------------------------------

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        if request.data:
            if self._activity is not Activity.ENABLED:
                self._restart_pending = True
                response.message = 'enabled: starting from the measured state'
            else:
                response.message = 'already enabled'
            self._activity = Activity.ENABLED
        else:
            dropped = self._schedule.clear()
            self._activity = Activity.DISABLED
            response.message = 'disabled: commanding 0 A' + (
                f'; {dropped} waiting references dropped' if dropped else '')
        response.message += self._after_stamp_text()
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        del request
        if self._activity is Activity.ENABLED:
            self._schedule.clear()
            self._activity = Activity.STOPPING
            self._stop_started_ns = self._last_stamp_ns or 0
            self._stop_from_a = self._command_a.copy()
            response.message = (f'stopping: ramping the current to zero in '
                                f'{self._stop_ramp_ns / NS_PER_S:g} s')
        else:
            response.message = 'already stopped or disabled'
        response.message += self._after_stamp_text()
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _after_stamp_text(self) -> str:
        """When a service takes effect: from the cycle after the latest state's stamp."""
        if self._last_stamp_ns is None:
            return ' (from the first hand state on)'
        return f' (from the cycle after the hand state stamped {self._last_stamp_ns} ns)'

    # --- diagnostics ------------------------------------------------------------------------

    def log_summary(self) -> None:
        """One line at shutdown: cycles, late cycles, gaps, rejections."""
        rejected = sum(self._rejected.values())
        self.get_logger().info(
            f'shutting down after {self._cycles.total} cycles '
            f'({self._counts["late_cycles"]} late, {self._counts["state_gaps"]} state gaps, '
            f'{self._counts["references_started"]} references started, {rejected} messages '
            'rejected)')

    def _warm_up(self) -> None:
        """Load the compiled kernel now, not in the first control cycle."""
        if isinstance(self._controller, CompiledController):
            seconds = self._controller.warm_up()
            if seconds > 0.5:
                self.get_logger().info(f'compiled the control law kernel in {seconds:.1f} s '
                                       '(once per install; cached for the next start)')

    def _engine_label(self) -> str:
        return ('compiled' if isinstance(self._controller, CompiledController)
                else 'reference (numpy)')

    def _roll_rates(self) -> None:
        self._cycles.roll()

    def _collect_diagnostics(self) -> list[Any]:
        stale = time.monotonic() - self._last_state_wall_s > self._state_timeout_ns / NS_PER_S
        level = OK
        message = f'{self._activity.name.lower()}, {self._cycles.rate_hz:.0f} Hz'
        if stale:
            level, message = WARN, 'no hand state: not commanding'
        cycles = self._cycles.total
        late = self._counts['late_cycles']
        values: list[tuple[str, Any]] = [
            ('rate_hz', self._cycles.rate_hz), ('cycles', cycles),
            ('late_cycles', late), ('late_fraction', late / cycles if cycles else 0.0),
            ('state_gaps', self._counts['state_gaps']),
            ('activity', self._activity.name.lower()),
            ('pending_references', len(self._schedule)),
            ('engine', self._engine_label()),
        ]
        if isinstance(self._controller, CompiledController):
            values.append(('reference_cycles', self._controller.reference_cycles))
        values.extend((key, self._counts[key]) for key in (
            'references_started', 'late_references', 'stretched_references', 'repeated_states',
            'rejected_parameter_changes'))
        values.extend((f'rejected_{reason}', count) for reason, count in
                      sorted(self._rejected.items()))
        status = self._status
        if status is not None:
            faults = [name for name, fault in zip(self._joints, status.fault, strict=True)
                      if fault]
            if faults:
                level, message = ERROR, f'faults on {", ".join(faults)}'
            for name, mode, saturated in zip(self._joints, status.mode, status.saturated,
                                             strict=True):
                values.append((f'{name}/mode', 'contact' if mode else 'free'))
                if saturated:
                    values.append((f'{name}/saturated', True))
        return [diagnostic_status(f'{self.get_name()}: controller', level, message, values)]


def _positive_ns(name: str, value: Any) -> int:
    """A positive, finite number of seconds as integer nanoseconds; ConfigError otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            math.isfinite(value) and value > 0.0):
        msg = f'parameter {name!r} must be a positive number of seconds, got {value!r}'
        raise ConfigError(msg)
    return round(float(value) * NS_PER_S)


def _plain(value: Any) -> object:
    if isinstance(value, list | tuple) or type(value).__name__ == 'array':
        values = list(value)
        return tuple(float(v) for v in values) if len(values) == 2 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values) else values
    return value


def _spin_until_signal(args: Sequence[str]) -> int:
    """Run the node until SIGINT/SIGTERM; exit code (2: configuration error at start).

    rclpy's own signal handlers are off: they shut the context down from the signal, and a
    cycle still publishing at that moment then fails. Here the signal only sets a flag that
    the spin loop checks between callbacks, so the node always ends between two cycles.
    """
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:  # a params file rcl cannot open or parse
        print(f'[FATAL] {rcl_init_error_text(err)}', file=sys.stderr)
        return 2
    stop: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node: JointControllerNode | None = None
    code = 0
    try:
        try:
            node = JointControllerNode()
        except ValueError as err:
            # ConfigError/DesignError at start: one line naming the parameter and the rule. A
            # ValueError later, while spinning, is a bug and keeps its traceback.
            print(f'[FATAL] {err}', file=sys.stderr)
            return 2
        # The EventsExecutor costs about half the CPU per cycle of the SingleThreadedExecutor
        # (measured: 550 vs 1090 µs per lockstep cycle for 12 joints); its spin() does not
        # return to Python on rclpy 7.1, spin_once() does (see ros_common._spin_events).
        executor = EventsExecutor()
        executor.add_node(node)
        context = node.context
        spins = 0
        while not stop:
            executor.spin_once(timeout_sec=0.1)
            spins += 1
            if spins % 256 == 0 and not context.ok():  # ok() takes a lock: not every callback
                break
    except ExternalShutdownException:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.log_summary()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def main(args: Sequence[str] | None = None) -> int:
    """Run the node (``--help`` for usage; ROS arguments after ``--ros-args``)."""
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='joint_controller',
        description=('Parallel torque/position controller (sliding mode position control, '
                     'impedance torque control, parallel observer) for the joints in the '
                     '"joints" parameter. Subscribes /hand/joint_states, /hand/motor_states, '
                     '/hand/reference (JointTrajectory; header.stamp = start time, 0 = now); '
                     'publishes /hand/motor_current_command and /hand/controller/state; '
                     'services ~/enable, ~/stop. See docs/interfaces.md.'),
        epilog=('ROS arguments: --ros-args --params-file config/joint_controller.yaml '
                '-r __node:=index_controller -p "joints:=[index_abd,index_mcp,index_pip]"'),
    )
    add_realtime_priority_argument(
        parser, 'keeps the controller answering on time on a loaded machine')
    options = parser.parse_args(strip_ros_args(argv[1:]))
    note = set_realtime_priority('joint_controller', options.realtime_priority)
    if note:
        print(note, file=sys.stderr, flush=True)
    return _spin_until_signal(argv)


if __name__ == '__main__':
    sys.exit(main())

