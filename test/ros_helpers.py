"""Shared fixtures for tests that start real ROS 2 node processes and talk to them with rclpy.

Use from a test module::

    from ros_helpers import RosHarness  # fixtures ros_harness, module_ros_harness: conftest.py

    pytestmark = pytest.mark.ros

    def test_something(ros_harness):
        sim = ros_harness.start_node('hand_sim', 'hand_sim', '--ros-args', '-p', 'x:=1')
        states = ros_harness.collect('/hand/joint_states', JointState)
        ros_harness.wait_for('a state', lambda: states.messages)

Every harness leases its own ``ROS_DOMAIN_ID`` (random in 30..200; a lock file under
``/tmp/dlr_hand_ros_domains`` keeps concurrent test runs of other engineers out of it) and sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` for itself and every process it starts. Processes
are stopped (SIGINT, then SIGKILL) in the finaliser; their output is kept in ``tmp_path`` and
shown when a wait fails.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
#: Console scripts and the module each runs, for running before `pip install -e .` has them.
EXECUTABLE_MODULES = {
    'hand_sim': 'dlr_hand_sim.hand_sim',
    'joint_controller': 'dlr_hand_control.joint_controller',
    'glove_bridge': 'dlr_hand_control.glove_bridge',
    'glove_publisher': 'dlr_hand_sim.glove_publisher',
    'bag_recorder': 'dlr_hand_control.bag_recorder',
    'bag_player': 'dlr_hand_control.bag_player',
    'dlr-hand': 'dlr_hand_control.cli',
}
DEEP_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
_LOCK_DIR = Path('/tmp/dlr_hand_ros_domains')
_DOMAINS = list(range(30, 201))


class DomainLease:
    """Holds a lock on one ROS_DOMAIN_ID while a test uses it."""

    def __init__(self) -> None:
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = random.sample(_DOMAINS, len(_DOMAINS))
        for domain in candidates:
            handle = (_LOCK_DIR / f'{domain}.lock').open('w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain
            self._handle = handle
            return
        msg = 'no free ROS_DOMAIN_ID in 30..200'
        raise RuntimeError(msg)

    def release(self) -> None:
        """Give the domain back."""
        fcntl.flock(self._handle, fcntl.LOCK_UN)
        self._handle.close()


def command_for(executable: str) -> list[str]:
    """The command line of a node executable: the console script if installed, else -m."""
    script = BIN / executable
    if script.exists():
        return [str(script)]
    found = shutil.which(executable)
    if found:
        return [found]
    if executable in EXECUTABLE_MODULES:
        return [sys.executable, '-m', EXECUTABLE_MODULES[executable]]
    msg = f'executable {executable!r} is neither installed nor a known module'
    raise FileNotFoundError(msg)


@dataclass
class Collector:
    """Every message of one topic, with its receipt time [s, monotonic]."""

    messages: list[Any] = field(default_factory=list)
    times_s: list[float] = field(default_factory=list)
    subscription: Any = None

    def __call__(self, msg: Any) -> None:
        self.messages.append(msg)
        self.times_s.append(time.monotonic())

    def clear(self) -> None:
        """Forget what was received so far."""
        self.messages.clear()
        self.times_s.clear()

    def rate_hz(self, last_s: float | None = None) -> float:
        """Mean receive rate over everything (or the last ``last_s`` seconds)."""
        times = self.times_s
        if last_s is not None:
            cutoff = time.monotonic() - last_s
            times = [t for t in times if t >= cutoff]
        if len(times) < 2:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])


def decoded_states(blobs: list[bytes]) -> list[Any]:
    """JointState CDR bytes (a raw :meth:`RosHarness.collect`) as DecodedJointState tuples."""
    from dlr_hand_control.joint_state_cdr import JointStateDecoder

    decoder = JointStateDecoder()
    return [decoder.decode(blob) for blob in blobs]


class RosHarness:
    """Processes started for one test, and an in-process rclpy node that talks to them."""

    def __init__(self, tmp_path: Path, domain_id: int, *, node_name: str = 'ros_test') -> None:
        self.tmp_path = tmp_path
        self.domain_id = domain_id
        self.env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id),
                    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'PYTHONUNBUFFERED': '1',
                    'RCUTILS_COLORIZED_OUTPUT': '0'}
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: dict[str, Path] = {}
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    # ------------------------------------------------------------------------------ processes
    def start(self, name: str, command: list[str], **kwargs: Any) -> subprocess.Popen[bytes]:
        """Start ``command`` with the harness's environment; output goes to ``<name>.log``."""
        log_path = self.tmp_path / f'{name}.log'
        env = {**self.env, **kwargs.pop('env', {})}
        with log_path.open('wb') as log:
            process = subprocess.Popen(command, env=env, cwd=kwargs.pop('cwd', ROOT),
                                       stdout=log, stderr=subprocess.STDOUT, **kwargs)
        self.processes[name] = process
        self._logs[name] = log_path
        return process

    def start_node(self, name: str, executable: str, *args: str,
                   **kwargs: Any) -> subprocess.Popen[bytes]:
        """Start a node executable (console script, or ``python -m`` its module)."""
        return self.start(name, [*command_for(executable), *args], **kwargs)

    def start_module(self, name: str, module: str, *args: str,
                     **kwargs: Any) -> subprocess.Popen[bytes]:
        """Start ``python -m module args...`` (a CLI command that is no node executable)."""
        return self.start(name, [sys.executable, '-m', module, *args], **kwargs)

    def stop(self, name: str, *, timeout_s: float = 10.0) -> int:
        """SIGINT the process (SIGKILL after ``timeout_s``); its exit code.

        A process a test stopped with SIGSTOP is continued first, so that it can handle SIGINT.
        """
        process = self.processes[name]
        if process.poll() is None:
            process.send_signal(signal.SIGCONT)
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        return process.returncode

    def log(self, name: str) -> str:
        """Everything a started process printed so far."""
        return self._logs[name].read_text(errors='replace')

    def logs(self) -> str:
        """The output of every started process, for failure messages."""
        return '\n'.join(f'--- {name}\n{self.log(name)[-6000:]}' for name in self.processes)

    # -------------------------------------------------------------------------------- talking
    def collect(self, topic: str, msg_type: Any, qos: QoSProfile = DEEP_QOS, *,
                raw: bool = False) -> Collector:
        """Subscribe and keep every message of ``topic`` (until :meth:`forget`).

        ``raw``: keep the CDR bytes (decode them afterwards, e.g. with
        :func:`decoded_states`); for 1 kHz streams, whose rclpy conversion in this process
        costs a third of a core that the nodes under test then lack.
        """
        collector = Collector()
        collector.subscription = self.node.create_subscription(msg_type, topic, collector, qos,
                                                               raw=raw)
        return collector

    def forget(self, *collectors: Collector) -> None:
        """Unsubscribe collectors (a module-wide harness outlives the tests that collect)."""
        for collector in collectors:
            if collector.subscription is not None:
                self.node.destroy_subscription(collector.subscription)
                collector.subscription = None

    def spin(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Spin for ``seconds``, or until ``until()`` holds (returns whether it did)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
            if until is not None and until():
                return True
        return until is None

    def wait_for(self, what: str, condition: Callable[[], bool], seconds: float = 15.0) -> None:
        """Spin until ``condition()`` holds or fail the test with every process's output."""
        if not self.spin(seconds, condition):
            pytest.fail(f'timed out after {seconds} s waiting for {what}\n{self.logs()}')

    def call(self, srv_type: Any, name: str, request: Any, *, seconds: float = 10.0) -> Any:
        """Call a service and return its response (fails the test on timeout)."""
        client = self.node.create_client(srv_type, name)
        self.wait_for(f'service {name}', client.service_is_ready, seconds)
        future = client.call_async(request)
        self.wait_for(f'the response of {name}', future.done, seconds)
        self.node.destroy_client(client)
        return future.result()

    def set_parameters(self, node_name: str, values: dict[str, Any]) -> list[Any]:
        """Set parameters of a remote node atomically; the SetParametersResult list."""
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        request = SetParametersAtomically.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()
                              for name, value in values.items()]
        response = self.call(SetParametersAtomically,
                             f'/{node_name}/set_parameters_atomically', request)
        return [response.result]

    def get_parameters(self, node_name: str, names: list[str]) -> list[Any]:
        """Values of remote parameters (Python values)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        request = GetParameters.Request()
        request.names = names
        response = self.call(GetParameters, f'/{node_name}/get_parameters', request)
        return [parameter_value_to_python(value) for value in response.values]

    def close(self) -> None:
        """Stop every process, then the in-process node."""
        for name in self.processes:
            self.stop(name)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def diagnostic_values(msg: Any, status_name: str) -> dict[str, Any] | None:
    """Key/values of one status of a DiagnosticArray (plus 'level' and 'message'), or None."""
    for status in msg.status:
        if status.name == status_name:
            values: dict[str, Any] = {kv.key: kv.value for kv in status.values}
            level = status.level
            values['level'] = level[0] if isinstance(level, bytes) else int(level)
            values['message'] = status.message
            return values
    return None


@pytest.fixture
def ros_harness(request: pytest.FixtureRequest, tmp_path: Path,
                monkeypatch: pytest.MonkeyPatch) -> Iterator[RosHarness]:
    """A :class:`RosHarness` on a leased domain; everything it started is stopped afterwards."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    harness = RosHarness(tmp_path, lease.domain_id, node_name=f'test_{request.node.name[:40]}'
                         .replace('[', '_').replace(']', '_').replace('-', '_'))
    try:
        yield harness
    finally:
        harness.close()
        lease.release()


@contextlib.contextmanager
def leased_harness(tmp_dir: Path, node_name: str, environment: dict[str, str] | None = None
                   ) -> Iterator[RosHarness]:
    """A RosHarness on its own leased ROS_DOMAIN_ID (environment restored afterwards).

    ``environment``: more variables for this process's participant and the started nodes.
    """
    lease = DomainLease()
    extra = environment or {}
    saved = {key: os.environ.get(key) for key in ('ROS_DOMAIN_ID',
                                                  'ROS_AUTOMATIC_DISCOVERY_RANGE', *extra)}
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.update(extra)
    harness = RosHarness(tmp_dir, lease.domain_id, node_name=node_name)
    try:
        yield harness
    finally:
        harness.close()
        lease.release()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope='module')
def module_ros_harness(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosHarness]:
    """One harness (and domain) shared by the tests of a module, e.g. one hand_sim process."""
    with leased_harness(tmp_path_factory.mktemp('ros'), 'module_ros_test') as harness:
        yield harness
