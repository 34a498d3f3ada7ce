"""``bag_player``: replays a bag's messages with their recorded timing, without deserialising.

Messages are published as the recorded CDR bytes (``Publisher.publish(bytes)``) at
``(log_time - start) / rate`` after the start, in log-time order over all selected topics.
Options: ``loop``, ``start_offset`` [s of bag time], ``topics`` (include; empty = all),
``exclude_topics``, ``remap`` (``['/a:=/b']``), ``publish_clock`` (``/clock`` from bag time at
``clock_rate_hz``, so nodes with ``use_sim_time`` follow the replay; a recorded ``/clock`` is
then not replayed), ``use_sim_time`` (the other way round: the replay is paced by a ``/clock``
that someone else publishes, e.g. a lockstep ``hand_sim``, so a recorded glove stream drives a
simulated hand at its own speed), ``restamp`` (``header.stamp`` of header-first messages moved
onto the playback clock, by the same offset and rate as the publish times). Each topic's
publisher uses the QoS its recorded publishers offered (reliability, durability, depth from
``offered_qos_profiles``). Progress is logged every
``progress_period_s``; the node prints a summary line and exits when done unless looping.

Usage::

    bag_player bags/run1 --ros-args -p rate:=2.0 -p "topics:=[/glove/joint_states]"
"""

from __future__ import annotations

import argparse
import itertools
import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosgraph_msgs.msg import Clock

from dlr_hand_control.bag import BagError, BagReader, read_stamp_ns, with_stamp_ns
from dlr_hand_control.bag_recorder import (
    _declare,
    declare_string_list,
    import_message_type,
    run_events_node,
)
from dlr_hand_control.ros_common import DEFAULT_QOS, ns_to_stamp, strip_ros_args

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.publisher import Publisher
    from rosbags.interfaces import Qos

    from dlr_hand_control.bag import BagInfo

NODE_NAME = 'bag_player'
#: A message due within this time [ns] is published now: sleeping for less is not precise.
_EARLY_NS = 200_000


class PlayerConfigError(ValueError):
    """A parameter or the bag is unusable; the node stops at start (exit code 2)."""


def parse_remaps(entries: Sequence[str]) -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b'}``.

    Raises:
        PlayerConfigError: An entry is not ``FROM:=TO`` with both names absolute.
    """
    remaps: dict[str, str] = {}
    for entry in entries:
        source, sep, target = entry.partition(':=')
        if not sep or not source.startswith('/') or not target.startswith('/'):
            msg = f"{NODE_NAME}: remap entry {entry!r} is not '/from:=/to'"
            raise PlayerConfigError(msg)
        remaps[source] = target
    return remaps


def publisher_qos(offered: Sequence[Qos]) -> QoSProfile:
    """The QoS to replay a topic with, from what its recorded publishers offered.

    RELIABLE/TRANSIENT_LOCAL only when every recorded publisher offered it, the largest depth;
    without recorded QoS, the ROS default (reliable, volatile, depth 10).
    """
    if not offered:
        return QoSProfile(depth=10)
    reliable = all(q.reliability == QosReliability.RELIABLE for q in offered)
    transient = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    depth = max((int(q.depth) for q in offered), default=10) or 10
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE),
    )


@dataclass
class _Stats:
    """Playback counters (written by the playback thread, read for progress)."""

    published: int = 0
    loops: int = 0
    bag_time_ns: int = 0
    max_late_ns: int = 0
    sum_late_ns: int = 0
    unstampable: int = 0


def _header_first(info: BagInfo, topic: str) -> bool:
    """Whether the topic's messages start with a ``std_msgs/Header`` (restampable)."""
    try:
        msg_class = import_message_type(info.topics[topic].msgtype)
    except (ImportError, AttributeError):
        return False
    fields = list(msg_class.get_fields_and_field_types().items())
    return bool(fields) and fields[0] == ('header', 'std_msgs/Header')


class BagPlayerNode(Node):
    """Replays a bag; see the module docstring."""

    def __init__(self, bag: str | None = None) -> None:
        super().__init__(NODE_NAME)
        bag_param = str(_declare(self, 'bag', '', 'bag directory to play'))
        self._rate = float(_declare(self, 'rate', 1.0, 'playback speed factor (> 0)'))
        self._loop = bool(_declare(self, 'loop', False, 'start over at the end'))
        self._start_offset_s = float(_declare(self, 'start_offset', 0.0,
                                              'skip this much bag time at the start [s]'))
        include = declare_string_list(self, 'topics', (), 'play only these (empty: all)')
        exclude = set(declare_string_list(self, 'exclude_topics', (), 'never play these'))
        remap_entries = declare_string_list(self, 'remap', (), "['/from:=/to', ...]")
        self._publish_clock = bool(_declare(self, 'publish_clock', False,
                                            'publish /clock from bag time'))
        self._clock_rate_hz = float(_declare(self, 'clock_rate_hz', 100.0,
                                             '/clock rate [Hz of wall time]'))
        self._delay_s = float(_declare(self, 'delay_s', 0.5,
                                       'wait before the first message [s] (discovery)'))
        self._wait_for_subscribers = bool(_declare(
            self, 'wait_for_subscribers', False, 'wait until every topic has a subscriber'))
        self._wait_timeout_s = float(_declare(self, 'wait_timeout_s', 10.0,
                                              'longest wait for subscribers [s]'))
        self._progress_period_s = float(_declare(self, 'progress_period_s', 1.0,
                                                 'progress log period [s]; 0: off'))
        self._restamp = bool(_declare(self, 'restamp', False,
                                      'move header stamps onto the playback clock'))
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self.bag = bag or bag_param
        self._check_parameters()
        remaps = parse_remaps(remap_entries)
        try:
            with BagReader(self.bag) as reader:
                self.info: BagInfo = reader.info
        except BagError as err:
            msg = f'{NODE_NAME}: {err}'
            raise PlayerConfigError(msg) from err
        duration_s = self.info.duration_ns / 1e9
        if self._start_offset_s and self._start_offset_s >= duration_s:
            msg = (f'{NODE_NAME}: start_offset {self._start_offset_s} s is not inside the bag '
                   f'({duration_s:.3f} s long)')
            raise PlayerConfigError(msg)
        missing = [t for t in include if t not in self.info.topics]
        if missing:
            self.get_logger().warning(f'not in {self.bag}: {", ".join(missing)}')
        selected = [t for t in self.info.topics
                    if (not include or t in include) and t not in exclude
                    and not (self._publish_clock and t == '/clock')]
        if not selected:
            msg = f'{NODE_NAME}: no topic of {self.bag} is selected for playing'
            raise PlayerConfigError(msg)
        self._outputs: dict[str, Publisher] = {}
        for topic in selected:
            topic_info = self.info.topics[topic]
            try:
                msg_class = import_message_type(topic_info.msgtype)
            except (ImportError, AttributeError) as err:
                self.get_logger().warning(f'not playing {topic}: type {topic_info.msgtype} '
                                          f'unavailable ({err})')
                continue
            target = remaps.get(topic, topic)
            self._outputs[topic] = self.create_publisher(
                msg_class, target, publisher_qos(topic_info.qos))
            arrow = f' -> {target}' if target != topic else ''
            self.get_logger().info(f'playing {topic}{arrow} ({topic_info.msgtype}, '
                                   f'{topic_info.message_count} messages)')
        self._clock_publisher = (self.create_publisher(Clock, '/clock', DEFAULT_QOS)
                                 if self._publish_clock else None)
        self._restamp_topics = {topic for topic in self._outputs
                                if self._restamp and _header_first(self.info, topic)}
        self._sim_now_ns = 0
        self._sim_clock = threading.Condition()
        if self._sim_time:
            self.create_subscription(Clock, '/clock', self._on_clock, DEFAULT_QOS)
        self._stats = _Stats()
        self._stop = threading.Event()
        self.finished = False
        self.exit_code = 0
        self._error: str | None = None
        self._started_s = time.monotonic()
        self._thread = threading.Thread(target=self._play, name='bag-play', daemon=True)
        self._thread.start()
        if self._progress_period_s > 0:
            self.create_timer(self._progress_period_s, self._log_progress)

    def _check_parameters(self) -> None:
        problems = []
        if not self.bag:
            problems.append('no bag given (argument BAG or parameter bag)')
        if self._rate <= 0.0:
            problems.append(f'rate must be > 0, got {self._rate}')
        if self._start_offset_s < 0.0:
            problems.append(f'start_offset must be >= 0, got {self._start_offset_s}')
        if self._clock_rate_hz <= 0.0:
            problems.append(f'clock_rate_hz must be > 0, got {self._clock_rate_hz}')
        if self._delay_s < 0.0 or self._wait_timeout_s < 0.0:
            problems.append('delay_s and wait_timeout_s must be >= 0')
        if self._publish_clock and self._sim_time:
            problems.append('publish_clock and use_sim_time exclude each other (the player '
                            'would follow its own /clock)')
        if self._publish_clock and self._restamp:
            problems.append('restamp and publish_clock exclude each other (with publish_clock '
                            'the recorded stamps already match the replayed /clock)')
        if problems:
            msg = f'{NODE_NAME}: ' + '; '.join(problems)
            raise PlayerConfigError(msg)

    # -- playback thread -------------------------------------------------------------------

    def _play(self) -> None:
        try:
            self._wait_for_matches()
            if self._stop.wait(self._delay_s):
                return
            while not self._stop.is_set():
                self._play_once()
                self._stats.loops += 1
                if not self._loop:
                    break
        except BagError as err:
            self._error = str(err)
        finally:
            self.finished = True

    def _wait_for_matches(self) -> None:
        if not self._wait_for_subscribers:
            return
        deadline = time.monotonic() + self._wait_timeout_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self._outputs.values()):
                return
            time.sleep(0.05)
        idle = [t for t, p in self._outputs.items() if p.get_subscription_count() == 0]
        if idle:
            self.get_logger().warning(f'no subscriber after {self._wait_timeout_s} s on '
                                      f'{", ".join(idle)}; playing anyway')

    def _on_clock(self, msg: Clock) -> None:
        with self._sim_clock:
            self._sim_now_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
            self._sim_clock.notify_all()

    def _wait_sim(self, due_ns: int) -> bool:
        """Block until the external /clock reaches ``due_ns``; False when stopping."""
        with self._sim_clock:
            while self._sim_now_ns < due_ns:
                if self._stop.is_set():
                    return False
                self._sim_clock.wait(0.1)
        return not self._stop.is_set()

    def _play_once(self) -> None:
        stats = self._stats
        start_ns = self.info.start_ns + int(self._start_offset_s * 1e9)
        rate = self._rate
        publishers = self._outputs
        with BagReader(self.bag) as reader:
            records = reader.records(list(publishers), start_ns=start_ns)
            first = next(records, None)
            if first is None:
                return
            if self._sim_time:
                if not self._wait_sim(1):  # the first /clock: sim time starts somewhere
                    return
                clock0 = self._sim_now_ns
            else:
                clock0 = time.monotonic_ns()
            # Restamped headers move by the offset between bag time and the node's clock (sim
            # time under use_sim_time, else system time), at the playback rate.
            stamp0 = self.get_clock().now().nanoseconds
            self._next_clock_wall = clock0
            for record in itertools.chain((first,), records):
                due = clock0 + int((record.log_time_ns - start_ns) / rate)
                if not (self._wait_sim(due) if self._sim_time else self._wait_wall(
                        due, clock0, start_ns, record.log_time_ns)):
                    return
                data = record.data
                if record.topic in self._restamp_topics:
                    try:
                        old_ns = read_stamp_ns(data)
                        data = with_stamp_ns(data, max(0, stamp0 + int(
                            (old_ns - start_ns) / rate)))
                    except BagError as err:
                        stats.unstampable += 1
                        self.get_logger().warning(
                            f'not playing a {record.topic} message that cannot be restamped: '
                            f'{err} [{stats.unstampable} so far]', throttle_duration_sec=1.0)
                        continue
                publishers[record.topic].publish(data)
                late = (self._sim_now_ns if self._sim_time else time.monotonic_ns()) - due
                stats.published += 1
                stats.bag_time_ns = record.log_time_ns
                stats.sum_late_ns += late
                stats.max_late_ns = max(stats.max_late_ns, late)
            if self._clock_publisher is not None and stats.bag_time_ns:
                self._clock_publisher.publish(Clock(clock=ns_to_stamp(stats.bag_time_ns)))

    def _wait_wall(self, due: int, wall0: int, start_ns: int, log_time_ns: int) -> bool:
        """Sleep until monotonic ``due``, publishing /clock on the way; False when stopping."""
        clock_pub = self._clock_publisher
        clock_period_ns = int(1e9 / self._clock_rate_hz)
        while True:
            now = time.monotonic_ns()
            if clock_pub is not None and now >= self._next_clock_wall:
                bag_now = start_ns + int((now - wall0) * self._rate)
                clock_pub.publish(Clock(clock=ns_to_stamp(min(bag_now, log_time_ns))))
                self._next_clock_wall = now + clock_period_ns
            if now >= due - _EARLY_NS:
                return True
            wake = min(due, self._next_clock_wall) if clock_pub is not None else due
            if self._stop.wait(max(0.0, (wake - now) / 1e9)):
                return False

    # -- reporting -------------------------------------------------------------------------

    def _log_progress(self) -> None:
        stats = self._stats
        if not stats.published:
            return
        total_s = self.info.duration_ns / 1e9
        played_s = (stats.bag_time_ns - self.info.start_ns) / 1e9
        percent = 100.0 * played_s / total_s if total_s else 100.0
        loop = f', loop {stats.loops + 1}' if self._loop else ''
        self.get_logger().info(f'played {played_s:.1f}/{total_s:.1f} s of bag time '
                               f'({percent:.0f} %{loop}), {stats.published} messages')

    def on_shutdown(self) -> None:
        """Stop the playback thread and print the summary line."""
        self._stop.set()
        self._thread.join(5.0)
        stats = self._stats
        elapsed_s = time.monotonic() - self._started_s
        mean_late_ms = stats.sum_late_ns / stats.published / 1e6 if stats.published else 0.0
        state = 'finished' if self._error is None else f'FAILED ({self._error})'
        clock = 'sim time' if self._sim_time else 'wall time'
        skipped = f'; {stats.unstampable} not restampable' if stats.unstampable else ''
        print(f'{NODE_NAME}: {state} {self.bag}: published {stats.published} messages on '
              f'{len(self._outputs)} topics in {elapsed_s:.1f} s at rate {self._rate:g}'
              f'{f", {stats.loops} loops" if self._loop else ""}; timing ({clock}) late by '
              f'{mean_late_ms:.3f} ms mean, {stats.max_late_ns / 1e6:.3f} ms max{skipped}',
              flush=True)
        if self._error is not None:
            self.exit_code = 1


def build_parser() -> argparse.ArgumentParser:
    """``bag_player [BAG] [--help]``; everything else comes as ROS parameters."""
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        description=('Replay a rosbag2 bag with its original timing x rate, publishing the '
                     'recorded bytes. Configure with ROS parameters: --ros-args '
                     '--params-file config/bag_player.yaml -p rate:=2.0'),
        epilog=('parameters: bag, rate, loop, start_offset, topics, exclude_topics, remap, '
                'publish_clock, clock_rate_hz, delay_s, wait_for_subscribers, wait_timeout_s, '
                'progress_period_s, restamp, use_sim_time (pace by an external /clock). '
                'Exit codes: 0 done, 1 read failure, 2 bad parameter or bag.'),
    )
    parser.add_argument('bag', nargs='?', help='bag directory (overrides the bag parameter)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bag_player``."""
    argv = list(sys.argv if argv is None else argv)
    args = build_parser().parse_args(strip_ros_args(argv)[1:])

    def make_node() -> BagPlayerNode:
        return BagPlayerNode(args.bag)

    return run_events_node(make_node, argv)


if __name__ == '__main__':
    sys.exit(main())
