"""``joint_controller``: the parallel torque/position controller for a set of joints, as a node.

Thin wrapper around :class:`~dlr_hand_control.control.controller.ParallelController`: it reads
parameters, pairs ``/hand/joint_states`` with ``/hand/motor_states`` of the same stamp, runs
one control step per pair, and publishes ``/hand/motor_current_command`` and
``/hand/controller/state``. See docs/interfaces.md.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_control.control.config import config_from_parameters
from dlr_hand_control.control.controller import ControllerInput, ParallelController
from dlr_hand_control.control.reference import (
    QuinticTrajectory,
    evaluate,
    rest_to_rest_duration_s,
    retarget,
)
from dlr_hand_control.control.specs import PARAM_SPECS
from dlr_hand_control.controller_state import pack_state, state_names
from dlr_hand_control.errors import ConfigError
from dlr_hand_control.joint_io import (
    NameIndex,
    ReferenceUpdate,
    Rejected,
    Rejection,
    gather_state,
    joint_limits_rad,
    parse_reference,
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
    diagnostic_status,
    ns_to_stamp,
    run_node,
    stamp_to_ns,
    strip_ros_args,
)
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.parameter import Parameter

    from dlr_hand_control.control.controller import ControllerState, ControllerStatus

NODE_KEYS = ('joints', 'state_timeout', 'stop_ramp_time', 'nominal_period')
#: Parameters every rclpy node has; they are not controller settings.
ROS_BUILTIN_KEYS = ('use_sim_time', 'start_type_description_service')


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
        self._joints = tuple(self._param('joints'))
        if not self._joints or len(set(self._joints)) != len(self._joints):
            msg = f'parameter joints must name distinct hand joints, got {self._joints!r}'
            raise ConfigError(msg)
        self._state_timeout_s = float(self._param('state_timeout'))
        self._stop_ramp_s = float(self._param('stop_ramp_time'))
        self._period_s = float(self._param('nominal_period'))
        controller_config = config_from_parameters(self._controller_parameters(),
                                                   self._joints)
        self._controller = ParallelController(controller_config)
        self._index = NameIndex(self._joints)
        self._limits = joint_limits_rad(self._joints)
        self._max_velocity = float(self._param('reference_bounds.velocity_rad_s'))
        self._max_acceleration = float(self._param('reference_bounds.acceleration_rad_s2'))
        self._max_jerk = float(self._param('reference_bounds.jerk_rad_s3'))
        self._state: ControllerState | None = None
        self._trajectory: QuinticTrajectory | None = None
        self._status: ControllerStatus | None = None
        self._last_stamp_ns: int | None = None
        self._last_state_wall_s = 0.0
        self._joint_sample: tuple[int, Any] | None = None
        self._motor_sample: tuple[int, Any] | None = None
        self._activity = Activity.ENABLED
        self._stop_started_ns = 0
        self._stop_from_a = np.zeros(len(self._joints))
        self._command_a = np.zeros(len(self._joints))
        self._rejected: Counter[str] = Counter()
        self._cycles = RateCounter()
        self._late_cycles = 0
        self._gaps = 0

        self._command_msg = JointState()
        self._command_msg.name = list(self._joints)
        self._command_pub = self.create_publisher(
            JointState, '/hand/motor_current_command', STATE_QOS)
        self._state_msg = JointState()
        self._state_msg.name = state_names(self._joints)
        self._state_pub = self.create_publisher(JointState, '/hand/controller/state', STATE_QOS)
        self.create_subscription(JointState, '/hand/joint_states', self._on_joint_states,
                                 CONTROL_SUB_QOS)
        self.create_subscription(JointState, '/hand/motor_states', self._on_motor_states,
                                 CONTROL_SUB_QOS)
        self.create_subscription(JointTrajectory, '/hand/reference', self._on_reference,
                                 REFERENCE_QOS)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diagnostics = DiagnosticsPublisher(self, self._collect_diagnostics)
        self.create_timer(0.5, self._roll_rates)
        self.get_logger().info(
            f'controlling {len(self._joints)} joints ({", ".join(self._joints)}); '
            f'K_d={controller_config.joints[0].impedance.k_d_nm_per_rad:g} N·m/rad, '
            f'tau_th={controller_config.joints[0].observer.torque_threshold_nm * 1e3:g} N·mm, '
            f'current limit {controller_config.joints[0].current_limit_a:g} A')

    # --- parameters -----------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        node_defaults: tuple[tuple[str, Any, str], ...] = (
            ('joints', list(JOINT_NAMES), 'joints this controller drives'),
            ('state_timeout', 0.05, 's without a state before the controller stops '
             'commanding and re-initialises from the next state'),
            ('stop_ramp_time', 0.1, 's over which ~/stop ramps the current to zero'),
            ('nominal_period', 0.001, 's, the control period assumed for the first cycle'),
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
        if any(p.name in ('joints', 'nominal_period') for p in parameters):
            return SetParametersResult(successful=False,
                                       reason='joints and nominal_period are fixed at start')
        controller_changes = [p for p in parameters
                              if p.name not in NODE_KEYS and p.name not in ROS_BUILTIN_KEYS]
        if not controller_changes:
            return SetParametersResult(successful=True)
        try:
            config = config_from_parameters(self._controller_parameters(controller_changes),
                                            self._joints)
        except (ConfigError, ValueError) as err:
            self.get_logger().warning(f'rejected parameter change: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        if self._state is not None:
            self._controller, self._state = self._controller.with_config(config, self._state)
        else:
            self._controller = ParallelController(config)
        names = ', '.join(f'{p.name}={p.value}' for p in controller_changes)
        self.get_logger().info(f'applied {names} (bumpless)')
        return SetParametersResult(successful=True)

    # --- inputs -----------------------------------------------------------------------------

    def _on_joint_states(self, msg: JointState) -> None:
        self._joint_sample = (stamp_to_ns(msg.header.stamp), msg)
        self._try_cycle()

    def _on_motor_states(self, msg: JointState) -> None:
        self._motor_sample = (stamp_to_ns(msg.header.stamp), msg)
        self._try_cycle()

    def _on_reference(self, msg: JointTrajectory) -> None:
        if not msg.points:
            self._reject(Rejected(Rejection.EMPTY, 'trajectory without points'))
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
        self._apply_reference(update)

    def _apply_reference(self, update: ReferenceUpdate) -> None:
        if self._trajectory is None or self._last_stamp_ns is None:
            self._reject(Rejected(Rejection.TIME,
                                  'reference before the first hand state: ignored'))
            return
        now_s = self._last_stamp_ns * 1e-9
        present = evaluate(self._trajectory, now_s)
        # Never faster than the reference bounds the controller was designed for.
        feasible_s = rest_to_rest_duration_s(
            np.abs(update.position_rad - present.position_rad),
            max_velocity_rad_s=self._max_velocity,
            max_acceleration_rad_s2=self._max_acceleration,
            max_jerk_rad_s3=self._max_jerk)
        duration = np.maximum(update.duration_s, feasible_s)
        target = present._replace(
            position_rad=update.position_rad, velocity_rad_s=update.velocity_rad_s,
            acceleration_rad_s2=update.acceleration_rad_s2, effort_nm=update.effort_nm)
        self._trajectory = retarget(self._trajectory, now_s, target, duration,
                                    mask=update.mask)

    def _reject(self, rejected: Rejected) -> None:
        self._rejected[rejected.reason.value] += 1
        self.get_logger().warning(f'rejected message ({rejected.reason.value}): '
                                  f'{rejected.detail}', throttle_duration_sec=1.0)

    # --- the control cycle --------------------------------------------------------------------

    def _try_cycle(self) -> None:
        joint, motor = self._joint_sample, self._motor_sample
        if joint is None or motor is None or joint[0] != motor[0]:
            return
        self._joint_sample = self._motor_sample = None
        measurement = self._measurement(joint[1], motor[1])
        if measurement is None:
            return
        self._cycle(joint[0], measurement)

    def _measurement(self, joint_msg: JointState, motor_msg: JointState
                     ) -> ControllerInput | None:
        joint = gather_state(self._index, joint_msg.name, joint_msg.position,
                             joint_msg.velocity, joint_msg.effort)
        motor = gather_state(self._index, motor_msg.name, motor_msg.position,
                             motor_msg.velocity, motor_msg.effort)
        for sample in (joint, motor):
            if isinstance(sample, Rejected):
                self._reject(sample)
                return None
        assert not isinstance(joint, Rejected) and not isinstance(motor, Rejected)
        return ControllerInput(motor.position, motor.velocity, joint.position, joint.velocity,
                               joint.effort)

    def _cycle(self, stamp_ns: int, measurement: ControllerInput) -> None:
        previous_ns = self._last_stamp_ns
        gap = (previous_ns is None or stamp_ns <= previous_ns
               or (stamp_ns - previous_ns) * 1e-9 > self._state_timeout_s
               or time.monotonic() - self._last_state_wall_s > self._state_timeout_s)
        self._last_state_wall_s = time.monotonic()
        self._last_stamp_ns = stamp_ns
        now_s = stamp_ns * 1e-9
        if gap or self._state is None or self._trajectory is None:
            if previous_ns is not None:
                self._gaps += 1
                self.get_logger().info('state stream resumed after a gap: re-initialising '
                                       'from the measured state')
            self._restart(now_s, measurement)
            dt_s = self._period_s
        else:
            dt_s = (stamp_ns - previous_ns) * 1e-9  # type: ignore[operator]
            if dt_s > 1.5 * self._period_s:
                self._late_cycles += 1
        assert self._state is not None and self._trajectory is not None
        reference = evaluate(self._trajectory, now_s)
        command, self._state, self._status = self._controller.step(
            self._state, measurement, reference, dt_s)
        command = self._apply_activity(stamp_ns, command, now_s, measurement)
        self._command_a = command
        self._cycles.tick()
        self._publish(stamp_ns, command)

    def _restart(self, now_s: float, measurement: ControllerInput) -> None:
        """Take the measured state as the reference: no jump on start, re-enable or a gap."""
        self._state = self._controller.initial_state(measurement)
        self._trajectory = QuinticTrajectory.hold(measurement.joint_angle_rad, now_s)

    def _apply_activity(self, stamp_ns: int, command: np.ndarray, now_s: float,
                        measurement: ControllerInput) -> np.ndarray:
        if self._activity is Activity.ENABLED:
            return command
        if self._activity is Activity.STOPPING:
            elapsed_s = (stamp_ns - self._stop_started_ns) * 1e-9
            remaining = max(0.0, 1.0 - elapsed_s / self._stop_ramp_s)
            if remaining > 0.0:
                return self._stop_from_a * remaining
            self._activity = Activity.DISABLED
            self.get_logger().info('stopped: current ramped to zero, controller disabled')
        # Disabled: follow the measured state so that enabling starts without a jump.
        self._restart(now_s, measurement)
        return np.zeros_like(command)

    def _publish(self, stamp_ns: int, command: np.ndarray) -> None:
        msg = self._command_msg
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.effort = command.tolist()
        self._command_pub.publish(msg)
        status = self._status
        if status is not None:
            state_msg = self._state_msg
            state_msg.header.stamp = msg.header.stamp
            state_msg.position = pack_state(
                status.mode, status.target_rad, status.target_velocity_rad_s,
                status.desired_torque_nm, status.surface, command).tolist()
            self._state_pub.publish(state_msg)

    # --- services ---------------------------------------------------------------------------

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        if request.data:
            if self._activity is not Activity.ENABLED and self._last_stamp_ns is not None:
                self._last_state_wall_s = 0.0  # forces a restart from the measured state
            self._activity = Activity.ENABLED
            response.message = 'enabled: starting from the measured state'
        else:
            self._activity = Activity.DISABLED
            response.message = 'disabled: commanding 0 A'
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        if self._activity is Activity.ENABLED:
            self._activity = Activity.STOPPING
            self._stop_started_ns = self._last_stamp_ns or 0
            self._stop_from_a = self._command_a.copy()
            response.message = f'stopping: ramping the current to zero in {self._stop_ramp_s} s'
        else:
            response.message = 'already stopped or disabled'
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- diagnostics ------------------------------------------------------------------------

    def _roll_rates(self) -> None:
        self._cycles.roll()

    def _collect_diagnostics(self) -> list[Any]:
        stale = (self._last_stamp_ns is None
                 or time.monotonic() - self._last_state_wall_s > self._state_timeout_s)
        level = OK
        message = f'{self._activity.name.lower()}, {self._cycles.rate_hz:.0f} Hz'
        if stale:
            level, message = WARN, 'no hand state: not commanding'
        values: list[tuple[str, Any]] = [
            ('rate_hz', self._cycles.rate_hz), ('cycles', self._cycles.total),
            ('late_cycles', self._late_cycles), ('state_gaps', self._gaps),
            ('activity', self._activity.name.lower()),
        ]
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


def _plain(value: Any) -> object:
    if isinstance(value, list | tuple) or type(value).__name__ == 'array':
        values = list(value)
        return tuple(float(v) for v in values) if len(values) == 2 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values) else values
    return value


def main(args: Sequence[str] | None = None) -> int:
    """Run the node (``--help`` for usage; ROS arguments after ``--ros-args``)."""
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog='joint_controller',
        description=('Parallel torque/position controller (sliding mode position control, '
                     'impedance torque control, parallel observer) for the joints in the '
                     '"joints" parameter. Subscribes /hand/joint_states, /hand/motor_states, '
                     '/hand/reference; publishes /hand/motor_current_command and '
                     '/hand/controller/state; services ~/enable, ~/stop.'),
        epilog=('ROS arguments: --ros-args --params-file config/joint_controller.yaml '
                '-r __node:=index_controller -p "joints:=[index_abd,index_mcp,index_pip]"'),
    )
    parser.parse_args(strip_ros_args(argv[1:]))
    return run_node(JointControllerNode, argv, events_executor=True)


if __name__ == '__main__':
    sys.exit(main())
