"""Shared ROS 2 plumbing of every node: QoS profiles, the Jazzy ``main`` shape, diagnostics.

Nodes stay thin: they read parameters, build the ROS-free core objects, and wire topics with the
profiles defined here, so that publishers, subscribers and the bag recorder agree on QoS.

QoS, chosen on purpose (see docs/interfaces.md):

* ``STATE_QOS`` -- 1 kHz state and command streams (``/hand/joint_states``,
  ``/hand/motor_states``, ``/hand/motor_current_command``, ``/hand/controller/state``,
  ``/glove/joint_states``): RELIABLE so the recorder can prove zero loss on loopback, VOLATILE
  (no late-joiner replay of stale states), KEEP_LAST 1000. Control subscribers use depth 1 so they
  always act on the newest sample instead of draining a queue.
* ``REFERENCE_QOS`` -- ``/hand/reference``: RELIABLE, KEEP_LAST 10, VOLATILE.
* ``LATCHED_QOS`` -- slowly changing descriptions: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1.
* ``/diagnostics`` and ``/clock`` use the ROS defaults (RELIABLE, VOLATILE) like the rest of
  the ROS ecosystem, with depth 1000 (``/clock`` runs at 1 kHz in lockstep).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence

    from builtin_interfaces.msg import Time
    from rclpy.node import Node

STATE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    # A reliable writer drops unacknowledged samples once its history is full, which a busy
    # recorder sees as lost messages; 1000 samples (1 s at 1 kHz, several seconds of wall time
    # in lockstep) absorb its stalls on a loaded 2-core machine (200 still lost 2 in 60,000).
    depth=1000,
)
CONTROL_SUB_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)
REFERENCE_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
)
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
)
# /clock runs at 1 kHz in lockstep: the same history as the state streams (see STATE_QOS).
DEFAULT_QOS = QoSProfile(depth=1000)

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


def steady_clock() -> Clock:
    """A monotonic wall clock for timers that must run whatever the node's time source."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def stamp_to_ns(stamp: Time) -> int:
    """Convert a ``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(time_ns: int, stamp: Time | None = None) -> Time:
    """Convert integer nanoseconds to a ``builtin_interfaces/Time`` (filled in place if given)."""
    from builtin_interfaces.msg import Time as TimeMsg

    out = TimeMsg() if stamp is None else stamp
    out.sec, out.nanosec = divmod(int(time_ns), 1_000_000_000)
    return out


def diagnostic_status(
    name: str,
    level: int,
    message: str,
    values: Iterable[tuple[str, Any]] = (),
    *,
    hardware_id: str = 'dlr_hand',
) -> DiagnosticStatus:
    """Build one ``DiagnosticStatus`` with key/value pairs (values are formatted with ``str``)."""
    status = DiagnosticStatus()
    status.level = bytes([level]) if isinstance(level, int) else level
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(key), value=_format_value(value)) for key, value in values]
    return status


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


class DiagnosticsPublisher:
    """Publishes ``/diagnostics`` at about ``rate_hz`` from a callback returning statuses.

    The callback runs in the node's executor, so it may read node state without locks.
    ``clock`` selects the timer's clock (default: the node's clock); pass :func:`steady_clock`
    in a node that uses sim time so diagnostics keep coming while simulation time stands still.
    ``stamp_ns`` gives the header stamp [ns] (default: the node's clock now); hand_sim in
    lockstep passes its simulation time, which it publishes rather than subscribes to.
    """

    def __init__(
        self,
        node: Node,
        collect: Callable[[], Sequence[DiagnosticStatus]],
        *,
        rate_hz: float = 2.0,
        clock: Clock | None = None,
        stamp_ns: Callable[[], int] | None = None,
    ) -> None:
        self._node = node
        self._collect = collect
        self._stamp_ns = stamp_ns
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', DEFAULT_QOS)
        self._timer = node.create_timer(1.0 / rate_hz, self._on_timer, clock=clock)

    def _on_timer(self) -> None:
        array = DiagnosticArray()
        if self._stamp_ns is None:
            array.header.stamp = self._node.get_clock().now().to_msg()
        else:
            array.header.stamp.sec, array.header.stamp.nanosec = divmod(self._stamp_ns(),
                                                                        1_000_000_000)
        array.status = list(self._collect())
        self._publisher.publish(array)


class RateCounter:
    """Counts events and reports the achieved rate [Hz] over the last reporting window."""

    def __init__(self) -> None:
        self.total = 0
        self._window_count = 0
        self._window_start_s = time.monotonic()
        self.rate_hz = 0.0

    def tick(self, count: int = 1) -> None:
        """Record ``count`` events."""
        self.total += count
        self._window_count += count

    def roll(self) -> float:
        """Close the window; return and remember the achieved rate [Hz] over it."""
        now_s = time.monotonic()
        elapsed_s = now_s - self._window_start_s
        if elapsed_s > 0.0:
            self.rate_hz = self._window_count / elapsed_s
        self._window_count = 0
        self._window_start_s = now_s
        return self.rate_hz


def run_node(
    make_node: Callable[[], Node],
    args: Sequence[str] | None = None,
    *,
    events_executor: bool = False,
) -> int:
    """Run one node the Jazzy way and return a process exit code.

    ``rclpy.init()``, spin, handle Ctrl-C/SIGTERM and external shutdown, then destroy the node
    and ``rclpy.try_shutdown()``. SIGTERM is turned into a clean shutdown so that ``kill``
    finalises files (the bag recorder relies on this). A node whose constructor raises a
    configuration error prints one clear line and exits with code 2.
    """
    try:
        rclpy.init(args=args)
    except RCLError as err:
        # A params file rcl cannot open or parse: one line naming the file and the line.
        print(f'[FATAL] {rcl_init_error_text(err)}', file=sys.stderr)
        return 2
    node: Node | None = None
    code = 0
    previous_term = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        try:
            node = make_node()
        except ValueError as err:
            # Configuration errors (our ConfigError subclasses ValueError) end the node at
            # start with one line that names the parameter and the rule. A ValueError raised
            # later, while spinning, is a bug and keeps its traceback.
            print(f'[FATAL] {err}', file=sys.stderr)
            return 2
        executor: Any
        if events_executor:
            from rclpy.experimental import EventsExecutor

            executor = EventsExecutor()
            executor.add_node(node)
            _spin_events(executor, node)
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            try:
                executor.spin()
            except Exception:
                if node.context.ok():
                    raise
                # Ctrl-C shut the context down while a callback was publishing: a clean stop.
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        if node is not None:
            shutdown = getattr(node, 'on_shutdown', None)
            if callable(shutdown):
                shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def rcl_init_error_text(err: Exception) -> str:
    """One line for a failed ``rclpy.init``: a params file that is missing or not YAML.

    rcl's text names the file and, for a syntax error, the line; its trailing source
    locations (``, at .../parse.c:782``) are dropped.
    """
    text = str(err).split(', at ')[0]
    return text.removeprefix('failed to initialize rcl: ')


def undeclared_parameters(node: Node) -> list[str]:
    """Parameters given on the command line or in a params file that the node never declared.

    For nodes that declare every parameter they read: such a key is a typo or a parameter of
    another node, which rclpy ignores silently.
    """
    overrides: dict[str, Any] = getattr(node, '_parameter_overrides', {})
    return sorted(name for name in overrides if not node.has_parameter(name)
                  and not name.startswith('qos_overrides.'))


def _spin_events(executor: Any, node: Node) -> None:
    """Spin the EventsExecutor in ``spin_once`` steps until the context shuts down.

    With rclpy 7.1 (Jazzy, PyPI wheels) ``EventsExecutor.spin()`` never returns to the
    interpreter: it ignores Ctrl-C, SIGTERM and ``rclpy.shutdown()``, and its timers did not
    fire. ``spin_once`` works; between calls Python runs the signal handlers, so Ctrl-C and
    SIGTERM end the loop as with the SingleThreadedExecutor. Both only set a flag here: an
    exception raised inside a callback would be logged by the executor as a fatal error, and
    rclpy's own SIGINT handler shut the context down under hand_sim's publishing timer, which
    the executor logged as ``[FATAL] Exception in 'timers' callback`` on most Ctrl-Cs.
    """
    context = node.context
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    signal.signal(signal.SIGINT, lambda signum, frame: stop.append(signum))
    spins = 0
    while not stop:
        try:
            executor.spin_once(timeout_sec=0.1)
        except Exception:
            if context.ok():
                raise
            break  # Ctrl-C shut the context down while a callback was publishing
        spins += 1
        # ok() takes two locks: not after every callback (a 1 kHz node runs thousands a
        # second). On a shut-down context spin_once raises or returns at once, so the 256
        # calls pass in no time.
        if spins % 256 == 0 and not context.ok():
            break


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def add_executor_argument(parser: Any, note: str = '') -> None:
    """Add ``--executor {events,single}`` (default ``events``) to a node's parser."""
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help='rclpy executor: the experimental EventsExecutor (default, lower '
                             'overhead per callback) or the SingleThreadedExecutor' + note)


def add_realtime_priority_argument(parser: Any, what: str) -> None:
    """Add ``--realtime-priority N`` to a node's parser (see :func:`set_realtime_priority`)."""
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help='run under SCHED_FIFO with priority N (1-99; needs root or '
                             'CAP_SYS_NICE, else a warning and normal scheduling): ' + what
                             + '. Default 0: normal scheduling')


def set_realtime_priority(program: str, priority: int) -> str:
    """Switch this process to SCHED_FIFO ``priority``; a line saying what happened ('' for 0).

    Call it first thing in ``main``: threads started later (DDS, writers) inherit the policy,
    threads started before do not.
    """
    if priority <= 0:
        return ''
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(min(priority, 99)))
    except (OSError, AttributeError) as err:
        return f'{program}: cannot use SCHED_FIFO priority {priority} ({err}); normal scheduling'
    return f'{program}: SCHED_FIFO priority {priority}'


def strip_ros_args(argv: Sequence[str]) -> list[str]:
    """Remove ``--ros-args ...`` from ``argv`` so argparse can parse the rest (``--help``)."""
    argv = list(argv)
    if '--ros-args' in argv:
        return argv[: argv.index('--ros-args')]
    return argv
