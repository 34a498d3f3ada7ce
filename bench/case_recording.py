"""Case 4: recording the realtime suite -- messages published vs. in the bag, recorder CPU.

The suite: hand_sim + one joint_controller (both SCHED_FIFO 10) + glove_publisher +
glove_bridge + bag_recorder (config/bag_recorder.yaml: zstd chunks, fsync), 60 s.

"Published" is what an independent subscriber in this process received: it subscribes raw,
reliable, 10000 deep, to every topic the recorder records and keeps each message's
``header.stamp`` and size. Over a window that starts once both are subscribed and ends before
the nodes are stopped, every such message must be in the bag (matched by stamp and size); a
message the observer has and the bag lacks is lost. (The observer costs some CPU; it is not
part of the latency figures, which case 1 measures without it.) The recorder's own summary
line (message_lost events, writer drops) is reported too.

Baseline: rosbags' own MCAP writer (zstd chunks, as the recorder) writing the same raw
messages from memory as fast as it can; headroom = its messages/s over the recorded rate.
The bag is kept in ``bench/.work/`` for case 5.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.common import ROOT, BenchError, CpuMeter, median, ratio, target
from bench.loop import Loop, LoopSpec

if TYPE_CHECKING:
    from collections.abc import Callable

TITLE = 'Recording the realtime suite: published vs. in the bag, recorder CPU'
#: Where the all-topics bag is kept for case 5 (``BENCH_WORK_DIR`` moves it, e.g. for tests).
BAG_DIR = Path(os.environ.get('BENCH_WORK_DIR', ROOT / 'bench' / '.work')) / 'all-topics'
RECORDER_CORES_TARGET = 0.4
_HEADERLESS = frozenset({'std_msgs/msg/String'})
_SUMMARY = re.compile(r'bag_recorder: (finished|FAILED).*?received (\d+), lost (\d+)')


def _stamp(data: bytes) -> int:
    sec = int.from_bytes(data[4:8], 'little', signed=True)
    nanosec = int.from_bytes(data[8:12], 'little')
    return sec * 1_000_000_000 + nanosec


class Observer:
    """Raw subscriptions to every recorded topic; a hash of each message received in a window."""

    def __init__(self, loop: Loop) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from dlr_hand_control.bag_recorder import import_message_type

        assert loop.monitor is not None
        self._node = loop.monitor.node
        self._qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        self._import = import_message_type
        self._lock = threading.Lock()
        self.counts: Counter[tuple[str, int]] = Counter()
        self.per_topic: Counter[str] = Counter()
        self.topics: dict[str, str] = {}
        self.samples: dict[tuple[str, int], bytes] = {}
        self.recording = False

    def subscribe(self, topics: dict[str, str]) -> None:
        """Subscribe to ``topics`` (name: type) not subscribed yet."""
        for topic, msgtype in topics.items():
            if topic in self.topics:
                continue
            self.topics[topic] = msgtype
            self._node.create_subscription(self._import(msgtype), topic,
                                           self._callback(topic), self._qos, raw=True)

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            if self.recording:
                key = (topic, hash(data))
                with self._lock:
                    self.counts[key] += 1
                    self.per_topic[topic] += 1
                    if topic == '/diagnostics':  # kept to name a lost one (2 Hz per node)
                        self.samples[key] = data
        return on_message


def wanted(topic: str) -> bool:
    """The recorder's selection in config/bag_recorder.yaml (/hand/*, /glove/*, ...)."""
    return (topic.startswith(('/hand/', '/glove/')) or topic in {'/diagnostics', '/clock'})


def _graph_topics(loop: Loop) -> dict[str, str]:
    assert loop.monitor is not None
    return {name: types[0] for name, types in loop.monitor.node.get_topic_names_and_types()
            if wanted(name)}


def _read_bag(path: Path) -> tuple[list[tuple[str, str, int, bytes]], Counter[tuple[str, int]]]:
    """Every message of a bag, raw: (topic, type, log time, bytes); and their hashes."""
    from rosbags.highlevel import AnyReader

    rows: list[tuple[str, str, int, bytes]] = []
    hashes: Counter[tuple[str, int]] = Counter()
    with AnyReader([path]) as reader:
        for connection, timestamp, data in reader.messages():
            raw = bytes(data)
            rows.append((connection.topic, connection.msgtype, timestamp, raw))
            hashes[(connection.topic, hash(raw))] += 1
    return rows, hashes


def rosbags_write_rate(rows: list[tuple[str, str, int, bytes]], out: Path) -> float:
    """Messages/s of rosbags' MCAP writer (zstd chunks) writing ``rows`` from memory."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    shutil.rmtree(out, ignore_errors=True)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    started = time.perf_counter()
    writer.open()
    connections: dict[str, Any] = {}
    write = writer.write
    for topic, msgtype, timestamp, data in rows:
        connection = connections.get(topic)
        if connection is None:
            connection = writer.add_connection(topic, msgtype, typestore=typestore)
            connections[topic] = connection
        write(connection, timestamp, data)
    writer.close()
    return len(rows) / (time.perf_counter() - started)


def record(duration_s: float, work: Path, bag_dir: Path, log: Callable[[str], None], *,
           smoke: bool = False) -> dict[str, Any]:
    """Run the suite with the recorder for ``duration_s``; counts, CPU and the bag summary.

    Smoke runs use normal scheduling for every node: on a machine loaded by other work, a
    recorder at normal priority beside the SCHED_FIFO loop gets too little CPU to finish
    within the smoke budget (the full run measures exactly that, with SCHED_FIFO).
    """
    shutil.rmtree(bag_dir, ignore_errors=True)
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    fifo = {'priority': 0, 'controller_priority': 0} if smoke else {}
    spec = LoopSpec(controllers='one', recorder=True, glove=True, **fifo)
    log(f'recording: {spec.label}, {duration_s:g} s')
    loop = Loop(spec, work, bag_dir)
    observer = Observer(loop)
    try:
        # Both sides subscribed to every topic the recorder records (discovery: 0.5 s).
        deadline = time.monotonic() + 20.0
        while True:
            topics = _graph_topics(loop)
            observer.subscribe(topics)
            status = loop.monitor.get('bag_recorder: bag_recorder') if loop.monitor else None
            if status is not None and int(status.values.get('topics', 0)) >= len(topics) >= 8:
                break
            if time.monotonic() > deadline:
                msg = f'recorder or observer did not subscribe every topic: {sorted(topics)}'
                raise BenchError(msg)
            time.sleep(0.5)
        time.sleep(1.0)  # the observer's subscriptions match
        meter = CpuMeter({'bag_recorder': loop.suite.processes['bag_recorder'].pid})
        meter.start()
        observer.recording = True
        time.sleep(duration_s)
        observer.recording = False
        cores = meter.stop()['bag_recorder']
        loop.suite.check_alive()
    finally:
        codes = loop.close()
    summary = _SUMMARY.search(loop.suite.log('bag_recorder'))
    if codes.get('bag_recorder') != 0 or summary is None:
        msg = (f'bag_recorder ended with {codes.get("bag_recorder")} (-9: it had not '
               'finalised the bag 90 s after SIGINT: starved of CPU):\n'
               f'{loop.suite.log("bag_recorder")[-2000:]}')
        raise BenchError(msg)
    return {'observer': observer, 'recorder_cores': cores,
            'recorder_reported_lost': int(summary.group(3)), 'duration_s': duration_s}


def _own_diagnostics(observer: Observer, missing: Counter[tuple[str, int]],
                     ) -> set[tuple[str, int]]:
    """Missing /diagnostics messages that are the recorder's own status.

    The recorder does not receive (so does not record) what it publishes itself; those are not
    messages lost from the suite, and are reported apart.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    own = set()
    for key in missing:
        data = observer.samples.get(key)
        if data is None:
            continue
        msg = deserialize_message(data, DiagnosticArray)
        if msg.status and all(status.name.startswith('bag_recorder:') for status in msg.status):
            own.add(key)
    return own


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 4 (see the module docstring)."""
    duration_s = 3.0 if smoke else 60.0
    with tempfile.TemporaryDirectory(prefix='bench-recording-') as tmp:
        work = Path(tmp)
        recorded = record(duration_s, work / 'suite', BAG_DIR, log, smoke=smoke)
        log('reading the bag back')
        rows, bag_hashes = _read_bag(BAG_DIR)
        observer: Observer = recorded['observer']
        missing = observer.counts - bag_hashes  # Counter subtraction keeps positives only
        own = _own_diagnostics(observer, missing)
        own_count = sum(missing.pop(key) for key in own)
        lost_by_topic: Counter[str] = Counter()
        for (topic, _), count in missing.items():
            lost_by_topic[topic] += count
        bag_by_topic = Counter(topic for topic, _, _, _ in rows)
        times = [timestamp for _, _, timestamp, _ in rows]
        span_s = (max(times) - min(times)) / 1e9 if len(times) > 1 else float('nan')
        recorded_rate = len(rows) / span_s
        repeats = max(1, min(repeats, 1) if smoke else repeats)
        log(f'baseline: rosbags MCAP writer, {len(rows)} messages from memory, {repeats}×')
        write_rates = [rosbags_write_rate(rows, work / f'rosbags-{index}')
                       for index in range(repeats)]
    (BAG_DIR.parent / 'all-topics.json').write_text(json.dumps(
        {'messages': len(rows), 'duration_s': duration_s, 'smoke': smoke}))
    metrics: dict[str, float] = {
        'recorder_cpu_cores': recorded['recorder_cores'],
        'recorded_messages_per_s': recorded_rate,
        'bag_messages': float(len(rows)),
        'observed_messages': float(sum(observer.per_topic.values())),
        'lost_messages': float(sum(lost_by_topic.values())),
        'recorder_reported_lost': float(recorded['recorder_reported_lost']),
        'recorder_own_diagnostics_not_in_bag': float(own_count),
    }
    for topic in sorted(observer.topics):
        key = topic.strip('/').replace('/', '_')
        metrics[f'published.{key}'] = float(observer.per_topic[topic])
        metrics[f'in_bag.{key}'] = float(bag_by_topic[topic])
        metrics[f'lost.{key}'] = float(lost_by_topic[topic])
    baseline = {'rosbags_write_messages_per_s': median(write_rates)}
    ratios = {'headroom': ratio(baseline['rosbags_write_messages_per_s'], recorded_rate)}
    return {
        'case': 'recording', 'title': TITLE, 'metrics': metrics, 'baseline': baseline,
        'ratios': ratios,
        'targets': [
            target('messages lost (published in the window, not in the bag)',
                   metrics['lost_messages'] + metrics['recorder_reported_lost'], '<=', 0.0,
                   'messages'),
            target('bag_recorder CPU', metrics['recorder_cpu_cores'], '<=',
                   RECORDER_CORES_TARGET, 'cores',
                   baseline=baseline['rosbags_write_messages_per_s'], ratio=ratios['headroom']),
        ],
        'notes': [
            f'{duration_s:g} s window; published = received by an independent raw subscriber '
            'in the window (in_bag counts the whole bag, which starts earlier)',
            'lost = such messages (matched by content hash) missing from the bag, plus the '
            "recorder's own message_lost/writer-drop count",
            f'bag kept in {BAG_DIR} for the analysis case',
            f"the recorder's own /diagnostics are not in its bag ({own_count} in the window); "
            'not counted as lost',
        ],
    }
