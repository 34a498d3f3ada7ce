"""``bag_recorder``: records topics into a rosbag2 bag (MCAP) without deserialising them.

Topics are discovered every ``discovery_period_s`` (default: everything under ``/hand`` and
``/glove``, plus ``/diagnostics`` and ``/clock``) and subscribed raw: the callback receives the
CDR bytes, stamps them with the receive time [ns] and hands them to a writer thread through a
queue. The writer thread owns the :class:`~dlr_hand_control.bag.BagWriter` (rosbags, zstd
chunks of at most ``chunk_max_bytes`` or ``chunk_max_age_s``, each flushed and fsync-ed), so a
SIGKILL loses at most the open chunk; ``dlr-hand bag-repair`` recovers the rest.

SIGINT/SIGTERM finalise the bag (metadata.yaml with the counts) and print one summary line.

With ``use_sim_time`` the receive time is the node's simulation time. Until the recorder's
first ``/clock`` message that clock reads 0, and its ``/clock`` reader may well match after its
other readers; so a message received before it gets, instead, its own time: the
``header.stamp`` of a header-first message (a ``rosgraph_msgs/Clock`` carries its time in the
same place), the first clock reading for other types (they wait in a buffer until then). A
replay paced by bag time then plays them where they belong, not as a burst at bag time 0.

Losses it can detect: QoS ``message_lost`` events of the subscriptions (the middleware dropped
samples before they reached the recorder), messages it received but could not write (writer
failure), and the largest receive gap per topic (reported, not counted as a loss: a publisher
may pause). Gaps in ``header.stamp`` sequences would need deserialisation and are not checked.

Usage::

    bag_recorder --ros-args --params-file config/bag_recorder.yaml -p output:=bags/run1
"""

from __future__ import annotations

import argparse
import importlib
import queue
import signal
import sys
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy._rclpy_pybind11 import RCLError
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from dlr_hand_control.bag import (
    BagError,
    BagWriter,
    ChunkCompression,
    MessageDefinitionSource,
    WriterOptions,
)
from dlr_hand_control.bag.restamp import read_stamp_ns
from dlr_hand_control.ros_common import (
    ERROR,
    OK,
    WARN,
    DiagnosticsPublisher,
    add_realtime_priority_argument,
    diagnostic_status,
    rcl_init_error_text,
    set_realtime_priority,
    steady_clock,
    strip_ros_args,
    undeclared_parameters,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.topic_endpoint_info import TopicEndpointInfo

NODE_NAME = 'bag_recorder'
_STOP = object()


class RecorderConfigError(ValueError):
    """A parameter or the output target is unusable; the node stops at start (exit code 2)."""


# -- parameters ------------------------------------------------------------------------------


def declare_string_list(node: Node, name: str, default: Sequence[str], description: str,
                        ) -> list[str]:
    """Declare a string-array parameter whose default may be empty; return its value."""
    # Read-only: the node reads its parameters once at start, so a runtime change would be
    # accepted and silently do nothing.
    descriptor = ParameterDescriptor(description=description, read_only=True,
                                     type=ParameterType.PARAMETER_STRING_ARRAY)
    try:
        if default:
            node.declare_parameter(name, list(default), descriptor)
        else:
            node.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor)
    except ParameterException as err:
        raise _type_error(node, name, err) from err
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        return []
    return [str(v) for v in value or []]


def _declare(node: Node, name: str, default: Any, description: str) -> Any:
    try:
        return node.declare_parameter(name, default, ParameterDescriptor(
            description=description, read_only=True)).value
    except ParameterException as err:
        raise _type_error(node, name, err) from err


def _check_declared(node: Node) -> None:
    """Refuse a parameter the node does not have (rclpy would ignore the typo silently)."""
    unknown = undeclared_parameters(node)
    if unknown:
        msg = (f'{node.get_name()}: unknown parameter {unknown[0]!r}'
               + (f' (and {len(unknown) - 1} more)' if len(unknown) > 1 else '')
               + f'; see `{node.get_name()} --help` for its parameters')
        raise RecorderConfigError(msg)


def _type_error(node: Node, name: str, err: ParameterException) -> RecorderConfigError:
    """A wrong type in a params file or -p: the one [FATAL] line instead of a traceback.

    rclpy says "Trying to set parameter 'x' to 'y' of type 'STRING', expecting type
    'INTEGER': x"; the trailing name is dropped.
    """
    return RecorderConfigError(
        f'{node.get_name()}: parameter {name!r}: {str(err).rsplit(": ", 1)[0]}')


# -- QoS conversions -------------------------------------------------------------------------


def _qos_time(duration: Any) -> QosTime:
    sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
    return QosTime(sec, nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as the rosbags ``Qos`` stored in ``offered_qos_profiles``."""

    def enum(kind: Any, value: Any) -> Any:
        try:
            return kind(int(value))
        except ValueError:
            return kind.UNKNOWN

    return Qos(
        history=enum(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability),
        durability=enum(QosDurability, profile.durability),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=enum(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A profile compatible with every offered one, as rosbag2 adapts it.

    RELIABLE only if all publishers are reliable, TRANSIENT_LOCAL only if all are transient
    local; KEEP_LAST with ``depth`` so bursts are absorbed.
    """
    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE
                                     for p in offered)
    transient = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                      for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE),
    )


def import_message_type(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Name`` (needed even for raw subscriptions)."""
    package, _, name = msgtype.replace('/msg/', '/').partition('/')
    module = importlib.import_module(f'{package}.msg')
    return getattr(module, name)


def carries_stamp(msg_class: Any) -> bool:
    """Whether a message starts with a ``std_msgs/Header`` or a ``builtin_interfaces/Time``.

    Both put ``sec``/``nanosec`` at bytes 4..12 of the CDR payload (``bag.restamp``).
    """
    fields = list(msg_class.get_fields_and_field_types().values())
    return bool(fields) and fields[0] in ('std_msgs/Header', 'builtin_interfaces/Time')


# -- writer thread ---------------------------------------------------------------------------


#: [s] The writer thread sleeps this long after writing what was queued, so that it wakes
#: once per batch of messages rather than once per message (a 1 kHz suite queues about 5 000
#: a second, and every wake-up also takes the GIL from the executor thread). Messages wait up
#: to this long before reaching the bag writer; chunks close after chunk_max_age_s (0.5 s).
WRITER_BATCH_S = 0.01


class _WriterThread(threading.Thread):
    """Owns the BagWriter: adds topics and writes messages from a queue, polls chunk age.

    Items are ``(topic_index, log_time_ns, data)`` or ``('add', index, name, msgtype, qos)``.
    After a write error it keeps draining the queue, counting what it drops.
    """

    def __init__(self, writer: BagWriter) -> None:
        super().__init__(name='bag-writer', daemon=True)
        self.writer = writer
        self.queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.error: str | None = None
        self.dropped = 0
        self.written: list[int] = []
        self.max_gap_ns: list[int] = []
        self._last_ns: list[int] = []
        self.max_backlog = 0
        self.closed = threading.Event()

    def run(self) -> None:
        get = self.queue.get
        writer = self.writer
        try:
            while True:
                try:
                    item = get(timeout=0.05)
                except queue.Empty:
                    self._poll()
                    continue
                if item is _STOP:
                    break
                self._handle(item, writer)
                backlog = self.queue.qsize()
                self.max_backlog = max(self.max_backlog, backlog)
                for _ in range(backlog):
                    item = get()
                    if item is _STOP:
                        self._finish()
                        return
                    self._handle(item, writer)
                self._poll()
                time.sleep(WRITER_BATCH_S)
        finally:
            if not self.closed.is_set():
                self._finish()

    def _handle(self, item: Any, writer: BagWriter) -> None:
        if len(item) == 5:
            _, index, name, msgtype, qos = item
            while len(self.written) <= index:
                self.written.append(0)
                self.max_gap_ns.append(0)
                self._last_ns.append(0)
            if self.error is None:
                try:
                    writer.add_topic(name, msgtype, qos=qos)
                except BagError as err:
                    self.error = str(err)
            return
        index, log_time_ns, data = item
        if self.error is not None:
            self.dropped += 1
            return
        try:
            writer.write(index, log_time_ns, data)
        except BagError as err:
            self.error = str(err)
            self.dropped += 1
            return
        self.written[index] += 1
        last = self._last_ns[index]
        if last and log_time_ns - last > self.max_gap_ns[index]:
            self.max_gap_ns[index] = log_time_ns - last
        self._last_ns[index] = log_time_ns

    def _poll(self) -> None:
        if self.error is None:
            try:
                self.writer.poll()
            except BagError as err:
                self.error = str(err)

    def _finish(self) -> None:
        try:
            if self.error is None:
                self.writer.close()
            else:
                self.writer.abort()
        except BagError as err:
            self.error = self.error or str(err)
        finally:
            self.closed.set()

    def stop(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, close the bag (metadata.yaml), and wait for it."""
        self.queue.put(_STOP)
        self.join(timeout_s)


# -- the node --------------------------------------------------------------------------------


class _Topic:
    """Bookkeeping of one recorded topic (updated in the executor thread)."""

    __slots__ = ('incompatible', 'index', 'lost', 'msgtype', 'name', 'subscription')

    def __init__(self, index: int, name: str, msgtype: str) -> None:
        self.index = index
        self.name = name
        self.msgtype = msgtype
        self.lost = 0
        self.incompatible = 0
        self.subscription: Any = None


class BagRecorderNode(Node):
    """Discovers, subscribes raw and records topics; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._read_parameters()
        _check_declared(self)  # before the target exists: a typo must not leave an empty bag
        self.output = self._target_path()
        options = WriterOptions(
            compression=self._compression,
            chunk_max_bytes=self._chunk_max_bytes,
            chunk_max_age_ns=int(self._chunk_max_age_s * 1e9),
            split_max_bytes=self._split_max_bytes,
            split_max_duration_ns=int(self._split_max_duration_s * 1e9),
            fsync=self._fsync,
        )
        self._definitions = MessageDefinitionSource()
        writer = BagWriter(self.output, options=options, definitions=self._definitions,
                           custom_data={'recorder': 'dlr_hand_control bag_recorder'})
        try:
            writer.open()
        except BagError as err:
            raise RecorderConfigError(str(err)) from err
        self._writer_thread = _WriterThread(writer)
        self._writer_thread.start()
        self._topics: dict[str, _Topic] = {}
        self._received: list[int] = []
        self._skipped: dict[str, str] = {}
        self._lost_events_supported = True
        self._started_ns = time.monotonic_ns()
        self.finished = False
        self.exit_code = 0
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self._stamped: list[bool] = []  # per topic index: carries_stamp()
        self._before_clock: list[tuple[int, bytes]] = []  # unstamped, before the first /clock
        self._stamped_before_clock = 0
        steady = steady_clock()  # timers keep running while simulation time stands still
        self._discovery_timer = self.create_timer(self._discovery_period_s, self._discover,
                                                  clock=steady)
        self._watch_timer = self.create_timer(0.2, self._watch, clock=steady)
        self._diagnostics = DiagnosticsPublisher(self, self._collect_diagnostics,
                                                 rate_hz=self._diagnostics_rate_hz, clock=steady)
        self.get_logger().info(f'recording into {self.output} (topics: {self._selection()})')
        self._discover()

    # -- configuration ---------------------------------------------------------------------

    def _read_parameters(self) -> None:
        self._output_param = str(_declare(
            self, 'output', '', 'bag directory to create; empty: <bags_dir>/<name>-<time>'))
        self._name = str(_declare(self, 'name', 'hand', 'bag name prefix (default target)'))
        self._bags_dir = str(_declare(self, 'bags_dir', 'bags',
                                      'directory of default targets'))
        self._explicit = declare_string_list(
            self, 'topics', (), 'record exactly these topics (empty: use the prefixes)')
        self._prefixes = declare_string_list(
            self, 'include_prefixes', ('/hand', '/glove'),
            'record every topic under these namespaces')
        self._extra = declare_string_list(
            self, 'include_topics', ('/diagnostics', '/clock'), 'record these topics too')
        self._exclude = set(declare_string_list(self, 'exclude_topics', (),
                                                'never record these topics'))
        self._discovery_period_s = float(_declare(
            self, 'discovery_period_s', 0.5, 'topic discovery period [s]'))
        compression = str(_declare(self, 'compression', 'zstd', 'chunk compression: zstd|none'))
        self._chunk_max_bytes = int(_declare(self, 'chunk_max_bytes', 1 << 20,
                                             'close a chunk at this size [B] (<= 1 MiB)'))
        self._chunk_max_age_s = float(_declare(
            self, 'chunk_max_age_s', 0.5, 'close a chunk when its first message is this old [s]'))
        self._split_max_bytes = int(_declare(self, 'split_max_bytes', 0,
                                             'new .mcap file at this size [B]; 0: never'))
        self._split_max_duration_s = float(_declare(
            self, 'split_max_duration_s', 0.0, 'new .mcap file after this long [s]; 0: never'))
        self._fsync = bool(_declare(self, 'fsync', True, 'fsync every closed chunk'))
        self._depth = int(_declare(self, 'queue_depth', 10000, 'subscription history depth'))
        self._diagnostics_rate_hz = float(_declare(self, 'diagnostics_rate_hz', 1.0,
                                                   '/diagnostics rate [Hz]'))
        self._max_duration_s = float(_declare(
            self, 'max_duration_s', 0.0, 'stop and finalise after this long [s]; 0: never'))
        problems = []
        if compression not in {'zstd', 'none'}:
            problems.append(f"compression must be 'zstd' or 'none', got {compression!r}")
        self._compression = (ChunkCompression.ZSTD if compression == 'zstd'
                             else ChunkCompression.NONE)
        if not 1 <= self._chunk_max_bytes <= 1 << 20:
            problems.append(f'chunk_max_bytes must be in [1, 1048576], got '
                            f'{self._chunk_max_bytes}')
        for name, value in (('discovery_period_s', self._discovery_period_s),
                            ('diagnostics_rate_hz', self._diagnostics_rate_hz)):
            if value <= 0.0:
                problems.append(f'{name} must be > 0, got {value}')
        for name, value in (('chunk_max_age_s', self._chunk_max_age_s),
                            ('split_max_bytes', self._split_max_bytes),
                            ('split_max_duration_s', self._split_max_duration_s),
                            ('max_duration_s', self._max_duration_s)):
            if value < 0:
                problems.append(f'{name} must be >= 0, got {value}')
        if self._depth < 1:
            problems.append(f'queue_depth must be >= 1, got {self._depth}')
        if problems:
            msg = f'{NODE_NAME}: ' + '; '.join(problems)
            raise RecorderConfigError(msg)

    def _target_path(self) -> Path:
        if self._output_param:
            return Path(self._output_param)
        stamp = datetime.now().strftime('%Y%m%d-%H%M%S')  # local time in bag names
        return Path(self._bags_dir) / f'{self._name}-{stamp}'

    def _selection(self) -> str:
        if self._explicit:
            return ', '.join(self._explicit)
        return ', '.join([f'{p}/*' for p in self._prefixes] + self._extra)

    def wanted(self, topic: str) -> bool:
        """Whether ``topic`` is in the configured set."""
        if topic in self._exclude:
            return False
        if self._explicit:
            return topic in self._explicit
        if topic in self._extra:
            return True
        return any(topic == p or topic.startswith(p.rstrip('/') + '/') for p in self._prefixes)

    # -- discovery -------------------------------------------------------------------------

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._topics or topic in self._skipped or not self.wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # no publisher yet: its offered QoS is unknown
            self._subscribe(topic, types, publishers)

    def _subscribe(self, topic: str, types: Sequence[str],
                   publishers: Sequence[TopicEndpointInfo]) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{topic} has several types {list(types)}; '
                                      f'recording {msgtype}')
        try:
            msg_class = import_message_type(msgtype)
            self._definitions.get(msgtype)
        except (ImportError, AttributeError, BagError) as err:
            reason = f'type {msgtype} unavailable: {err}'
            self._skipped[topic] = reason
            self.get_logger().warning(f'not recording {topic}: {reason}')
            return
        offered = [p.qos_profile for p in publishers]
        index = len(self._topics)
        entry = _Topic(index, topic, msgtype)
        self._received.append(0)
        self._stamped.append(carries_stamp(msg_class))
        self._writer_thread.queue.put(('add', index, topic, msgtype,
                                       [to_bag_qos(p) for p in offered]))
        qos = subscription_qos(offered, self._depth)
        callback = self._make_callback(index)
        events = SubscriptionEventCallbacks(
            message_lost=lambda status, e=entry: self._on_message_lost(e, status),
            incompatible_qos=lambda status, e=entry: self._on_incompatible(e, status),
        )
        try:
            entry.subscription = self.create_subscription(
                msg_class, topic, callback, qos, raw=True, event_callbacks=events)
        except UnsupportedEventTypeError:
            self._lost_events_supported = False
            entry.subscription = self.create_subscription(msg_class, topic, callback, qos,
                                                          raw=True)
        self._topics[topic] = entry
        self.get_logger().info(
            f'recording {topic} ({msgtype}, {qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()}, {len(publishers)} publisher(s))')

    def _make_callback(self, index: int) -> Callable[[bytes], None]:
        put = self._writer_thread.queue.put
        received = self._received
        if self._use_sim_time:
            clock = self.get_clock()

            def on_message_sim(data: bytes) -> None:
                received[index] += 1
                now_ns = clock.now().nanoseconds
                if now_ns <= 0:
                    self._before_first_clock(index, data)
                    return
                if self._before_clock:
                    self._flush_before_clock(now_ns)
                put((index, now_ns, data))

            return on_message_sim
        now_ns = time.time_ns

        def on_message(data: bytes) -> None:
            put((index, now_ns(), data))
            received[index] += 1

        return on_message

    def _before_first_clock(self, index: int, data: bytes) -> None:
        """A message received while the sim clock still reads 0: its own stamp, or wait."""
        if self._stamped[index]:
            try:
                stamp_ns = read_stamp_ns(data)
            except BagError:
                stamp_ns = 0
            if stamp_ns > 0:
                if self._stamped_before_clock == 0:
                    self.get_logger().info(
                        'use_sim_time: messages arrive before the first /clock; logging them '
                        'at their header stamps')
                self._stamped_before_clock += 1
                self._writer_thread.queue.put((index, stamp_ns, data))
                return
        self._before_clock.append((index, data))

    def _flush_before_clock(self, clock_ns: int) -> None:
        """Write the messages that waited for a clock reading, at ``clock_ns``."""
        pending, self._before_clock = self._before_clock, []
        put = self._writer_thread.queue.put
        for index, data in pending:
            put((index, clock_ns, data))
        if clock_ns > 0:
            self.get_logger().info(f'use_sim_time: {len(pending)} message(s) without a stamp '
                                   'from before the first /clock logged at '
                                   f'{clock_ns / 1e9:.3f} s')
        else:
            self.get_logger().warning(f'use_sim_time: no /clock ever ran; {len(pending)} '
                                      'message(s) without a stamp logged at time 0')

    def _on_message_lost(self, entry: _Topic, status: Any) -> None:
        change = int(status.total_count_change)
        if change <= 0:  # the middleware also reports events that lost nothing new
            return
        entry.lost += change
        self.get_logger().warning(f'{entry.name}: the middleware lost '
                                  f'{status.total_count_change} message(s) '
                                  f'({status.total_count} in all)')

    def _on_incompatible(self, entry: _Topic, status: Any) -> None:
        entry.incompatible = int(status.total_count)
        self.get_logger().warning(f'{entry.name}: a publisher offers incompatible QoS '
                                  f'(policy {status.last_policy_kind}); its messages are not '
                                  'recorded')

    # -- supervision -----------------------------------------------------------------------

    def _watch(self) -> None:
        if self._before_clock:
            now_ns = self.get_clock().now().nanoseconds
            if now_ns > 0:
                self._flush_before_clock(now_ns)
        thread = self._writer_thread
        if thread.error is not None and self.exit_code == 0:
            self.get_logger().error(f'writing the bag failed: {thread.error}; stopping')
            self.exit_code = 1
            self.finished = True
        if self._max_duration_s and (
                time.monotonic_ns() - self._started_ns >= self._max_duration_s * 1e9):
            self.get_logger().info(f'max_duration_s={self._max_duration_s} reached; stopping')
            self.finished = True

    def _collect_diagnostics(self) -> list[DiagnosticStatus]:
        thread = self._writer_thread
        lost = sum(t.lost for t in self._topics.values())
        values: list[tuple[str, Any]] = [
            ('output', str(self.output)),
            ('topics', len(self._topics)),
            ('received', sum(self._received)),
            ('written', sum(thread.written)),
            ('queue backlog', thread.queue.qsize()),
            ('bytes on disk', thread.writer.bytes_on_disk),
            ('message_lost events', lost if self._lost_events_supported else 'unsupported'),
            ('writer dropped', thread.dropped),
        ]
        for entry in self._topics.values():
            index = entry.index
            written = thread.written[index] if index < len(thread.written) else 0
            gap_ms = (thread.max_gap_ns[index] / 1e6) if index < len(thread.max_gap_ns) else 0
            values.append((entry.name, f'received {self._received[index]}, written {written}, '
                                       f'lost {entry.lost}, max gap {gap_ms:.1f} ms'))
        for topic, reason in self._skipped.items():
            values.append((topic, f'not recorded: {reason}'))
        if thread.error is not None:
            level, message = ERROR, f'writing failed: {thread.error}'
        elif lost or thread.dropped or self._skipped:
            level, message = WARN, f'recording; {lost + thread.dropped} message(s) lost'
        else:
            level, message = OK, f'recording {len(self._topics)} topic(s)'
        return [diagnostic_status(f'{NODE_NAME}: {self.get_name()}', level, message, values)]

    # -- shutdown --------------------------------------------------------------------------

    def on_shutdown(self) -> None:
        """Write the queued messages, finalise the bag and print the summary line."""
        thread = self._writer_thread
        if self._before_clock:  # never lose them, even without any clock
            self._flush_before_clock(max(self.get_clock().now().nanoseconds, 0))
        thread.stop()
        received = sum(self._received)
        written = sum(thread.written)
        lost_events = sum(t.lost for t in self._topics.values())
        elapsed_s = (time.monotonic_ns() - self._started_ns) / 1e9
        per_topic = ', '.join(
            f'{t.name} {thread.written[t.index] if t.index < len(thread.written) else 0}'
            for t in self._topics.values())
        size_mb = sum(f.stat().st_size for f in self.output.glob('*.mcap')) / 1e6
        state = 'finished' if thread.error is None else f'FAILED ({thread.error})'
        lost_text = str(lost_events) if self._lost_events_supported else 'n/a'
        print(f'{NODE_NAME}: {state} {self.output}: {written} messages on '
              f'{len(self._topics)} topics in {elapsed_s:.1f} s ({size_mb:.2f} MB); '
              f'received {received}, lost {lost_events + thread.dropped} '
              f'(message_lost events {lost_text}, writer dropped {thread.dropped}, '
              f'unwritten {received - written - thread.dropped}); {per_topic}', flush=True)
        if thread.error is not None and self.exit_code == 0:
            self.exit_code = 1


# -- running ---------------------------------------------------------------------------------


def run_events_node(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run a node on rclpy's EventsExecutor and return the process exit code.

    Like ``ros_common.run_node``, but the EventsExecutor (3x less CPU per message here) needs
    its own loop: in this rclpy its ``spin()`` neither lets Python signal handlers run nor
    returns on a context shutdown from another thread. So signals only set a flag, the loop
    spins in 0.1 s slices, and shutdown happens in this thread. SIGINT/SIGTERM or a node
    attribute ``finished`` becoming true end the loop; ``node.on_shutdown()`` is called; a
    ``ValueError`` from the constructor prints one ``[FATAL]`` line and returns 2; a node
    attribute ``exit_code`` is returned otherwise.
    """
    from rclpy.experimental import EventsExecutor

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:  # a params file rcl cannot open or parse
        print(f'[FATAL] {rcl_init_error_text(err)}', file=sys.stderr, flush=True)
        return 2
    stop = threading.Event()
    handled = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in handled}
    node: Node | None = None
    code = 0
    try:
        node = make_node()
        _check_declared(node)
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop.is_set() and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    except ValueError as err:
        print(f'[FATAL] {err}', file=sys.stderr, flush=True)
        code = 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            shutdown = getattr(node, 'on_shutdown', None)
            if callable(shutdown):
                shutdown()
            code = code or int(getattr(node, 'exit_code', 0))
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def build_parser() -> argparse.ArgumentParser:
    """``bag_recorder --help``; everything else comes as ROS parameters."""
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        description=('Record topics into a rosbag2 bag (MCAP, zstd chunks) without '
                     'deserialising them. Configure with ROS parameters: '
                     '--ros-args --params-file config/bag_recorder.yaml -p output:=DIR'),
        epilog=('parameters: output, name, bags_dir, topics, include_prefixes, '
                'include_topics, exclude_topics, discovery_period_s, compression, '
                'chunk_max_bytes, chunk_max_age_s, split_max_bytes, split_max_duration_s, '
                'fsync, queue_depth, diagnostics_rate_hz, max_duration_s, use_sim_time. '
                'SIGINT/SIGTERM finalise the bag; after a SIGKILL run `dlr-hand bag-repair`. '
                'Exit codes: 0 done, 1 write failure, 2 bad parameter or target.'),
    )
    add_realtime_priority_argument(
        parser, "beside a SCHED_FIFO control loop, a priority below the loop's keeps the "
        "recorder from starving (and the loop's RELIABLE histories from filling)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_recorder``."""
    argv = list(sys.argv if argv is None else argv)
    options = build_parser().parse_args(strip_ros_args(argv)[1:])
    note = set_realtime_priority(NODE_NAME, options.realtime_priority)
    if note:
        print(note, file=sys.stderr, flush=True)
    return run_events_node(BagRecorderNode, argv)


if __name__ == '__main__':
    sys.exit(main())
