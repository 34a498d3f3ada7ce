"""Start a described set of ROS 2 nodes as separate processes and supervise them.

The description (``config/bringup.yaml``) lists nodes, each an executable with arguments,
params files and ``-p`` overrides. :class:`Supervisor` starts them with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (unless already set) and the configured
``ROS_DOMAIN_ID``, prefixes every output line with the node's name, forwards SIGINT/SIGTERM,
and stops the others when one dies (then the exit code is non-zero). It is generic: any
executable on PATH (the venv's ``bin`` first), in the ament index
(``lib/dlr_hand_control/<exe>``) or given as a path.

Params files are matched to nodes by name, as ROS does. A file whose only section is for
another node name (``joint_controller:`` used for ``index_controller``) is re-keyed for the
node into a temporary copy, so one defaults file serves every renamed instance.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import yaml

from dlr_hand_control.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

PACKAGE = 'dlr_hand_control'
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'bringup.yaml'
SIM_MODES = ('realtime', 'lockstep')
#: After the other nodes stopped, the recorder gets this long for messages still in flight [s].
_RECORDER_GRACE_S = 0.3


#: Executables that take their time from the hand state stamps, not from their node clock:
#: in lockstep they need no ``use_sim_time``, which would only stamp their diagnostics in
#: simulation time at the cost of taking every ``/clock`` message (one per plant step; about a
#: quarter of the lockstep loop's throughput, docs/benchmarks.md).
STAMP_TIMED = frozenset({'joint_controller'})


@dataclass(frozen=True)
class NodeSpec:
    """One process to start.

    Attributes:
        name: Node name (``-r __node:=<name>``) and log prefix.
        executable: Console script name, or a path.
        arguments: Non-ROS arguments, before ``--ros-args``.
        params_files: ROS params files (resolved paths).
        parameters: ``-p name:=value`` overrides (values rendered as YAML).
        remappings: ``-r from:=to`` remappings.
        sim_node: True for the simulator (gets ``sim_mode``); the others get ``use_sim_time``
            in lockstep, except the controllers (see :data:`STAMP_TIMED`).
    """

    name: str
    executable: str
    arguments: tuple[str, ...] = ()
    params_files: tuple[Path, ...] = ()
    parameters: tuple[tuple[str, Any], ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    sim_node: bool = False


@dataclass(frozen=True)
class BringupConfig:
    """What ``dlr-hand bringup`` starts, and how."""

    nodes: tuple[NodeSpec, ...]
    ros_domain_id: int | None = None
    discovery_range: str = 'LOCALHOST'
    sim_mode: str = 'realtime'
    stop_timeout_s: float = 10.0
    source: Path | None = field(default=None, compare=False)


def _check_type(value: object, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        names = kind.__name__ if isinstance(kind, type) else ' or '.join(k.__name__ for k in kind)
        msg = f'{where}: expected {names}, got {value!r}'
        raise ConfigError(msg)
    return value


def load_bringup_config(path: str | Path) -> BringupConfig:
    """Read and validate a bringup description; relative params files are next to it.

    Raises:
        ConfigError: naming the file and the key.
    """
    file_path = Path(path)
    try:
        document = yaml.safe_load(file_path.read_text(encoding='utf-8'))
    except OSError as err:
        msg = f'{file_path}: cannot read bringup config: {err.strerror or err}'
        raise ConfigError(msg) from err
    except yaml.YAMLError as err:
        msg = f'{file_path}: not valid YAML: {err}'
        raise ConfigError(msg) from err
    where = str(file_path)
    _check_type(document, dict, where)
    known = {'nodes', 'ros_domain_id', 'discovery_range', 'sim_mode', 'stop_timeout_s'}
    unknown = sorted(set(document) - known)
    if unknown:
        msg = f'{where}: unknown key {unknown[0]!r} (known: {", ".join(sorted(known))})'
        raise ConfigError(msg)
    nodes_raw = _check_type(document.get('nodes'), list, f'{where}: nodes')
    if not nodes_raw:
        msg = f'{where}: nodes: at least one node is needed'
        raise ConfigError(msg)
    nodes = tuple(_node_spec(item, file_path.parent, f'{where}: nodes[{index}]')
                  for index, item in enumerate(nodes_raw))
    names = [node.name for node in nodes]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        msg = f'{where}: node name {duplicates[0]!r} is used twice'
        raise ConfigError(msg)
    domain = document.get('ros_domain_id')
    if domain is not None:
        domain = _check_domain(domain, f'{where}: ros_domain_id')
    sim_mode = str(document.get('sim_mode', 'realtime'))
    if sim_mode not in SIM_MODES:
        msg = f'{where}: sim_mode must be one of {", ".join(SIM_MODES)}, got {sim_mode!r}'
        raise ConfigError(msg)
    stop_timeout = float(_check_type(document.get('stop_timeout_s', 10.0), (int, float),
                                     f'{where}: stop_timeout_s'))
    return BringupConfig(
        nodes=nodes, ros_domain_id=domain,
        discovery_range=str(document.get('discovery_range', 'LOCALHOST')),
        sim_mode=sim_mode, stop_timeout_s=stop_timeout, source=file_path)


def _check_domain(value: object, where: str) -> int:
    _check_type(value, int, where)
    assert isinstance(value, int)
    if not 0 <= value <= 232:
        msg = f'{where}: ROS_DOMAIN_ID must be in 0..232, got {value}'
        raise ConfigError(msg)
    return value


def _node_spec(item: object, base: Path, where: str) -> NodeSpec:
    _check_type(item, dict, where)
    assert isinstance(item, dict)
    known = {'name', 'executable', 'arguments', 'params_files', 'parameters', 'remappings',
             'sim_node'}
    unknown = sorted(set(item) - known)
    if unknown:
        msg = f'{where}: unknown key {unknown[0]!r} (known: {", ".join(sorted(known))})'
        raise ConfigError(msg)
    name = _check_type(item.get('name'), str, f'{where}.name')
    executable = _check_type(item.get('executable'), str, f'{where}.executable')
    arguments = tuple(str(arg) for arg in _check_type(item.get('arguments', []), list,
                                                      f'{where}.arguments'))
    params_files = []
    for index, entry in enumerate(_check_type(item.get('params_files', []), list,
                                              f'{where}.params_files')):
        file_path = Path(_check_type(entry, str, f'{where}.params_files[{index}]'))
        params_files.append(file_path if file_path.is_absolute() else base / file_path)
    parameters = _check_type(item.get('parameters', {}), dict, f'{where}.parameters')
    remappings = _check_type(item.get('remappings', {}), dict, f'{where}.remappings')
    return NodeSpec(
        name=name, executable=executable, arguments=arguments,
        params_files=tuple(params_files), parameters=tuple(parameters.items()),
        remappings=tuple((str(key), str(value)) for key, value in remappings.items()),
        sim_node=bool(item.get('sim_node', False)))


def with_sim_mode(config: BringupConfig, sim_mode: str) -> BringupConfig:
    """The same bringup in another simulation mode."""
    if sim_mode not in SIM_MODES:
        msg = f'sim_mode must be one of {", ".join(SIM_MODES)}, got {sim_mode!r}'
        raise ConfigError(msg)
    return replace(config, sim_mode=sim_mode)


def resolve_executable(executable: str, *, search_path: str | None = None) -> Path:
    """Find a node executable: a path, then PATH (venv ``bin`` first), then the ament index.

    Raises:
        ConfigError: if it is nowhere.
    """
    candidate = Path(executable)
    if candidate.parent != Path() and candidate.is_file():
        return candidate.absolute()  # not resolve(): a venv's python is a symlink to keep
    path = search_path if search_path is not None else os.environ.get('PATH', '')
    venv_bin = str(Path(sys.executable).parent)
    found = shutil.which(executable, path=os.pathsep.join([venv_bin, path]))
    if found:
        return Path(found)
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_prefix,
        )

        prefix = Path(get_package_prefix(PACKAGE))
    except (ImportError, PackageNotFoundError, ValueError, OSError):
        prefix = None
    if prefix is not None:
        installed = prefix / 'lib' / PACKAGE / executable
        if installed.is_file() and os.access(installed, os.X_OK):
            return installed
    msg = (f'executable {executable!r} not found on PATH ({venv_bin} first) nor in the ament '
           f'index (lib/{PACKAGE}/{executable}); is the package installed?')
    raise ConfigError(msg)


def render_value(value: Any) -> str:
    """A parameter value as rcl parses ``-p name:=value`` (YAML flow style)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return value
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip()
    return text.removesuffix('\n...').strip()


def node_params_file(path: Path, node_name: str, work_dir: Path) -> tuple[Path, str | None]:
    """The params file to pass for ``node_name``, re-keyed if it only names another node.

    Returns the path to pass and, if it was re-keyed, the section name that was used.

    Raises:
        ConfigError: if the file is missing, not a params file, or ambiguous.
    """
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        msg = f'{path}: cannot read params file: {err.strerror or err}'
        raise ConfigError(msg) from err
    except yaml.YAMLError as err:
        msg = f'{path}: not valid YAML: {err}'
        raise ConfigError(msg) from err
    if not isinstance(document, dict) or not document:
        msg = f'{path}: expected "<node>: ros__parameters:" sections'
        raise ConfigError(msg)
    if any(key in document for key in (node_name, f'/{node_name}', '/**')):
        return path, None
    if len(document) != 1:
        msg = (f'{path}: no section for node {node_name!r} (sections: '
               f'{", ".join(map(str, document))})')
        raise ConfigError(msg)
    [(section, body)] = document.items()
    if not isinstance(body, dict) or 'ros__parameters' not in body:
        msg = f'{path}: section {section!r} has no ros__parameters'
        raise ConfigError(msg)
    target = work_dir / f'{node_name}.{path.name}'
    target.write_text(f'# {path} (section {section!r}) for node {node_name!r}\n'
                      + yaml.safe_dump({node_name: body}, sort_keys=False), encoding='utf-8')
    return target, str(section)


def node_command(spec: NodeSpec, executable: Path, params_files: Sequence[Path],
                 sim_mode: str) -> list[str]:
    """The full command line of one node."""
    command = [str(executable), *spec.arguments, '--ros-args', '-r', f'__node:={spec.name}']
    for params_file in params_files:
        command += ['--params-file', str(params_file)]
    for source, target in spec.remappings:
        command += ['-r', f'{source}:={target}']
    parameters = dict(spec.parameters)
    if spec.sim_node:
        parameters.setdefault('sim_mode', sim_mode)
    elif sim_mode == 'lockstep' and Path(spec.executable).name not in STAMP_TIMED:
        parameters.setdefault('use_sim_time', True)
    for name, value in parameters.items():
        command += ['-p', f'{name}:={render_value(value)}']
    return command


def bringup_environment(config: BringupConfig, base: Mapping[str, str] | None = None,
                        *, domain_id: int | None = None) -> dict[str, str]:
    """The environment of the started nodes: discovery on this host, the domain, unbuffered."""
    env = dict(os.environ if base is None else base)
    if not env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):  # unset or empty
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = config.discovery_range
    domain = domain_id if domain_id is not None else config.ros_domain_id
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


@dataclass
class _Running:
    spec: NodeSpec
    process: subprocess.Popen[bytes]
    reader: threading.Thread


class Supervisor:
    """Runs the nodes of a :class:`BringupConfig` until a signal or a death."""

    def __init__(self, config: BringupConfig, *, domain_id: int | None = None,
                 output: IO[str] | None = None) -> None:
        self.config = config
        self.domain_id = domain_id
        self.output = output if output is not None else sys.stdout
        self._lock = threading.Lock()
        self._running: list[_Running] = []
        self._stop_requested: int | None = None
        self._work_dir = Path(tempfile.mkdtemp(prefix='dlr_hand_bringup_'))

    def say(self, text: str, name: str = 'bringup') -> None:
        """Print one line with a ``[name]`` prefix (thread-safe)."""
        with self._lock:
            self.output.write(f'[{name}] {text}\n')
            self.output.flush()

    def commands(self) -> list[tuple[NodeSpec, list[str]]]:
        """Resolve every executable and params file; the command of each node.

        Raises:
            ConfigError: before anything is started, if something is missing.
        """
        result = []
        for spec in self.config.nodes:
            executable = resolve_executable(spec.executable)
            params_files = []
            for path in spec.params_files:
                passed, section = node_params_file(path, spec.name, self._work_dir)
                if section is not None:
                    self.say(f'{path.name}: section {section!r} applied to node {spec.name!r}')
                params_files.append(passed)
            result.append((spec, node_command(spec, executable, params_files,
                                              self.config.sim_mode)))
        return result

    def close(self) -> None:
        """Remove the re-keyed params files (``run`` does this itself)."""
        shutil.rmtree(self._work_dir, ignore_errors=True)

    def request_stop(self, signum: int = signal.SIGINT) -> None:
        """Ask the supervisor to stop every node (what SIGINT/SIGTERM do)."""
        self._stop_requested = signum

    def run(self) -> int:
        """Start everything, wait, stop; the exit code (0 only after a requested stop)."""
        commands = self.commands()
        env = bringup_environment(self.config, domain_id=self.domain_id)
        self.say(f'ROS_DOMAIN_ID={env.get("ROS_DOMAIN_ID", "(unset: 0)")} '
                 f'ROS_AUTOMATIC_DISCOVERY_RANGE={env["ROS_AUTOMATIC_DISCOVERY_RANGE"]} '
                 f'sim_mode={self.config.sim_mode}')
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
        for sig in previous:
            signal.signal(sig, lambda signum, frame: self.request_stop(signum))
        code = 0
        try:
            for spec, command in commands:
                self._start(spec, command, env)
            code = self._watch()
        finally:
            self._stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.close()
        return code

    def _start(self, spec: NodeSpec, command: list[str], env: dict[str, str]) -> None:
        self.say(f'starting {spec.name}: {" ".join(command)}')
        process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
        reader = threading.Thread(target=self._forward, args=(spec.name, process),
                                  name=f'log-{spec.name}', daemon=True)
        reader.start()
        self._running.append(_Running(spec, process, reader))

    def _forward(self, name: str, process: subprocess.Popen[bytes]) -> None:
        assert process.stdout is not None
        for raw in iter(process.stdout.readline, b''):
            self.say(raw.decode(errors='replace').rstrip('\n'), name)

    def _watch(self) -> int:
        while self._stop_requested is None:
            for running in self._running:
                code = running.process.poll()
                if code is not None:
                    running.reader.join(1.0)
                    self.say(f'{running.spec.name} exited with code {code}; stopping the others')
                    return code if code != 0 else 1
            time.sleep(0.05)
        self.say(f'{signal.Signals(self._stop_requested).name} received; stopping every node')
        return 0

    def _stop_all(self) -> None:
        alive = [running for running in self._running if running.process.poll() is None]
        # Recorders stop last: the messages the other nodes publish while they stop (the last
        # steps in flight, final diagnostics) still reach the bag.
        recorders = [r for r in alive if Path(r.spec.executable).name == 'bag_recorder']
        producers = [r for r in alive if r not in recorders]
        for group in (producers, recorders):
            if group is recorders and producers and recorders:
                time.sleep(_RECORDER_GRACE_S)
            deadline = time.monotonic() + self.config.stop_timeout_s
            for running in group:
                running.process.send_signal(signal.SIGINT)
            for running in group:
                self._wait_or_kill(running, deadline)
        for running in self._running:
            running.reader.join(2.0)
        clean = all(running.process.returncode in (0, -signal.SIGINT)
                    for running in alive)
        if alive:
            self.say('all nodes stopped' + ('' if clean else ' (some not cleanly)'))

    def _wait_or_kill(self, running: _Running, deadline: float) -> None:
        remaining = max(deadline - time.monotonic(), 0.1)
        try:
            running.process.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            self.say(f'{running.spec.name} did not stop within '
                     f'{self.config.stop_timeout_s:g} s; killing it')
            running.process.kill()
            running.process.wait()


def run_bringup(config_path: str | Path | None = None, *, domain_id: int | None = None,
                sim_mode: str | None = None, dry_run: bool = False,
                output: IO[str] | None = None) -> int:
    """``dlr-hand bringup``: load, optionally print the commands, run; the exit code."""
    config = load_bringup_config(config_path or default_config_path())
    if sim_mode is not None:
        config = with_sim_mode(config, sim_mode)
    if domain_id is not None:
        _check_domain(domain_id, '--domain-id')
    supervisor = Supervisor(config, domain_id=domain_id, output=output)
    if dry_run:
        try:
            for spec, command in supervisor.commands():
                supervisor.say(' '.join(command), spec.name)
        finally:
            supervisor.close()
        return 0
    return supervisor.run()


def default_config_path() -> Path:
    """config/bringup.yaml of the source tree, else of the installed package share."""
    if DEFAULT_CONFIG.is_file():
        return DEFAULT_CONFIG
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / 'config' / 'bringup.yaml'
    except (ImportError, LookupError, ValueError):
        return DEFAULT_CONFIG
