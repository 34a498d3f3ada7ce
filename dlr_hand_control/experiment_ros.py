"""``dlr-hand experiment <name>`` over ROS: hand_sim and joint_controller as real processes.

The run, step by step (``run_over_ros``):

1. build the scenario, the controller configuration (params file + the scenario's settings)
   and the plant exactly as the offline runner does;
2. with ``--bag DIR`` start ``bag_recorder -p output:=DIR`` and wait until it subscribes to
   every topic of the run (placeholder publishers make the topics known before the nodes
   exist, so the recorder misses nothing);
3. start ``hand_sim`` with the scenario's environment and start pose as parameters
   (lockstep by default: it waits for the controller's first answer; ``--realtime``: the
   wall-clock loop), then one ``joint_controller`` for all 12 joints with the scenario's
   settings as parameters; in lockstep every node uses simulation time;
4. publish the scenario's reference segments on ``/hand/reference``, each stamped with its
   start on the hand state clock (lockstep: simulation time from 0, as offline; realtime:
   0.5 s after the latest state), so the controller starts each at the offline runner's cycle;
5. record ``/hand/joint_states``, ``/hand/motor_states``, ``/hand/motor_current_command``,
   ``/hand/controller/state`` (raw) until the last cycle, stop the nodes (SIGINT), rebuild
   the offline :class:`~dlr_hand_control.experiments.runner.Recording` from what arrived
   (:mod:`dlr_hand_control.experiments.from_topics`) and compute the metrics with the same
   functions; print the same report and ``--json`` line as offline.

The ROS-free parts live in :mod:`dlr_hand_control.experiments.from_topics`.
"""

from __future__ import annotations

import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dlr_hand_control.control.config import default_config_path, load_controller_config
from dlr_hand_control.errors import ConfigError, DesignError
from dlr_hand_control.experiments import build_scenario
from dlr_hand_control.experiments.from_topics import (
    COMMANDS,
    CONTROLLER_STATE,
    JOINT_STATES,
    MOTOR_STATES,
    TOPICS,
    TopicDataError,
    controller_parameters,
    cycle_count,
    hand_sim_parameters,
    period_ns,
    recording_from_topics,
    reference_events,
    ros_arguments,
)
from dlr_hand_control.experiments.metrics import METRICS
from dlr_hand_control.experiments.runner import build_plant
from dlr_hand_sim.plant import JOINT_NAMES, load_plant_params
from dlr_hand_sim.sim_core import REPUBLISH_PERIOD_S

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable, Sequence

    from dlr_hand_control.experiments.from_topics import ReferenceEvent

NS_PER_S = 1_000_000_000
#: Realtime: the first segment starts this long after the latest state at publication [s].
REALTIME_LEAD_S = 0.5
#: Realtime: hand_sim's SCHED_FIFO priority (``--realtime-priority``).
REALTIME_SIM_PRIORITY = 10
#: Lockstep: hand_sim's re-publish period while the driver connects everything [s wall].
LOCKSTEP_HOLD_S = 30.0
_STAMP = struct.Struct('<iI')
_CONTROLLER_STATUS = 'joint_controller: controller'
_SIM_STATUS = 'hand_sim: simulation'


class ExperimentError(RuntimeError):
    """The run over ROS could not be completed (a node died, timed out, data was lost)."""


def _stamp_of(blob: bytes) -> int:
    sec, nanosec = _STAMP.unpack_from(blob, 4)
    return int(sec) * NS_PER_S + int(nanosec)


def _command(executable: str, module: str) -> list[str]:
    """The console script next to this interpreter, on PATH, or ``python -m module``."""
    beside = Path(sys.executable).parent / executable
    if beside.exists():
        return [str(beside)]
    found = shutil.which(executable)
    return [found] if found else [sys.executable, '-m', module]


def _hand_sim_params_file() -> Path:
    return default_config_path().with_name('hand_sim.yaml')


@dataclass
class _Topic:
    """Raw messages of one topic and the newest stamp seen."""

    blobs: list[bytes] = field(default_factory=list)
    latest_ns: int = -1

    def __call__(self, blob: bytes) -> None:
        self.blobs.append(blob)
        stamp = _stamp_of(blob)
        self.latest_ns = max(stamp, self.latest_ns)


@dataclass
class _Process:
    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path

    def tail(self, lines: int = 15) -> str:
        text = self.log_path.read_text(errors='replace').splitlines()
        return '\n'.join(f'    [{self.name}] {line}' for line in text[-lines:])


class RosRun:
    """The processes and the driver node of one run; a context manager that stops them all."""

    def __init__(self, *, log_dir: Path, quiet: bool = False) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.env = dict(os.environ)
        self.env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.env['PYTHONUNBUFFERED'] = '1'
        self.env['RCUTILS_COLORIZED_OUTPUT'] = '0'
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.log_dir = log_dir
        self.quiet = quiet
        self.processes: dict[str, _Process] = {}
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'dlr_experiment_{os.getpid()}', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.topics = {topic: _Topic() for topic in TOPICS}
        self.diagnostics: dict[str, deque[dict[str, str]]] = {}
        self._subscriptions: dict[str, Any] = {}

    def __enter__(self) -> RosRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -------------------------------------------------------------------------------- wiring
    def subscribe(self) -> None:
        """Raw subscriptions to the four topics of the run, and to /diagnostics."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        deep = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=100_000)
        for topic, collector in self.topics.items():
            self._subscriptions[topic] = self.node.create_subscription(
                JointState, topic, collector, deep, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      QoSProfile(depth=100))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            values['message'] = status.message
            self.diagnostics.setdefault(status.name, deque(maxlen=4)).append(values)

    def latest_diagnostics(self, name: str) -> dict[str, str] | None:
        """The newest key/values of the diagnostic status ``name`` (None: none yet)."""
        history = self.diagnostics.get(name)
        return history[-1] if history else None

    def foreign_publishers(self) -> list[str]:
        """Nodes already publishing the hand's state (another hand_sim in this domain)."""
        self.spin(0.5)
        return [info.node_name for info in
                self.node.get_publishers_info_by_topic(JOINT_STATES)]

    def reference_publisher(self) -> Any:
        """The publisher of ``/hand/reference`` (deep enough for a whole scenario at once)."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory

        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=100)
        return self.node.create_publisher(JointTrajectory, '/hand/reference', qos)

    # ----------------------------------------------------------------------------- processes
    def start(self, name: str, command: list[str]) -> None:
        """Start a node process; its output goes to ``<log_dir>/<name>.log``."""
        log_path = self.log_dir / f'{name}.log'
        with log_path.open('wb') as log:
            popen = subprocess.Popen(command, env=self.env, stdout=log,
                                     stderr=subprocess.STDOUT)
        self.processes[name] = _Process(name, popen, log_path)
        if not self.quiet:
            print(f'  started {name} (pid {popen.pid}), log {log_path}')

    def check_alive(self) -> None:
        """Raise ExperimentError if a started process has exited."""
        for process in self.processes.values():
            code = process.popen.poll()
            if code is not None:
                msg = f'{process.name} exited with code {code}:\n{process.tail()}'
                raise ExperimentError(msg)

    def stop(self, name: str, *, timeout_s: float = 10.0) -> int:
        """SIGINT, then SIGKILL after ``timeout_s``; the exit code."""
        popen = self.processes[name].popen
        if popen.poll() is None:
            popen.send_signal(signal.SIGINT)
            try:
                popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                popen.kill()
                popen.wait()
        return int(popen.returncode)

    # --------------------------------------------------------------------------------- waits
    def spin(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Spin the driver node for ``seconds`` or until ``until()`` holds."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until is None

    def wait_for(self, what: str, condition: Callable[[], bool], seconds: float) -> None:
        """Spin until ``condition()``; ExperimentError (with the nodes' output) on timeout."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.check_alive()
            if self.spin(min(0.2, max(end - time.monotonic(), 0.0)), condition):
                return
        tails = '\n'.join(process.tail() for process in self.processes.values())
        msg = f'timed out after {seconds:g} s waiting for {what}\n{tails}'
        raise ExperimentError(msg)

    def matched(self, topic: str) -> bool:
        """Whether the driver's subscription to ``topic`` has a publisher."""
        return bool(self._subscriptions[topic].get_publisher_count() > 0)

    def _call(self, srv_type: Any, service: str, request: Any, seconds: float) -> Any:
        """Call ``service`` and spin until its response (ExperimentError on a timeout)."""
        client = self.node.create_client(srv_type, service)
        try:
            self.wait_for(f'service {service}', client.service_is_ready, seconds)
            future = client.call_async(request)
            self.wait_for(f'the response of {service}', future.done, seconds)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def call_trigger(self, service: str, seconds: float = 30.0) -> str:
        """Call a std_srvs/Trigger service; its message (ExperimentError on failure)."""
        from std_srvs.srv import Trigger

        response = self._call(Trigger, service, Trigger.Request(), seconds)
        if response is None or not response.success:
            msg = f'{service} failed: {getattr(response, "message", "no response")}'
            raise ExperimentError(msg)
        return str(response.message)

    def set_parameter(self, node: str, name: str, value: float, seconds: float = 30.0) -> None:
        """Set a parameter of ``node`` (ExperimentError when the node refuses it)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
        response = self._call(SetParameters, f'/{node}/set_parameters', request, seconds)
        results = [] if response is None else list(response.results)
        if len(results) != 1 or not results[0].successful:
            reason = results[0].reason if results else 'no response'
            msg = f'{node}: setting {name} to {value!r} failed: {reason}'
            raise ExperimentError(msg)

    def subscribed(self, topic: str, node_name: str) -> bool:
        """Whether ``node_name`` has a subscription on ``topic``."""
        return any(info.node_name == node_name
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def close(self) -> None:
        """Stop every process (reverse start order), then the driver node."""
        import rclpy

        for name in reversed(list(self.processes)):
            self.stop(name)
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self._context)


def publish_references(publisher: Any, events: Sequence[ReferenceEvent]) -> None:
    """One ``/hand/reference`` message per segment, stamped with its start [ns]."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from dlr_hand_control.ros_common import ns_to_stamp

    for event in events:
        message = JointTrajectory()
        ns_to_stamp(event.start_ns, message.header.stamp)
        message.joint_names = [event.joint]
        sec, nanosec = divmod(round(event.duration_s * NS_PER_S), NS_PER_S)
        message.points = [JointTrajectoryPoint(
            positions=[event.position_rad], velocities=[event.velocity_rad_s],
            accelerations=[0.0], time_from_start=Duration(sec=sec, nanosec=nanosec))]
        publisher.publish(message)


#: ``dlr-hand experiment --engine`` (the offline runner's names) -> the nodes' ``engine``.
NODE_ENGINES = {'auto': 'auto', 'fast': 'compiled', 'reference': 'reference'}


@dataclass(frozen=True)
class RunOptions:
    """What ``dlr-hand experiment`` asked for (from its arguments)."""

    name: str
    realtime: bool
    rate_hz: float
    config_path: Path | None
    backlash_compensation: bool
    observer: bool
    bag: Path | None
    log_dir: Path | None
    quiet: bool = False
    #: The nodes' ``engine`` (``auto``: the compiled kernels, bit-identical to numpy, when
    #: numba is installed; ``compiled``; ``reference``).
    engine: str = 'auto'

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RunOptions:
        """From the parsed ``dlr-hand experiment`` arguments."""
        return cls(name=args.name, realtime=bool(getattr(args, 'realtime', False)),
                   rate_hz=float(args.rate), config_path=args.config,
                   backlash_compensation=not args.no_backlash_compensation,
                   observer=not args.no_observer, bag=args.bag,
                   log_dir=getattr(args, 'log_dir', None),
                   engine=NODE_ENGINES[getattr(args, 'engine', None) or 'auto'])


@dataclass
class RunOutcome:
    """What a run produced besides the recording."""

    wall_s: float = 0.0
    exit_codes: dict[str, int] = field(default_factory=dict)
    loop: dict[str, Any] = field(default_factory=dict)
    bag: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)


def execute(options: RunOptions) -> tuple[Any, Any, RunOutcome]:
    """Run the experiment over ROS; (ExperimentResult, Recording, RunOutcome).

    Raises:
        ConfigError, DesignError: the controller configuration is invalid.
        ExperimentError: the run could not be completed.
        TopicDataError: what arrived is not a complete recording.
    """
    scenario = build_scenario(options.name, backlash_compensation=options.backlash_compensation,
                              observer=options.observer)
    config = load_controller_config(options.config_path, JOINT_NAMES,
                                    overrides=scenario.controller_overrides)
    sim_params_file = _hand_sim_params_file()
    plant = build_plant(scenario, load_plant_params(sim_params_file))
    lockstep = not options.realtime
    dt_ns = period_ns(options.rate_hz)
    dt_s = dt_ns / NS_PER_S
    steps = cycle_count(scenario, dt_s)
    controller_file = (options.config_path if options.config_path is not None
                       else default_config_path())
    log_dir = options.log_dir or Path(tempfile.mkdtemp(prefix=f'dlr_{options.name}_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    outcome = RunOutcome()
    started = time.monotonic()
    with RosRun(log_dir=log_dir, quiet=options.quiet) as run:
        others = run.foreign_publishers()
        if others:
            msg = (f'{JOINT_STATES} is already published by {", ".join(others)} in '
                   f'ROS_DOMAIN_ID {os.environ.get("ROS_DOMAIN_ID", "0")}; stop it or choose '
                   'another ROS_DOMAIN_ID')
            raise ExperimentError(msg)
        run.subscribe()
        reference_pub = run.reference_publisher()
        sim_params = hand_sim_parameters(scenario, rate_hz=options.rate_hz, lockstep=lockstep,
                                         engine=options.engine)
        if lockstep:
            # Nobody answers hand_sim's first state; it must not re-publish it before the
            # driver resets it (which starts the run with everything connected).
            sim_params['lockstep_republish_period'] = LOCKSTEP_HOLD_S
        # Realtime: SCHED_FIFO for hand_sim (as config/bringup.yaml): it stamps states with the
        # wall clock but steps the plant one period per tick, so a late timer would make the
        # controller's dt and the reference run ahead of the physics. Without the permission
        # hand_sim warns and runs normally.
        priority = [] if lockstep else ['--realtime-priority', str(REALTIME_SIM_PRIORITY)]
        run.start('hand_sim', [*_command('hand_sim', 'dlr_hand_sim.hand_sim'), *priority,
                               '--ros-args',
                               '--params-file', str(sim_params_file),
                               *ros_arguments(sim_params)])
        run.wait_for('hand_sim to start', lambda: run.latest_diagnostics(_SIM_STATUS)
                     is not None, 60.0)
        run.start('joint_controller', [
            *_command('joint_controller', 'dlr_hand_control.joint_controller'), '--ros-args',
            '--params-file', str(controller_file), *ros_arguments(controller_parameters(
                scenario, rate_hz=options.rate_hz, engine=options.engine))])
        recorder = options.bag is not None and _start_recorder(run, options.bag, lockstep)
        run.wait_for('the nodes to connect', lambda: reference_pub.get_subscription_count() > 0
                     and all(run.matched(topic) for topic in TOPICS)
                     and run.latest_diagnostics(_CONTROLLER_STATUS) is not None, 60.0)
        joints, motors = run.topics[JOINT_STATES], run.topics[MOTOR_STATES]
        commands, states = run.topics[COMMANDS], run.topics[CONTROLLER_STATE]
        if lockstep:
            # hand_sim has not stepped: ~/reset stamps the initial state one period on, and
            # the controller's first cycle (its time 0) is that state, as offline.
            start_ns = dt_ns
            events = reference_events(scenario, start_ns)
            publish_references(reference_pub, events)
            run.wait_for('the controller to queue the references', lambda: _pending(
                run) == len(events), 30.0)
            run.call_trigger('/hand_sim/reset')
            # The hold was for the state before the reset. The reset's state can still miss a
            # controller whose reader matched hand_sim's writer after the driver's did: with
            # the hold, the loop then stood 30 s until the re-publish (2 runs in 7 here).
            run.set_parameter('hand_sim', 'lockstep_republish_period', REPUBLISH_PERIOD_S)
        else:
            run.wait_for("the controller's first cycles", lambda: len(states.blobs) > 20, 30.0)
            # The newest stamp seen on any topic (one topic's queue may lag behind another's).
            latest = max(topic.latest_ns for topic in run.topics.values()) + round(
                REALTIME_LEAD_S * NS_PER_S)
            start_ns = latest - latest % dt_ns
            events = reference_events(scenario, start_ns)
            publish_references(reference_pub, events)
        last_ns = start_ns + (steps - 1) * dt_ns
        budget_s = 120.0 + 20.0 * scenario.duration_s
        run.wait_for(f'{scenario.duration_s:g} s of {"simulation" if lockstep else "hand"} '
                     'time', lambda: min(joints.latest_ns, motors.latest_ns,
                                         commands.latest_ns, states.latest_ns) >= last_ns,
                     budget_s)
        outcome.wall_s = time.monotonic() - started
        # One more round of diagnostics (they come at 2 Hz) describes the whole run.
        seen = {name: len(history) for name, history in run.diagnostics.items()}
        run.spin(1.5, lambda: all(len(run.diagnostics.get(name, ())) > seen.get(name, 0)
                                  for name in (_CONTROLLER_STATUS, _SIM_STATUS)))
        outcome.loop = _loop_summary(run)
        for name in ('joint_controller', 'hand_sim'):
            outcome.exit_codes[name] = run.stop(name)
        if recorder:
            outcome.exit_codes['bag_recorder'] = run.stop('bag_recorder', timeout_s=30.0)
            outcome.bag = {'path': str(options.bag), 'recorder': 'bag_recorder'}
        received = {topic: run.topics[topic].blobs for topic in TOPICS}
    for name, code in outcome.exit_codes.items():
        if code != 0:
            outcome.warnings.append(f'{name} exited with code {code} (log in {log_dir})')
    late = outcome.loop.get('controller_late_references', '0')
    if late != '0' and lockstep:
        msg = (f'{late} reference segments reached the controller after their start '
               'stamp: the run is not the offline schedule')
        raise ExperimentError(msg)
    if late != '0':
        outcome.warnings.append(f'{late} reference segments started more than half a period '
                                'after their stamp (realtime loop jitter)')
    recording, report = recording_from_topics(scenario, config, plant, received,
                                              start_ns=start_ns, dt_s=dt_s, lockstep=lockstep)
    outcome.loop['topics'] = report.as_json()
    outcome.loop['log_dir'] = str(log_dir)
    return METRICS[options.name](recording), recording, outcome


def _pending(run: RosRun) -> int:
    values = run.latest_diagnostics(_CONTROLLER_STATUS) or {}
    return int(values.get('pending_references', -1))


def _start_recorder(run: RosRun, bag: Path, lockstep: bool) -> bool:
    """Start bag_recorder into ``bag`` and wait until it records every topic of the run."""
    run.start('bag_recorder', [
        *_command('bag_recorder', 'dlr_hand_control.bag_recorder'), '--ros-args',
        '-p', f'output:={bag}', '-p', f'use_sim_time:={"true" if lockstep else "false"}'])
    topics = (*TOPICS, '/hand/reference', '/clock')
    run.wait_for('bag_recorder to subscribe ' + ', '.join(topics),
                 lambda: all(run.subscribed(topic, 'bag_recorder') for topic in topics), 60.0)
    return True


def _loop_summary(run: RosRun) -> dict[str, Any]:
    """Achieved rates and late cycles from the last /diagnostics of hand_sim and controller."""
    summary: dict[str, Any] = {}
    sim = run.latest_diagnostics(_SIM_STATUS) or {}
    for key in ('sim_mode', 'step_rate_hz', 'real_time_factor', 'steps', 'late_steps',
                'late_fraction', 'missed_periods', 'late_command_steps', 'step_cost_mean_us',
                'lockstep_republished'):
        if key in sim:
            summary[f'hand_sim_{key}'] = sim[key]
    controller = run.latest_diagnostics(_CONTROLLER_STATUS) or {}
    for key in ('rate_hz', 'cycles', 'late_cycles', 'late_fraction', 'state_gaps',
                'late_references', 'references_started', 'repeated_states'):
        if key in controller:
            summary[f'controller_{key}'] = controller[key]
    return summary


def run_over_ros(args: argparse.Namespace) -> int:
    """``dlr-hand experiment`` without ``--offline``: run, print, return the exit code."""
    from dlr_hand_control.cli_experiment import print_result, valid_rate

    if not valid_rate(args.rate):
        return 2
    options = RunOptions.from_args(args)
    if options.bag is not None and options.bag.exists():
        print(f'dlr-hand experiment: bag target {options.bag} exists already (bags are never '
              'overwritten)', file=sys.stderr)
        return 2
    mode = 'realtime' if options.realtime else 'lockstep'
    try:
        result, recording, outcome = execute(options)
    except (ConfigError, DesignError) as err:
        print(f'dlr-hand experiment: {err}', file=sys.stderr)
        return 2
    except (ExperimentError, TopicDataError) as err:
        print(f'dlr-hand experiment: over ROS ({mode}): {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('dlr-hand experiment: interrupted; nodes stopped', file=sys.stderr)
        return 130
    heading = (f'{result.name} (over ROS, {mode}, {args.rate:g} Hz, hand_sim + '
               f'joint_controller): {result.description}')
    lines = [f'simulated {recording.time_s[-1] + recording.dt_s:.2f} s in '
             f'{outcome.wall_s:.1f} s of wall time']
    loop = outcome.loop
    if 'hand_sim_step_rate_hz' in loop:
        lines.append(f'loop: hand_sim {float(loop["hand_sim_step_rate_hz"]):.0f} steps/s'
                     + (f', late steps {float(loop["hand_sim_late_fraction"]) * 100:.2f} %'
                        if 'hand_sim_late_fraction' in loop else '')
                     + f'; controller late cycles {loop.get("controller_late_cycles", "?")}')
    lines.extend(f'warning: {text}' for text in outcome.warnings)
    payload = result.as_json()
    payload['ros'] = {'mode': mode, 'wall_s': outcome.wall_s, 'exit_codes': outcome.exit_codes,
                      **loop}
    bag_fallback = options.bag is not None and outcome.bag is None
    if outcome.bag is not None:
        payload['bag'] = outcome.bag
        lines.append(f'bag: {options.bag} (recorded by bag_recorder)')
    return print_result(result, recording, heading=heading, lines=lines, payload=payload,
                        bag=options.bag if bag_fallback else None, json_line=args.json)
