"""``hand_sim``: the simulated DLR hand as a ROS 2 node.

Steps the ROS-free plant (:mod:`dlr_hand_sim.plant`) for every joint and wires it to topics:

* publishes ``/hand/joint_states`` and ``/hand/motor_states`` (sensor_msgs/JointState) each
  period, ``/clock`` in lockstep, ``/diagnostics`` at about 2 Hz;
* subscribes ``/hand/motor_current_command`` (JointState, effort = current [A]), merged by
  joint name from any number of controllers;
* serves ``~/reset`` (std_srvs/Trigger); every plant parameter is a ROS parameter
  (``plant.*``), the environment ones changeable at runtime.

The decisions (merging, rejection, watchdog, lockstep) live in :mod:`dlr_hand_sim.sim_core`;
docs/interfaces.md describes every topic, parameter and the lockstep protocol.

Run: ``hand_sim --ros-args --params-file config/hand_sim.yaml [-p sim_mode:=lockstep]``.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import time
from dataclasses import fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from dlr_hand_control.joint_state_cdr import CdrError, JointStateDecoder
from dlr_hand_control.ros_common import (
    DEFAULT_QOS,
    OK,
    STATE_QOS,
    WARN,
    DiagnosticsPublisher,
    RateCounter,
    add_executor_argument,
    add_realtime_priority_argument,
    diagnostic_status,
    run_node,
    set_realtime_priority,
    steady_clock,
    strip_ros_args,
)
from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant import PARAM_SPECS, EnvironmentParams, HandPlant, build_plant_params
from dlr_hand_sim.plant.compiled import CompiledPlant, make_plant
from dlr_hand_sim.plant.joints import DIP_DRIVERS, DIP_NAMES, JOINT_NAMES
from dlr_hand_sim.sim_core import (
    CdrLayout,
    CommandLatency,
    CommandTable,
    LockstepGate,
    LoopStats,
    RejectReason,
    SimConfig,
    SimMode,
    StatePacker,
    contact_mask,
    locate_joint_state_layout,
    node_params,
    sim_config_from_parameters,
    state_names,
    validate_command_timeout,
    validate_initial_positions,
    validate_lockstep_timeout,
    validate_republish_period,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

    from diagnostic_msgs.msg import DiagnosticStatus

    from dlr_hand_control.joint_state_cdr import DecodedJointState
    from dlr_hand_sim.plant import Measurement

NODE_NAME = 'hand_sim'
JOINT_STATES_TOPIC = '/hand/joint_states'
MOTOR_STATES_TOPIC = '/hand/motor_states'
COMMAND_TOPIC = '/hand/motor_current_command'
CLOCK_TOPIC = '/clock'
ENVIRONMENT_FIELDS: tuple[str, ...] = tuple(field.name for field in fields(EnvironmentParams))
#: Parameters every rclpy node may receive without declaring them.
_STANDARD_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
_REJECT_LOG_PERIOD_NS = 1_000_000_000
_LOCKSTEP_HOUSEKEEPING_S = 0.01


def plant_parameter_name(key: str) -> str:
    """ROS parameter name of a plant key, e.g. ``plant.motor.current_limit_a``."""
    return f'plant.{key}'


def joint_environment_parameter(joint: str, field: str) -> str:
    """ROS parameter name of a per-joint environment override."""
    return f'plant.joints.{joint}.environment.{field}'


def _range_text(minimum: float, maximum: float) -> str:
    return f'[{minimum:g}, {maximum:g}]'


def _is_nan(value: object) -> bool:
    return isinstance(value, float) and math.isnan(value)


class HandSimNode(Node):
    """The plant node; see the module docstring and docs/interfaces.md."""

    def __init__(self, node_name: str = NODE_NAME) -> None:
        super().__init__(node_name)
        self._config, plant_flat = self._declare_parameters()
        config = self._config
        try:
            params = build_plant_params(plant_flat, config.joint_names)
        except ConfigError as err:
            msg = f'{self.get_name()}: plant parameters: {err}'
            raise ConfigError(msg) from err
        self._plant = self._make_plant(HandPlant(params))
        self._plant_flat = plant_flat
        self._lockstep = config.sim_mode is SimMode.LOCKSTEP
        self._state = self._initial_state()
        self._last_measurement = self._plant.measure(self._state)
        # Lockstep has its own watchdog (LockstepGate.overdue); the table's never fires there.
        self._commands = CommandTable(config.joint_names, timeout_ns=(
            2**62 if self._lockstep else config.command_timeout_ns))
        expected = np.isin(np.array(config.joint_names), np.array(config.lockstep_joints,
                                                                  dtype=object))
        self._gate = LockstepGate(len(config.joint_names), expected)
        self._stats = LoopStats(config.period_ns)
        self._latency = CommandLatency()
        self._rate = RateCounter()
        self._diag_snapshot = (0, 0, 0)  # steps, late steps, rejected at the last report
        self._last_reject_log_ns = 0
        self._watchdog_log: dict[str, tuple[int, int]] = {}  # kind: last log [ns], unlogged
        self._rejects_since_log = 0
        self._last_publish_wall_ns = -1
        self._republished = 0  # lockstep states sent again with the same stamp
        self._last_stamp_ns = 0
        self._steady = steady_clock()

        self._build_messages()
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, STATE_QOS)
        self._motor_pub = self.create_publisher(JointState, MOTOR_STATES_TOPIC, STATE_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, CLOCK_TOPIC, DEFAULT_QOS)
                           if self._lockstep else None)
        # Depth 10, not 1: several controllers publish on this topic, and with KEEP_LAST 1 one
        # controller's sample could replace another's before the executor takes it.
        # Raw: decoding the CDR bytes ourselves (layout cached per sender) is several times
        # cheaper than rclpy building a Python message for every command.
        self._decoder = JointStateDecoder()
        self._command_sub = self.create_subscription(
            JointState, COMMAND_TOPIC, self._on_command, STATE_QOS, raw=True)
        self._reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diagnostics = DiagnosticsPublisher(
            self, self._collect_diagnostics, rate_hz=config.diagnostics_rate_hz,
            clock=self._steady,
            # Lockstep: stamped with the simulation time this node publishes on /clock. It does
            # not subscribe to its own /clock (use_sim_time): that was one more message taken
            # per step, for nothing but this stamp.
            stamp_ns=(lambda: self._state.time_ns) if self._lockstep else None)
        if self._lockstep:
            self._timer = self.create_timer(_LOCKSTEP_HOUSEKEEPING_S, self._on_lockstep_timer,
                                            clock=self._steady)
        else:
            self._timer = self.create_timer(config.period_s, self._on_step_timer,
                                            clock=self._steady)
        self._log_start()

    def _make_plant(self, plant: HandPlant) -> HandPlant | CompiledPlant:
        """The plant per ``engine``: compiled kernels where they can run, loaded now."""
        try:
            chosen, reason = make_plant(plant, self._config.engine)
        except ValueError as err:
            msg = f'{self.get_name()}: parameter engine: {err}'
            raise ConfigError(msg) from err
        if isinstance(chosen, CompiledPlant):
            seconds = chosen.warm_up()
            if seconds > 0.5:
                self.get_logger().info(f'compiled the plant kernels in {seconds:.1f} s (once '
                                       'per install; cached for the next start)')
        elif self._config.engine == 'auto':
            self.get_logger().info(f'reference (numpy) plant: {reason}')
        return chosen

    def _engine_label(self) -> str:
        return 'compiled' if isinstance(self._plant, CompiledPlant) else 'reference (numpy)'

    # ----------------------------------------------------------------------------- parameters
    def _declare_parameters(self) -> tuple[SimConfig, dict[str, object]]:
        """Declare every parameter, check the overrides, return the config and plant values."""
        joints_param = self.declare_parameter(
            'joints', list(JOINT_NAMES), self._descriptor(
                '[names] actuated joints to simulate, in array order (default: all 12)'))
        joints = sim_config_from_parameters({'joints': joints_param.value}).joint_names
        declarations: list[tuple[str, Any, ParameterDescriptor]] = []
        for param in node_params(joints)[1:]:
            declarations.append((param.name, param.default, self._descriptor(
                f'[{param.unit}] {param.description}', read_only=param.read_only)))
        for spec in PARAM_SPECS:
            runtime = spec.key.startswith('environment.')
            default: float | int = int(spec.default) if spec.integer else spec.default
            declarations.append((plant_parameter_name(spec.key), default, self._descriptor(
                f'[{spec.unit}] range {_range_text(spec.minimum, spec.maximum)}; '
                f'{spec.source}' + ('; changeable at runtime' if runtime else ''),
                read_only=not runtime)))
        env_specs = {spec.key.removeprefix('environment.'): spec for spec in PARAM_SPECS
                     if spec.key.startswith('environment.')}
        for joint in joints:
            for field in ENVIRONMENT_FIELDS:
                spec = env_specs[field]
                declarations.append((joint_environment_parameter(joint, field), math.nan,
                                     self._descriptor(
                    f'[{spec.unit}] override of plant.environment.{field} for {joint}, '
                    f'range {_range_text(spec.minimum, spec.maximum)}; NaN = use the '
                    'plant.environment value; changeable at runtime', read_only=False)))
        declared = {name for name, _, _ in declarations} | {'joints'}
        overrides: dict[str, Parameter] = dict(getattr(self, '_parameter_overrides', {}))
        # Other per-joint plant overrides (limits, motor, ...) exist only when a params file or
        # -p sets them; they are checked by the plant's validation below.
        for name, parameter in sorted(overrides.items()):
            if name in declared or not name.startswith('plant.joints.'):
                continue
            declarations.append((name, parameter.value, self._descriptor(
                '[SI] per-joint plant override from the params file', read_only=True)))
            declared.add(name)
        unknown = sorted(name for name in overrides if name not in declared
                         and name not in _STANDARD_PARAMETERS
                         and not name.startswith('qos_overrides.'))
        if unknown:
            msg = (f'{self.get_name()}: unknown parameter {unknown[0]!r}'
                   + (f' (and {len(unknown) - 1} more)' if len(unknown) > 1 else '')
                   + '; see docs/interfaces.md for the parameters of hand_sim')
            raise ConfigError(msg)
        self.declare_parameters('', declarations)
        values = {name: self.get_parameter(name).value for name in declared}
        config = sim_config_from_parameters(values)
        plant_flat = {name: value for name, value in values.items()
                      if name.startswith('plant.') and not _is_nan(value)}
        return config, plant_flat

    @staticmethod
    def _descriptor(description: str, *, read_only: bool = True) -> ParameterDescriptor:
        # Dynamic typing so that `-p publish_rate:=500` (an integer) works; the node validates
        # every value itself and names the parameter and the rule on a bad one.
        return ParameterDescriptor(description=description, read_only=read_only,
                                   dynamic_typing=True)

    def _on_set_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """Validate runtime changes; apply them all or none (the reason says why)."""
        plant_flat = dict(self._plant_flat)
        environment_changed = []
        updates: dict[str, Any] = {}
        try:
            for parameter in parameters:
                name, value = parameter.name, parameter.value
                if name.startswith('plant.') and '.environment.' in f'.{name}':
                    if name.startswith('plant.joints.') and _is_nan(value):
                        plant_flat.pop(name, None)
                    else:
                        plant_flat[name] = value
                    environment_changed.append(f'{name}={value!r}')
                elif name == 'command_timeout':
                    updates['command_timeout'] = validate_command_timeout(value)
                elif name == 'lockstep_timeout':
                    updates['lockstep_timeout'] = validate_lockstep_timeout(value)
                elif name == 'lockstep_republish_period':
                    updates['lockstep_republish_period'] = validate_republish_period(value)
                elif name == 'initial_positions':
                    updates['initial_positions'] = validate_initial_positions(
                        list(value), len(self._config.joint_names))
            plant = self._plant
            if environment_changed:
                params = build_plant_params(plant_flat, self._config.joint_names)
                plant = self._plant.with_environment(**{
                    field: getattr(params.environment, field) for field in ENVIRONMENT_FIELDS})
        except (ConfigError, TypeError) as err:
            self.get_logger().warning(f'parameter change rejected: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        if environment_changed:
            self._plant = plant
            self._plant_flat = plant_flat
            self.get_logger().info(f'environment changed: {", ".join(environment_changed)}')
        self._apply_updates(updates)
        return SetParametersResult(successful=True)

    def _apply_updates(self, updates: dict[str, Any]) -> None:
        config = self._config
        if 'command_timeout' in updates:
            config = replace(config, command_timeout_ns=updates['command_timeout'])
            if not self._lockstep:
                self._commands.timeout_ns = config.command_timeout_ns
        if 'lockstep_timeout' in updates:
            config = replace(config, lockstep_timeout_ns=updates['lockstep_timeout'])
        if 'lockstep_republish_period' in updates:
            config = replace(config, republish_period_ns=updates['lockstep_republish_period'])
        if 'initial_positions' in updates:
            config = replace(config, initial_positions_rad=updates['initial_positions'])
        self._config = config

    # -------------------------------------------------------------------------------- messages
    def _build_messages(self) -> None:
        """Preallocate the published messages; the packer overwrites their arrays in place.

        The states are published as serialized CDR bytes written in place (see
        :func:`~dlr_hand_sim.sim_core.locate_joint_state_layout`), checked once at start by a
        round trip through rclpy's deserializer.
        """
        names = list(self._config.joint_names)
        dips = [dip for dip, driver in zip(DIP_NAMES, DIP_DRIVERS, strict=True)
                if driver in names]
        self._joint_raw = _RawJointState.build(state_names(names, dips))
        self._motor_raw = _RawJointState.build(names)
        self._clock_raw = bytearray(serialize_message(ClockMsg()))
        joint, motor = self._joint_raw, self._motor_raw
        self._packer = StatePacker(
            len(names), len(dips), joint_position=joint.position, joint_velocity=joint.velocity,
            joint_effort=joint.effort, motor_position=motor.position,
            motor_velocity=motor.velocity, motor_effort=motor.effort)

    def _publish(self, measurement: Measurement, stamp_ns: int | None) -> None:
        """Publish one state (and ``/clock`` in lockstep) stamped ``stamp_ns``.

        ``None``: the node clock once the messages are filled, just before they are sent
        (realtime: a state's stamp is when it is published).
        """
        self._packer.pack(measurement)
        if stamp_ns is None:
            stamp_ns = self.get_clock().now().nanoseconds
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if self._clock_pub is not None:
            _STAMP.pack_into(self._clock_raw, 4, sec, nanosec)
            self._clock_pub.publish(bytes(self._clock_raw))
        self._joint_pub.publish(self._joint_raw.serialized(sec, nanosec))
        self._motor_pub.publish(self._motor_raw.serialized(sec, nanosec))
        self._last_measurement = measurement
        self._last_stamp_ns = stamp_ns
        self._last_publish_wall_ns = time.monotonic_ns()

    # ------------------------------------------------------------------------------ callbacks
    def _on_command(self, blob: bytes) -> None:
        now_ns = time.monotonic_ns()
        # Same clock as the realtime state stamps (the ROS system clock), for the latency.
        receipt_ns = time.time_ns()
        commands = self._commands
        try:
            msg = self._decoder.decode(blob)
        except CdrError as err:
            self._log_reject(commands.reject(RejectReason.MALFORMED), None, now_ns, str(err))
            return
        result = commands.submit(
            msg.names, msg.effort, msg.stamp_ns, now_ns,
            expected_stamp_ns=self._gate.state_stamp_ns if self._lockstep else None,
            latest_stamp_ns=None if self._lockstep else self._last_stamp_ns)
        if isinstance(result, RejectReason):
            self._log_reject(result, msg, now_ns)
            return
        if commands.recovered:
            self._log_recovered()
        if self._lockstep:
            self._gate.mark(result)
            if self._gate.ready(commands.active) and self._clock_readers_ready():
                self._lockstep_step()
        elif msg.stamp_ns:
            self._latency.record(receipt_ns - msg.stamp_ns)

    def _on_step_timer(self) -> None:
        """Realtime: one period with the held commands, then publish the new state."""
        start_ns = time.monotonic_ns()
        stats = self._stats
        stats.tick(start_ns)
        commands = self._commands
        expired = commands.expire(start_ns)
        if expired.size:
            self._log_timeout(expired)
        stats.check_answers(commands, self._last_stamp_ns)
        self._state, measurement = self._plant.step(self._state, commands.current_a,
                                                    self._config.period_s)
        self._publish(measurement, None)
        self._rate.tick()
        stats.cost(time.monotonic_ns() - start_ns)

    def _lockstep_step(self) -> None:
        start_ns = time.monotonic_ns()
        self._stats.steps += 1
        self._state, measurement = self._plant.step(self._state, self._commands.current_a,
                                                    self._config.period_s)
        stamp_ns = self._state.time_ns
        self._publish(measurement, stamp_ns)
        self._gate.advance(stamp_ns, self._last_publish_wall_ns)
        self._rate.tick()
        self._stats.cost(time.monotonic_ns() - start_ns)

    def _on_lockstep_timer(self) -> None:
        """Lockstep housekeeping on wall time: watchdog, start-up and re-publishing."""
        now_ns = time.monotonic_ns()
        commands, gate = self._commands, self._gate
        overdue = gate.overdue(commands.active, now_ns, self._config.lockstep_timeout_ns)
        if overdue.size:
            commands.drop(overdue)
            self._log_timeout(overdue)
            if gate.ready(commands.active) and self._clock_readers_ready():
                self._lockstep_step()
                return
        if not gate.started and gate.ready(commands.active) and self._clock_readers_ready():
            self._lockstep_step()  # the answers were in; the last /clock reader just matched
            return
        if (self._last_publish_wall_ns < 0
                or now_ns - self._last_publish_wall_ns >= self._config.republish_period_ns):
            # Same stamp again: a controller that already answered it sees a repeat.
            if self._last_publish_wall_ns >= 0:
                self._republished += 1
            self._publish(self._last_measurement, gate.state_stamp_ns)
            gate.published(self._last_publish_wall_ns)

    def _clock_readers_ready(self) -> bool:
        """Lockstep start: whether ``lockstep_clock_subscribers`` readers matched /clock.

        Simulation time stands still until then: nodes on simulation time that connect while
        the loop already takes the CPU were seen never to get /clock (the glove bridge then
        rejected every frame as ahead of its clock).
        """
        wanted = self._config.lockstep_clock_subscribers
        if self._gate.started or wanted == 0 or self._clock_pub is None:
            return True
        matched = self._clock_pub.get_subscription_count()
        if matched < wanted:
            self.get_logger().info(
                f'lockstep: waiting for {wanted} /clock reader(s) before the first step '
                f'({matched} matched)', throttle_duration_sec=2.0)
            return False
        return True

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        """``~/reset``: back to the initial state; simulation time goes on."""
        del request
        state = self._initial_state()
        if self._lockstep:
            # A new stamp one period on, so controllers see a new state to answer.
            time_ns = self._state.time_ns + self._config.period_ns
        else:
            time_ns = self._state.time_ns
        self._state = replace(state, time_ns=time_ns, step_count=self._state.step_count)
        self._commands.reset()
        measurement = self._plant.measure(self._state)
        if self._lockstep:
            self._publish(measurement, time_ns)
            self._gate.restart(time_ns, self._last_publish_wall_ns)
        else:
            self._last_measurement = measurement
        text = (f'reset to the initial state at simulation time {time_ns / 1e9:.3f} s; '
                'commands cleared')
        self.get_logger().info(text)
        response.success = True
        response.message = text
        return response

    def _initial_state(self) -> Any:
        return self._plant.initial_state(np.array(self._config.initial_positions_rad))

    # -------------------------------------------------------------------------------- logging
    def _log_start(self) -> None:
        config = self._config
        env = self._plant.params.environment
        obstacles = [
            f'{name} [{math.degrees(low):.1f}°, {math.degrees(high):.1f}°]'
            for name, low, high in zip(config.joint_names, env.lower_obstacle_rad,
                                       env.upper_obstacle_rad, strict=True)
            if math.isfinite(low) or math.isfinite(high)]
        mode = (f'lockstep (one {config.period_s * 1e3:g} ms period per complete command set, '
                f'waiting for {len(config.lockstep_joints)} joints)' if self._lockstep
                else f'realtime at {config.publish_rate_hz:g} Hz')
        timeout_ns = config.lockstep_timeout_ns if self._lockstep else config.command_timeout_ns
        self.get_logger().info(
            f'{len(config.joint_names)} joints, {mode}, command timeout {timeout_ns / 1e6:g} ms, '
            f'{self._plant.params.substeps} substeps, {self._engine_label()} plant; obstacles: '
            f'{", ".join(obstacles) if obstacles else "none"}')

    def _log_reject(self, reason: RejectReason, msg: DecodedJointState | None, now_ns: int,
                    error: str = '') -> None:
        self._rejects_since_log += 1
        if now_ns - self._last_reject_log_ns < _REJECT_LOG_PERIOD_NS:
            return
        names = list(msg.names) if msg is not None else []
        if error:
            detail = f': {error}'
        elif msg is None:
            detail = ''
        elif reason is RejectReason.UNKNOWN_JOINT:
            detail = f': {[n for n in names if n not in self._config.joint_names]}'
        elif reason is RejectReason.LENGTH_MISMATCH:
            detail = f': {len(names)} names, {len(msg.effort)} efforts'
        elif reason in (RejectReason.STALE_STAMP, RejectReason.FUTURE_STAMP):
            detail = (f': stamp {msg.stamp_ns / 1e9:.9f}, latest state '
                      f'{self._last_stamp_ns / 1e9:.9f}')
        else:
            detail = ''
        total = sum(self._commands.rejected)
        self.get_logger().warning(
            f'rejected {COMMAND_TOPIC} ({reason.label}{detail}); '
            f'{self._rejects_since_log} in the last second, {total} in total')
        self._last_reject_log_ns = now_ns
        self._rejects_since_log = 0

    def _watchdog_timeout_ns(self) -> int:
        config = self._config
        return config.lockstep_timeout_ns if self._lockstep else config.command_timeout_ns

    def _log_timeout(self, indices: Any) -> None:
        timeout_ms = self._watchdog_timeout_ns() / 1e6
        what = 'no answer to the latest state' if self._lockstep else 'no command'
        self._log_watchdog('timeout', f'watchdog: {what} for {timeout_ms:g} ms for '
                           f'{", ".join(self._commands.names_of(indices))}: 0 A applied')

    def _log_recovered(self) -> None:
        self._log_watchdog('back', 'watchdog: commands are back for '
                           f'{", ".join(self._commands.recovered)}')
        self._commands.recovered.clear()

    def _log_watchdog(self, kind: str, text: str) -> None:
        """Watchdog events, at most about one line per second and kind when a controller flaps."""
        now_ns = time.monotonic_ns()
        last_ns, unlogged = self._watchdog_log.get(kind, (0, 0))
        if now_ns - last_ns < _REJECT_LOG_PERIOD_NS:
            self._watchdog_log[kind] = (last_ns, unlogged + 1)
            return
        if unlogged:
            text += f' ({unlogged} more such events in the last second)'
        # One call site per severity: rclpy's logger refuses a severity change at a call site.
        if kind == 'timeout':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        self._watchdog_log[kind] = (now_ns, 0)

    # ---------------------------------------------------------------------------- diagnostics
    def _collect_diagnostics(self) -> list[DiagnosticStatus]:
        name = self.get_name()
        stats, commands, config = self._stats, self._commands, self._config
        rate_hz = self._rate.roll()
        mean_cost_us = stats.window_mean_cost_ns() / 1e3
        steps0, late0, rejected0 = self._diag_snapshot
        window_steps = stats.steps - steps0
        window_late = stats.late_steps - late0
        rejected_total = sum(commands.rejected)
        self._diag_snapshot = (stats.steps, stats.late_steps, rejected_total)
        sim_time_s = self._state.time_ns / 1e9
        values: list[tuple[str, Any]] = [
            ('sim_mode', config.sim_mode.label),
            ('engine', self._engine_label()),
            ('step_rate_hz', rate_hz),
            ('target_rate_hz', config.publish_rate_hz),
            ('real_time_factor', rate_hz * config.period_s),
            ('steps', stats.steps),
            ('sim_time_s', sim_time_s),
            ('step_cost_mean_us', mean_cost_us),
            ('step_cost_max_us', stats.step_cost_max_ns / 1e3),
        ]
        level = OK
        if self._lockstep:
            missing = commands.names_of(self._gate.missing(commands.active))
            waiting = not self._gate.started or (missing and rate_hz == 0.0)
            values += [('lockstep_started', self._gate.started),
                       ('lockstep_waiting_for', ' '.join(missing)),
                       ('lockstep_republished', self._republished)]
            if waiting and missing:
                level = WARN
                message = f'lockstep waiting for commands of: {", ".join(missing)}'
            elif not commands.active.any():
                level = WARN
                message = 'lockstep stalled: no joint is commanded'
            else:
                message = f'lockstep, {rate_hz:.0f} steps/s ({rate_hz * config.period_s:.2f}× ' \
                          'real time)'
        else:
            window_fraction = window_late / window_steps if window_steps else 0.0
            values += [('late_steps', stats.late_steps), ('late_fraction', stats.late_fraction),
                       ('late_fraction_window', window_fraction),
                       ('missed_periods', stats.missed_periods),
                       ('max_interval_ms', stats.max_interval_ns / 1e6),
                       ('late_command_steps', stats.late_command_steps),
                       ('command_latency_count', self._latency.samples),
                       ('command_latency_histogram', self._latency.encode())]
            message = (f'realtime, {rate_hz:.1f} Hz of {config.publish_rate_hz:g} Hz, '
                       f'{100 * window_fraction:.2f} % late steps')
            if window_fraction > 0.05:
                level = WARN
        statuses = [diagnostic_status(f'{name}: simulation', level, message, values)]

        new_rejects = rejected_total - rejected0
        reject_values = [(f'rejected_{label}', count)
                         for label, count in commands.rejected_by_reason().items()]
        reject_text = ', '.join(f'{label} {count}' for label, count in
                                commands.rejected_by_reason().items() if count)
        statuses.append(diagnostic_status(
            f'{name}: commands', WARN if new_rejects else OK,
            f'{commands.accepted} accepted, {rejected_total} rejected'
            + (f' ({reject_text})' if reject_text else ''),
            [('accepted', commands.accepted), ('rejected', rejected_total),
             ('rejected_recently', new_rejects), *reject_values]))

        timed_out = commands.names_of(commands.timed_out)
        timeout_s = self._watchdog_timeout_ns() / 1e9
        if timed_out:
            watchdog = diagnostic_status(
                f'{name}: watchdog', WARN,
                f'no command within {timeout_s:g} s, 0 A applied: {", ".join(timed_out)}',
                [('timeout_s', timeout_s), ('timed_out', ' '.join(timed_out)),
                 *self._joint_command_states()])
        else:
            active = int(commands.active.sum())
            watchdog = diagnostic_status(
                f'{name}: watchdog', OK,
                f'{active} joints commanded, none timed out' if active
                else 'no joint commanded yet (0 A)',
                [('timeout_s', timeout_s), ('timed_out', ''), *self._joint_command_states()])
        statuses.append(watchdog)

        measurement = self._last_measurement
        contact = contact_mask(measurement)
        touching = commands.names_of(contact)
        contact_values: list[tuple[str, Any]] = []
        for index, joint in enumerate(config.joint_names):
            contact_values += [
                (f'{joint}.contact', bool(contact[index])),
                (f'{joint}.joint_torque_nm', float(measurement.joint_torque_nm[index])),
                (f'{joint}.environment_torque_nm',
                 float(measurement.environment_torque_nm[index]))]
        statuses.append(diagnostic_status(
            f'{name}: contact', OK,
            f'in contact: {", ".join(touching)}' if touching else 'no contact', contact_values))
        return statuses

    def _joint_command_states(self) -> list[tuple[str, str]]:
        commands = self._commands
        out = []
        for index, joint in enumerate(self._config.joint_names):
            if commands.active[index]:
                state = 'active'
            elif commands.commanded[index]:
                state = 'timed_out'
            else:
                state = 'never'
            out.append((f'{joint}.command', state))
        return out


_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time in little-endian CDR


class _RawJointState:
    """A serialized JointState whose stamp and arrays are overwritten in place each period."""

    def __init__(self, blob: bytes, layout: CdrLayout) -> None:
        self.buffer = bytearray(blob)
        self.layout = layout
        view = memoryview(self.buffer)
        size = 8 * layout.length
        self.position = view[layout.position_offset:layout.position_offset + size]
        self.velocity = view[layout.velocity_offset:layout.velocity_offset + size]
        self.effort = view[layout.effort_offset:layout.effort_offset + size]

    @classmethod
    def build(cls, names: list[str]) -> _RawJointState:
        """Serialize a JointState for ``names`` with sentinels, locate them, and verify."""
        count = len(names)
        sentinel = [math.pi * 1e200 * (index + 1) for index in range(3 * count)]
        msg = JointState()
        msg.name = names
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0x1234_5678, 0x2468_ACE0
        msg.position = sentinel[:count]
        msg.velocity = sentinel[count:2 * count]
        msg.effort = sentinel[2 * count:]
        layout = locate_joint_state_layout(
            serialize_message(msg), sec=0x1234_5678, nanosec=0x2468_ACE0,
            position=sentinel[:count], velocity=sentinel[count:2 * count],
            effort=sentinel[2 * count:])
        raw = cls(serialize_message(msg), layout)
        # Round trip through the real deserializer: the layout must give back what we write.
        probe = np.arange(3 * count, dtype=np.float64) + 0.5
        np.frombuffer(raw.position, np.float64)[:] = probe[:count]
        np.frombuffer(raw.velocity, np.float64)[:] = probe[count:2 * count]
        np.frombuffer(raw.effort, np.float64)[:] = probe[2 * count:]
        back = deserialize_message(raw.serialized(7, 8), JointState)
        if (list(back.name) != names or (back.header.stamp.sec, back.header.stamp.nanosec)
                != (7, 8) or list(back.position) + list(back.velocity) + list(back.effort)
                != probe.tolist()):
            msg_text = 'serialized JointState layout did not round-trip'
            raise RuntimeError(msg_text)
        return raw

    def serialized(self, sec: int, nanosec: int) -> bytes:
        """The message bytes with this stamp."""
        _STAMP.pack_into(self.buffer, self.layout.stamp_offset, sec, nanosec)
        return bytes(self.buffer)


def build_arg_parser() -> argparse.ArgumentParser:
    """Command-line options that are not ROS arguments."""
    parser = argparse.ArgumentParser(
        prog='hand_sim',
        description=('Simulated DLR hand: steps the joint plant and publishes /hand/joint_states '
                     'and /hand/motor_states; takes /hand/motor_current_command. ROS '
                     'parameters (see docs/interfaces.md) follow --ros-args, e.g. '
                     '--ros-args --params-file config/hand_sim.yaml -p sim_mode:=lockstep.'),
    )
    add_executor_argument(parser)
    add_realtime_priority_argument(parser, 'keeps the 1 kHz timer on time on a loaded machine')
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``hand_sim`` executable."""
    argv = list(sys.argv if args is None else args)
    options = build_arg_parser().parse_args(strip_ros_args(argv)[1:])
    note = set_realtime_priority(NODE_NAME, options.realtime_priority)
    if note:
        print(note, file=sys.stderr, flush=True)
    return run_node(HandSimNode, argv, events_executor=options.executor == 'events')


if __name__ == '__main__':
    sys.exit(main())
