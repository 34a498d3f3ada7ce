"""``glove_bridge``: dataglove frames in, smooth physically trackable hand references out.

Subscribes ``/glove/joint_states`` (sensor_msgs/JointState, one value per glove sensor by name,
radians after the glove driver; STATE_QOS) and publishes ``/hand/reference``
(trajectory_msgs/JointTrajectory for the 12 actuated joints, one point with positions,
velocities, accelerations, optional effort = desired grasp torque [N·m], ``time_from_start`` =
the expected glove period; header.stamp = the glove frame's stamp; REFERENCE_QOS). All the
maths and the safety logic are in :mod:`dlr_hand_control.glove` (ROS-free); this node reads
parameters, wires topics, measures latency and reports ``/diagnostics``.

Run: ``glove_bridge --ros-args --params-file config/glove_bridge.yaml`` (or
``python -m dlr_hand_control.glove_bridge --ros-args ...``).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from dlr_hand_control.glove.bridge import (
    GRASP_JOINTS,
    BridgeConfig,
    BridgeState,
    GloveBridgeCore,
    Rejection,
    RejectReason,
)
from dlr_hand_control.glove.calibration import (
    Calibration,
    load_calibration,
    sensor_calibration_from_values,
)
from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.mapping import (
    DEFAULT_LIMITS_DEG,
    HandMapping,
    JointLimits,
    MappingRow,
    row_from_values,
)
from dlr_hand_control.glove.profile import DEFAULT_PROFILE, load_profile, resolve_config_path
from dlr_hand_control.glove.stats import LatencyWindow
from dlr_hand_control.joint_io import NameIndex, Rejected
from dlr_hand_control.joint_state_cdr import CdrError, JointStateDecoder
from dlr_hand_control.ros_common import (
    CONTROL_SUB_QOS,
    ERROR,
    OK,
    REFERENCE_QOS,
    STATE_QOS,
    WARN,
    DiagnosticsPublisher,
    RateCounter,
    add_executor_argument,
    diagnostic_status,
    ns_to_stamp,
    run_node,
    stamp_to_ns,
    strip_ros_args,
)
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    from dlr_hand_control.glove.bridge import Reference
    from dlr_hand_control.glove.profile import GloveProfile

NODE_NAME = 'glove_bridge'
GLOVE_TOPIC = '/glove/joint_states'
REFERENCE_TOPIC = '/hand/reference'
HAND_STATE_TOPIC = '/hand/joint_states'
#: Parameters every rclpy node may receive without declaring them.
BUILTIN_PARAMETERS = ('use_sim_time', 'start_type_description_service')

_DEFAULT_CONFIG = BridgeConfig()
#: Tunable parameters (runtime-changeable, validated by BridgeConfig) with their defaults.
RUNTIME_DEFAULTS: dict[str, Any] = {
    'expected_rate_hz': _DEFAULT_CONFIG.expected_rate_hz,
    'glove_timeout_s': _DEFAULT_CONFIG.glove_timeout_s,
    'filter_order': int(_DEFAULT_CONFIG.filter_order),
    'filter_cutoff_hz': _DEFAULT_CONFIG.filter_cutoff_hz,
    'filter_damping': _DEFAULT_CONFIG.filter_damping,
    'velocity_cutoff_hz': _DEFAULT_CONFIG.velocity_cutoff_hz,
    'max_joint_speed_rad_s': _DEFAULT_CONFIG.max_joint_speed_rad_s,
    'max_joint_accel_rad_s2': _DEFAULT_CONFIG.max_joint_accel_rad_s2,
    'deadband_rad': _DEFAULT_CONFIG.deadband_rad,
    'max_stamp_ahead_s': _DEFAULT_CONFIG.max_stamp_ahead_s,
    'effort_source': _DEFAULT_CONFIG.effort_source.name.lower(),
    'grasp_torque_nm': _DEFAULT_CONFIG.grasp_torque_nm,
    'grasp_torque_joints': list(GRASP_JOINTS),
}
#: Parameters read once at start.
STATIC_DEFAULTS: dict[str, Any] = {
    'profile_file': DEFAULT_PROFILE,
    'calibration_file': '',
    'start_from_hand_state': True,
    'hold_republish_s': 0.1,
    'log_throttle_s': 1.0,
    'diagnostics_rate_hz': 2.0,
    'joint_limits.abd_deg': list(DEFAULT_LIMITS_DEG['abd']),
    'joint_limits.mcp_deg': list(DEFAULT_LIMITS_DEG['mcp']),
    'joint_limits.pip_deg': list(DEFAULT_LIMITS_DEG['pip']),
    'joint_limits.margin_deg': 1.0,
}
_MAPPING_RE = re.compile(r'^mapping\.([a-z0-9_]+)\.([a-z0-9_]+)\.(sensors|weights|offset_rad)$')
_CALIBRATION_RE = re.compile(
    r'^calibration\.([a-z0-9_]+)\.([a-z0-9_]+)\.(gain|offset|table_raw|table)$')


def declare_parameters(
    node: Node, defaults: dict[str, Any], *, read_only: bool
) -> dict[str, Any]:
    """Declare parameters (dynamic typing: types are checked by our validators, which accept an
    integer where a float is meant) and return their values.

    Raises:
        GloveError: rclpy refused a value; the message names the parameter.
    """
    values: dict[str, Any] = {}
    for name, default in defaults.items():
        descriptor = ParameterDescriptor(dynamic_typing=True, read_only=read_only)
        try:
            values[name] = node.declare_parameter(name, default, descriptor).value
        except ParameterException as err:
            msg = f'parameter {name}: {err}'
            raise GloveError(msg) from err
    return values


def parameter_overrides(node: Node) -> dict[str, Any]:
    """Every parameter given to this node at start (params files and ``-p``), by name.

    rclpy (Jazzy) keeps them in ``Node._parameter_overrides`` and offers no public accessor;
    without them an unknown key in a params file would be ignored silently.
    """
    overrides = getattr(node, '_parameter_overrides', {})
    return {name: parameter.value for name, parameter in overrides.items()}


def reject_unknown_parameters(node: Node, known: Callable[[str], bool]) -> None:
    """Stop at start on a parameter the node does not know (a typo must not be ignored).

    Raises:
        GloveError: names the first unknown parameter.
    """
    for name in sorted(parameter_overrides(node)):
        if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.') or known(name):
            continue
        msg = (f'parameter {name}: not a parameter of {node.get_name()} (see '
               f'`{node.get_name()} --help`)')
        raise GloveError(msg)


def _float_list(name: str, value: Any) -> list[float]:
    if value is None:
        return []
    if not isinstance(value, list | tuple) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        msg = f'parameter {name}: must be a list of numbers (got {value!r})'
        raise GloveError(msg)
    return [float(v) for v in value]


def _number(name: str, value: Any, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            low <= float(value) <= high):
        msg = f'parameter {name}: must be a number in [{low:g}, {high:g}] (got {value!r})'
        raise GloveError(msg)
    return float(value)


def mapping_rows_from_parameters(
    overrides: dict[str, Any], profile: GloveProfile
) -> dict[str, MappingRow]:
    """The glove -> hand rows for ``profile``: the profile file's own mapping, overridden joint
    by joint by ``mapping.<profile>.<joint>.*`` parameters.

    Raises:
        GloveError: no mapping at all, or a malformed row (names the parameter).
    """
    rows: dict[str, MappingRow] = dict(profile.mapping_rows or {})
    given: dict[str, dict[str, Any]] = {}
    for name, value in overrides.items():
        match = _MAPPING_RE.match(name)
        if match and match.group(1) == profile.name:
            given.setdefault(match.group(2), {})[match.group(3)] = value
    for joint, items in given.items():
        prefix = f'mapping.{profile.name}.{joint}'
        sensors = items.get('sensors') or []
        weights = items.get('weights') or []
        if isinstance(weights, list | tuple):
            weights = [float(w) if isinstance(w, int) and not isinstance(w, bool) else w
                       for w in weights]
        try:
            rows[joint] = row_from_values(joint, list(sensors), list(weights),
                                          items.get('offset_rad', 0.0))
        except GloveError as err:
            msg = f'parameter {prefix}.{err}'
            raise GloveError(msg) from err
    if not rows:
        msg = (f'parameter mapping.{profile.name}: no glove -> hand mapping for glove profile '
               f'{profile.name!r}; give mapping.{profile.name}.<joint>.sensors/weights/'
               f'offset_rad parameters or a mapping: section in {profile.source}')
        raise GloveError(msg)
    return rows


def calibration_from_parameters(
    overrides: dict[str, Any], profile: GloveProfile, calibration_file: str
) -> tuple[Calibration, str]:
    """The calibration file (if any), overridden sensor by sensor by
    ``calibration.<profile>.<sensor>.*`` parameters; and a one-line description.

    Raises:
        GloveError: bad file or entry (names the file and line, or the parameter).
    """
    entries = {}
    described = []
    if calibration_file:
        path = resolve_config_path(calibration_file)
        entries.update(load_calibration(path, profile))
        described.append(f'{path} ({len(entries)} sensors)')
    given: dict[str, dict[str, Any]] = {}
    for name, value in overrides.items():
        match = _CALIBRATION_RE.match(name)
        if match and match.group(1) == profile.name:
            given.setdefault(match.group(2), {})[match.group(3)] = value
    for sensor, items in given.items():
        prefix = f'calibration.{profile.name}.{sensor}'
        if not profile.has_sensor(sensor):
            msg = f'parameter {prefix}: {sensor!r} is not a sensor of glove profile {profile.name}'
            raise GloveError(msg)
        try:
            entries[sensor] = sensor_calibration_from_values(sensor, items)
        except GloveError as err:
            msg = f'parameter {prefix}.{err}'
            raise GloveError(msg) from err
    if given:
        described.append(f'{len(given)} sensor(s) from parameters')
    return Calibration.from_sensors(profile, entries), ' + '.join(described) or 'none (identity)'


class GloveBridgeNode(Node):
    """The ``glove_bridge`` node (see the module docstring)."""

    def __init__(self, *, message_info: bool = True, **node_options: Any) -> None:
        """Args:
            message_info: take the glove frames with their DDS message info, for the
                ``latency_receipt_*`` figures. rclpy's EventsExecutor calls a subscription
                with the message only (a callback that wants the info fails there), so a
                bridge spun by it passes False and reports those figures as nan.
            node_options: passed to :class:`rclpy.node.Node` (e.g. ``context``, ``cli_args``).

        Raises:
            GloveError: a parameter or file is invalid (the message names it).
        """
        super().__init__(NODE_NAME, **node_options)
        runtime = declare_parameters(self, RUNTIME_DEFAULTS, read_only=False)
        static = declare_parameters(self, STATIC_DEFAULTS, read_only=True)
        overrides = parameter_overrides(self)
        reject_unknown_parameters(
            self, lambda name: (name in RUNTIME_DEFAULTS or name in STATIC_DEFAULTS
                                or bool(_MAPPING_RE.match(name) or _CALIBRATION_RE.match(name))))
        for name in sorted(overrides):
            if _MAPPING_RE.match(name) or _CALIBRATION_RE.match(name):
                declare_parameters(self, {name: overrides[name]}, read_only=True)

        profile_path = resolve_config_path(str(static['profile_file']))
        self.profile = load_profile(profile_path)
        calibration, calibration_text = calibration_from_parameters(
            overrides, self.profile, str(static['calibration_file'] or ''))
        rows = mapping_rows_from_parameters(overrides, self.profile)
        mapping = HandMapping.from_rows(
            rows, self.profile,
            where=lambda joint, item: f'parameter mapping.{self.profile.name}.{joint}'
                                      + (f'.{item}' if item else ''))
        limits = JointLimits.from_degrees(
            {kind: _float_list(f'joint_limits.{kind}_deg', static[f'joint_limits.{kind}_deg'])
             for kind in DEFAULT_LIMITS_DEG},
            margin_deg=_number('joint_limits.margin_deg', static['joint_limits.margin_deg'],
                               0.0, 10.0))
        try:
            config = BridgeConfig.from_values(**runtime)
        except GloveError as err:
            msg = f'parameter {err}'
            raise GloveError(msg) from err
        self.core = GloveBridgeCore(self.profile, calibration, mapping, limits, config)
        self._hold_republish_ns = round(
            _number('hold_republish_s', static['hold_republish_s'], 0.01, 10.0) * 1e9)
        self._throttle_s = _number('log_throttle_s', static['log_throttle_s'], 0.0, 3600.0)
        diagnostics_rate_hz = _number('diagnostics_rate_hz', static['diagnostics_rate_hz'],
                                      0.1, 100.0)
        if not isinstance(static['start_from_hand_state'], bool):
            msg = 'parameter start_from_hand_state: must be true or false'
            raise GloveError(msg)

        self._joint_names = list(JOINT_NAMES)
        self._hand_seen = np.zeros(len(JOINT_NAMES), dtype=bool)
        self._hand_positions = np.zeros(len(JOINT_NAMES))
        self._hand_index = NameIndex(JOINT_NAMES)
        # The glove timeout runs on the node's clock under use_sim_time (a lockstep hand that a
        # loaded machine slows down must not see a glove "lost" in wall time), else on the steady
        # clock, which no wall-clock adjustment can move.
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._timeout_clock = (self.get_clock() if self._sim_time
                               else Clock(clock_type=ClockType.STEADY_TIME))
        self._latency_callback = LatencyWindow()
        self._latency_receipt = LatencyWindow()
        self._latency_stamp = LatencyWindow()
        self._glove_rate = RateCounter()
        self._reference_rate = RateCounter()
        self._last_hold_publish_ns = 0
        self._hold_started_ns = 0
        self._rejected_at_last_report = 0
        self._previous_state = BridgeState.WAITING

        self._publisher = self.create_publisher(JointTrajectory, REFERENCE_TOPIC, REFERENCE_QOS)
        self._glove_sub = self.create_subscription(
            JointState, GLOVE_TOPIC, self._on_glove_with_info if message_info else self._on_glove,
            STATE_QOS)
        self._hand_sub = None
        if static['start_from_hand_state']:
            # Raw, read by the CDR decoder: 1 kHz of rclpy message conversions and a Python
            # loop over 16 names cost the bridge a fifth of a core, beside a lockstep loop
            # that already takes the rest (the glove path then fell behind in sim time).
            self._hand_decoder = JointStateDecoder()
            self._hand_sub = self.create_subscription(JointState, HAND_STATE_TOPIC,
                                                      self._on_hand_state, CONTROL_SUB_QOS,
                                                      raw=True)
        watchdog_s = min(0.02, config.glove_timeout_s / 4.0)
        self._watchdog = self.create_timer(watchdog_s, self._on_watchdog,
                                           clock=self._timeout_clock)
        self._diagnostics = DiagnosticsPublisher(self, self._collect_diagnostics,
                                                 rate_hz=diagnostics_rate_hz)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        mapped = int(np.count_nonzero(np.any(mapping.matrix != 0.0, axis=0)))
        self.get_logger().info(
            f'glove profile {self.profile.name} ({self.profile.size} sensors, {mapped} mapped '
            f'to {len(JOINT_NAMES)} joints) from {profile_path}; calibration: '
            f'{calibration_text}; filter order {int(config.filter_order)} at '
            f'{config.filter_cutoff_hz:g} Hz; limits {config.max_joint_speed_rad_s:g} rad/s, '
            f'{config.max_joint_accel_rad_s2:g} rad/s^2; timeout {config.glove_timeout_s:g} s; '
            f'{GLOVE_TOPIC} -> {REFERENCE_TOPIC}')

    # -- callbacks ------------------------------------------------------------------------

    def _timeout_now_ns(self) -> int:
        """Now on the clock of the glove timeout [ns] (sim time or steady, see __init__)."""
        if self._sim_time:
            return int(self.get_clock().now().nanoseconds)
        return time.monotonic_ns()

    def _on_glove_with_info(self, msg: JointState, info: dict[str, Any]) -> None:
        self._on_glove(msg, info.get('received_timestamp') if isinstance(info, dict) else None)

    def _on_glove(self, msg: JointState, received_ns: int | None = None) -> None:
        """One glove frame; ``received_ns``: its DDS receipt time [ns, system clock], if known."""
        entry_ns = time.monotonic_ns()
        timeout_ns = self._timeout_now_ns()
        clock_ns = self.get_clock().now().nanoseconds
        stamp_ns = stamp_to_ns(msg.header.stamp) or clock_ns
        result = self.core.process(
            msg.name, np.asarray(msg.position, dtype=float), stamp_ns=stamp_ns, now_ns=timeout_ns,
            clock_ns=clock_ns, velocity_len=len(msg.velocity), effort_len=len(msg.effort))
        if isinstance(result, Rejection):
            self.get_logger().warning(
                f'rejected glove frame ({result.reason.name.lower()}): {result.detail} '
                f'[{self.core.counters.rejected_total} rejected so far]',
                throttle_duration_sec=self._throttle_s)
            return
        self._publish(result)
        done_ns = time.monotonic_ns()
        self._latency_callback.add(done_ns - entry_ns)
        if received_ns:
            self._latency_receipt.add(time.time_ns() - int(received_ns))
        self._latency_stamp.add(self.get_clock().now().nanoseconds - result.stamp_ns)
        self._glove_rate.tick()
        if self._previous_state != BridgeState.STREAMING:
            self._log_resume(timeout_ns)
        if self._hand_sub is not None:
            self.destroy_subscription(self._hand_sub)
            self._hand_sub = None

    def _on_hand_state(self, blob: bytes) -> None:
        try:
            msg = self._hand_decoder.decode(blob)
        except CdrError:
            return  # not the bridge's to judge: hand_sim's state is for the controllers
        mapped = self._hand_index.map(msg.names)
        if isinstance(mapped, Rejected):  # unknown or duplicate names: not a hand state
            return
        target, source = mapped
        present = source < msg.position.size
        target, source = target[present], source[present]
        values = msg.position[source]
        finite = np.isfinite(values)
        self._hand_positions[target[finite]] = values[finite]
        self._hand_seen[target[finite]] = True
        if self._hand_seen.all():
            self.core.set_hand_state(self._hand_positions)

    def _on_watchdog(self) -> None:
        now_ns = self._timeout_now_ns()
        hold = self.core.tick(now_ns, self.get_clock().now().nanoseconds)
        if hold is None:
            return
        if self._previous_state == BridgeState.STREAMING:
            self._previous_state = BridgeState.HOLDING
            self._hold_started_ns = now_ns
            self.get_logger().warning(
                f'no valid glove frame for {self.core.config.glove_timeout_s:g} s: holding the '
                'last reference (velocity 0) until the glove returns')
        elif now_ns - self._last_hold_publish_ns < self._hold_republish_ns:
            return
        self._last_hold_publish_ns = now_ns
        self._publish(hold)

    def _log_resume(self, now_ns: int) -> None:
        if self._previous_state == BridgeState.HOLDING:
            self.get_logger().info(
                f'glove back after {(now_ns - self._hold_started_ns) * 1e-9:.2f} s on hold: '
                'ramping to it under the speed and acceleration limits')
        else:
            self.get_logger().info(f'glove stream started on {GLOVE_TOPIC}')
        self._previous_state = BridgeState.STREAMING

    def _publish(self, reference: Reference) -> None:
        msg = JointTrajectory()
        msg.header.stamp = ns_to_stamp(reference.stamp_ns)
        msg.joint_names = self._joint_names
        point = JointTrajectoryPoint()
        point.positions = reference.positions_rad.tolist()
        point.velocities = reference.velocities_rad_s.tolist()
        point.accelerations = reference.accelerations_rad_s2.tolist()
        if reference.effort_nm is not None:
            point.effort = reference.effort_nm.tolist()
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(
            reference.time_from_start_ns, 1_000_000_000)
        msg.points = [point]
        self._publisher.publish(msg)
        self._reference_rate.tick()

    def _on_set_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in RUNTIME_DEFAULTS}
        if not changes:
            return SetParametersResult(successful=True)
        current = {name: self.get_parameter(name).value for name in RUNTIME_DEFAULTS}
        current.update(changes)
        try:
            config = BridgeConfig.from_values(**current)
            self.core.reconfigure(config)
        except GloveError as err:
            self.get_logger().warning(f'rejected parameter change: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self.get_logger().info(
            'parameters changed: ' + ', '.join(f'{k}={v}' for k, v in sorted(changes.items())))
        return SetParametersResult(successful=True)

    def on_shutdown(self) -> None:
        """One summary line when the node stops (called by :func:`run_node`)."""
        counters = self.core.counters
        rejected = ', '.join(f'{reason.name.lower()} {count}'
                             for reason, count in counters.rejected.items() if count) or 'none'
        p50, p99 = self._latency_stamp.percentiles_us(50, 99)
        self.get_logger().info(
            f'summary: {counters.frames_accepted} frames accepted, rejected: {rejected}; '
            f'{counters.holds} hold(s), {counters.resumes} resume(s), '
            f'{counters.limited_frames} rate-limited; glove stamp -> reference latency '
            f'p50 {p50:.0f} us, p99 {p99:.0f} us')

    # -- diagnostics ----------------------------------------------------------------------

    def _collect_diagnostics(self) -> list[DiagnosticStatus]:
        core = self.core
        counters = core.counters
        config = core.config
        glove_rate = self._glove_rate.roll()
        reference_rate = self._reference_rate.roll()
        now_ns = self._timeout_now_ns()
        new_rejections = counters.rejected_total - self._rejected_at_last_report
        self._rejected_at_last_report = counters.rejected_total
        level, message = OK, 'streaming'
        if core.state == BridgeState.WAITING:
            message = f'waiting for the first valid frame on {GLOVE_TOPIC}'
        elif core.state == BridgeState.HOLDING:
            level = WARN
            message = (f'glove lost {core.seconds_since_valid(now_ns):.1f} s ago: holding the '
                       'last reference')
        elif glove_rate < 0.8 * config.expected_rate_hz:
            level = WARN
            message = (f'glove rate {glove_rate:.0f} Hz below the expected '
                       f'{config.expected_rate_hz:g} Hz')
        if new_rejections:
            level = max(level, WARN)
            message += f'; {new_rejections} frame(s) rejected since the last report'
        cb50, cb99 = self._latency_callback.percentiles_us(50, 99)
        rx50, rx99 = self._latency_receipt.percentiles_us(50, 99)
        st50, st99 = self._latency_stamp.percentiles_us(50, 99)
        values: list[tuple[str, Any]] = [
            ('state', core.state.name.lower()),
            ('profile', self.profile.name),
            ('frames_received', counters.frames_received),
            ('frames_accepted', counters.frames_accepted),
            ('rejected_total', counters.rejected_total),
            *((f'rejected_{reason.name.lower()}', counters.rejected[reason])
              for reason in RejectReason),
            ('holds', counters.holds),
            ('resumes', counters.resumes),
            ('rate_limited_frames', counters.limited_frames),
            ('glove_rate_hz', glove_rate),
            ('reference_rate_hz', reference_rate),
            ('seconds_since_valid_frame', core.seconds_since_valid(now_ns)),
            ('latency_callback_p50_us', cb50),
            ('latency_callback_p99_us', cb99),
            ('latency_receipt_p50_us', rx50),
            ('latency_receipt_p99_us', rx99),
            ('latency_stamp_p50_us', st50),
            ('latency_stamp_p99_us', st99),
            ('latency_samples', len(self._latency_callback)),
        ]
        statuses = [diagnostic_status(f'{self.get_name()}: glove input', level, message, values)]
        if counters.frames_accepted == 0 and counters.rejected_total > 0:
            statuses.append(diagnostic_status(
                f'{self.get_name()}: glove profile', ERROR,
                f'every frame so far was rejected: does the glove match profile '
                f'{self.profile.name} ({self.profile.source})?'))
        return statuses


def build_arg_parser() -> argparse.ArgumentParser:
    """``--help`` of the node: what it does, its topics and parameters."""
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            'Dataglove -> hand reference bridge.\n\n'
            f'  subscribes {GLOVE_TOPIC} (sensor_msgs/JointState, one value per glove sensor)\n'
            f'  subscribes {HAND_STATE_TOPIC} (until the first glove frame: start state)\n'
            f'  publishes  {REFERENCE_TOPIC} (trajectory_msgs/JointTrajectory, 12 joints)\n'
            '  publishes  /diagnostics (state, rejections per reason, latency p50/p99)\n\n'
            'ROS parameters (see config/glove_bridge.yaml for units and defaults):\n'
            '  runtime: ' + ', '.join(RUNTIME_DEFAULTS) + '\n'
            '  at start: ' + ', '.join(STATIC_DEFAULTS) + ',\n'
            '            mapping.<profile>.<joint>.{sensors,weights,offset_rad},\n'
            '            calibration.<profile>.<sensor>.{gain,offset,table_raw,table}'),
        epilog=('example: glove_bridge --ros-args --params-file config/glove_bridge.yaml '
                '-p calibration_file:=my_glove.yaml'),
    )
    add_executor_argument(parser, note=' (needed for the latency_receipt_* diagnostics: the '
                                       'EventsExecutor gives no DDS message info)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``glove_bridge``; returns the exit code (2 on a configuration error)."""
    argv = list(sys.argv if argv is None else argv)
    options = build_arg_parser().parse_args(strip_ros_args(argv[1:]))
    events = options.executor == 'events'
    return run_configured(lambda: GloveBridgeNode(message_info=not events), argv,
                          events_executor=events)


def run_configured(make_node: Callable[[], Node], argv: Sequence[str], *,
                   events_executor: bool) -> int:
    """:func:`run_node`, plus one clear line (exit 2) for a params file rcl cannot parse."""
    from rclpy._rclpy_pybind11 import RCLError

    try:
        return run_node(make_node, args=argv, events_executor=events_executor)
    except RCLError as err:
        text = str(err).split(', at ')[0]
        print(f'[FATAL] {text}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
