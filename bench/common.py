"""Shared machinery of the benchmark cases: node processes, CPU, diagnostics, histograms.

The cases start the real node executables as separate processes (as a user would), each suite
in its own leased ``ROS_DOMAIN_ID`` with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` -- the same
lease (lock files under ``/tmp/dlr_hand_ros_domains``) as the ROS tests in test/ros_helpers.py,
imported from there so benchmarks and other engineers' test runs never share a domain.

CPU per process comes from psutil (user + system time of the process and its threads over a
window, divided by the window's wall time: cores). Rates and latencies come from the nodes'
own ``/diagnostics`` (hand_sim's ``command_latency_histogram``, the controllers' ``cycles``),
read by a monitor node in this process that subscribes to nothing else, so the benchmark adds
no subscriber to the 1 kHz topics it measures.
"""

from __future__ import annotations

import importlib.util
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import psutil

from dlr_hand_sim.sim_core import decode_latency_histogram, latency_percentile_ns

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
PERIOD_NS = 1_000_000  # the hand's 1 kHz control period
FIFO_PRIORITY = 10     # as config/bringup.yaml gives hand_sim


def _ros_helpers() -> Any:
    """test/ros_helpers.py (domain lease, executable lookup), loaded by path: one lease."""
    spec = importlib.util.spec_from_file_location('_bench_ros_helpers',
                                                  ROOT / 'test' / 'ros_helpers.py')
    if spec is None or spec.loader is None:
        msg = 'test/ros_helpers.py is missing'
        raise RuntimeError(msg)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


_HELPERS = _ros_helpers()
DomainLease = _HELPERS.DomainLease
command_for: Callable[[str], list[str]] = _HELPERS.command_for


class BenchError(RuntimeError):
    """A benchmark could not be run (a node died, a timeout): the case fails with the reason."""


# -- processes -------------------------------------------------------------------------------


@dataclass
class Suite:
    """Node processes of one benchmark run in one leased ROS domain; stopped by :meth:`close`."""

    work_dir: Path
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self._lease = DomainLease()
        self.domain_id: int = self._lease.domain_id
        self.env = {**os.environ, 'ROS_DOMAIN_ID': str(self.domain_id),
                    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
                    'RCUTILS_COLORIZED_OUTPUT': '0'}

    def start(self, name: str, command: Sequence[str]) -> subprocess.Popen[bytes]:
        """Start ``command``; its output goes to ``<work_dir>/<name>.log``."""
        log_path = self.work_dir / f'{name}.log'
        with log_path.open('wb') as log:
            process = subprocess.Popen(list(command), env=self.env, cwd=ROOT, stdout=log,
                                       stderr=subprocess.STDOUT)
        self.processes[name] = process
        return process

    def start_node(self, name: str, executable: str, *args: str) -> subprocess.Popen[bytes]:
        """Start a node executable of the package (console script, else ``python -m``)."""
        return self.start(name, [*command_for(executable), *args])

    def log(self, name: str) -> str:
        """What process ``name`` printed so far."""
        return (self.work_dir / f'{name}.log').read_text(errors='replace')

    def check_alive(self) -> None:
        """Raise :class:`BenchError` with its output if a process has exited."""
        for name, process in self.processes.items():
            if process.poll() is not None:
                msg = (f'{name} exited with code {process.returncode} during the benchmark:\n'
                       f'{self.log(name)[-3000:]}')
                raise BenchError(msg)

    def pids(self) -> dict[str, int]:
        """Process ids by name."""
        return {name: process.pid for name, process in self.processes.items()}

    def stop(self, name: str, timeout_s: float = 15.0) -> int:
        """SIGINT one process (SIGKILL after ``timeout_s``); its exit code."""
        process = self.processes[name]
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        return process.returncode

    def close(self) -> None:
        """Stop every process (in reverse start order) and give the domain back."""
        try:
            for name in reversed(list(self.processes)):
                self.stop(name)
        finally:
            self._lease.release()


# -- CPU -------------------------------------------------------------------------------------


class CpuMeter:
    """CPU time [s] of processes between :meth:`start` and :meth:`stop`, as cores."""

    def __init__(self, pids: Mapping[str, int]) -> None:
        self._procs = {name: psutil.Process(pid) for name, pid in pids.items()}
        self._start: dict[str, float] = {}
        self._start_wall = 0.0
        self.cores: dict[str, float] = {}

    @staticmethod
    def _cpu_s(process: psutil.Process) -> float:
        times = process.cpu_times()
        return float(times.user + times.system)

    def start(self) -> None:
        """Begin the window."""
        self._start = {name: self._cpu_s(p) for name, p in self._procs.items()}
        self._start_wall = time.monotonic()

    def stop(self) -> dict[str, float]:
        """End the window: cores used per process (CPU seconds / wall seconds)."""
        wall = time.monotonic() - self._start_wall
        self.cores = {name: (self._cpu_s(p) - self._start[name]) / wall
                      for name, p in self._procs.items()}
        return self.cores


# -- diagnostics -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Status:
    """The latest values of one diagnostic status and when this process received it."""

    received_s: float  # time.monotonic()
    values: dict[str, str]
    stamp_s: float = 0.0  # header.stamp of the DiagnosticArray: the node's clock at publishing


class DiagMonitor:
    """Keeps the latest of every ``/diagnostics`` status of one domain (background thread)."""

    def __init__(self, domain_id: int, name: str = 'bench_monitor') -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self._lock = threading.Lock()
        self.latest: dict[str, Status] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      QoSProfile(depth=100,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.monotonic()
        stamp_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self._lock:
            for status in msg.status:
                self.latest[status.name] = Status(
                    now, {kv.key: kv.value for kv in status.values}, stamp_s)

    def get(self, name: str) -> Status | None:
        """The latest status called ``name``."""
        with self._lock:
            return self.latest.get(name)

    def wait_for(self, what: str, condition: Callable[[], bool], timeout_s: float,
                 suite: Suite | None = None) -> None:
        """Wait until ``condition()``; :class:`BenchError` after ``timeout_s`` or a dead node."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if condition():
                return
            if suite is not None:
                suite.check_alive()
            time.sleep(0.05)
        msg = f'timed out after {timeout_s:g} s waiting for {what}'
        raise BenchError(msg)

    def fresh(self, name: str, after_s: float, timeout_s: float = 5.0) -> Status:
        """The first status ``name`` received after ``after_s`` (monotonic)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            status = self.get(name)
            if status is not None and status.received_s > after_s:
                return status
            time.sleep(0.01)
        msg = f'no fresh {name!r} diagnostics within {timeout_s:g} s'
        raise BenchError(msg)

    def close(self) -> None:
        """Stop spinning and shut the context down."""
        self._stop.set()
        self._thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


# -- histograms ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Histogram:
    """A latency histogram (bins of ``bin_ns``) as counts per bin index."""

    bin_ns: int
    counts: dict[int, int]

    @classmethod
    def parse(cls, text: str) -> Histogram:
        """From hand_sim's ``command_latency_histogram`` diagnostics value."""
        bin_ns, counts = decode_latency_histogram(text)
        return cls(bin_ns, counts)

    def minus(self, earlier: Histogram) -> Histogram:
        """The samples recorded after ``earlier`` (a window of a cumulative histogram)."""
        counts = {index: count - earlier.counts.get(index, 0)
                  for index, count in self.counts.items()}
        return Histogram(self.bin_ns, {i: c for i, c in counts.items() if c > 0})

    @property
    def total(self) -> int:
        """Number of samples."""
        return sum(self.counts.values())

    def percentile_us(self, fraction: float) -> float:
        """Upper bin edge [µs] reaching ``fraction`` of the samples (NaN when empty)."""
        return latency_percentile_ns(self.bin_ns, self.counts, fraction) / 1e3

    def at_most(self, limit_ns: int) -> int:
        """Samples whose bin lies wholly at or below ``limit_ns``."""
        return sum(count for index, count in self.counts.items()
                   if (index + 1) * self.bin_ns <= limit_ns)


# -- results ---------------------------------------------------------------------------------


def median(values: Iterable[float]) -> float:
    """Median of the finite values (NaN if there are none)."""
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return math.nan
    mid = len(finite) // 2
    return finite[mid] if len(finite) % 2 else 0.5 * (finite[mid - 1] + finite[mid])


def target(name: str, value: float, op: str, goal: float, unit: str, *,
           baseline: float | None = None, ratio: float | None = None) -> dict[str, Any]:
    """One target entry of a case result; ``met`` is false for a NaN value.

    ``baseline`` and ``ratio`` (optional keys of the entry) are the baseline figure and the
    ratio that belong to this target, shown beside it in the summary table.
    """
    if op not in {'>=', '<='}:
        msg = f'target op must be >= or <=, got {op!r}'
        raise ValueError(msg)
    met = math.isfinite(value) and (value >= goal if op == '>=' else value <= goal)
    entry: dict[str, Any] = {'name': name, 'value': float(value), 'op': op,
                             'target': float(goal), 'met': met, 'unit': unit}
    if baseline is not None:
        entry['baseline'] = float(baseline)
    if ratio is not None:
        entry['ratio'] = float(ratio)
    return entry


def ratio(value: float, baseline: float) -> float:
    """``value / baseline`` (NaN when the baseline is 0 or not finite)."""
    if not math.isfinite(baseline) or baseline == 0.0:
        return math.nan
    return value / baseline


def machine_facts() -> dict[str, Any]:
    """CPU model, cores, Python and the versions of the packages that set the figures."""
    model = platform.processor() or ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    from importlib import metadata

    versions: dict[str, str] = {}
    for package in ('ros-jazzy-rclpy', 'rclpy', 'numpy', 'scipy', 'rosbags', 'mcap', 'numba',
                    'psutil'):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            continue
    return {
        'cpu_model': model,
        'cores_logical': psutil.cpu_count(logical=True),
        'cores_physical': psutil.cpu_count(logical=False),
        'cpu_freq_mhz': getattr(psutil.cpu_freq(), 'current', None),
        'memory_gb': round(psutil.virtual_memory().total / 2**30, 1),
        'os': platform.platform(),
        'python': sys.version.split()[0],
        'packages': versions,
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'can_sched_fifo': _can_sched_fifo(),
    }


def _can_sched_fifo() -> bool:
    try:
        pid = os.fork()
    except OSError:
        return False
    if pid == 0:  # the child tries, so this process keeps its scheduling
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except (OSError, AttributeError):
            os._exit(1)
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 0
