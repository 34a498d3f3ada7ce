"""`dlr-hand bringup` (config/bringup.yaml) and launch/hand.launch.py.

The supervision tests run the real command with hand_sim and a tiny fake node written here (the
full suite with the joint controllers is exercised by the demo); the launch file is checked
statically since launch_ros is not installed on this machine.
"""

from __future__ import annotations

import ast
import io
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from ros_helpers import RosHarness, command_for
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from test_package import NODE_EXECUTABLES

from dlr_hand_control.bringup import (
    NodeSpec,
    Supervisor,
    bringup_environment,
    load_bringup_config,
    node_command,
    render_value,
    with_sim_mode,
)
from dlr_hand_control.errors import ConfigError
from dlr_hand_control.ros_common import stamp_to_ns

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'bringup.yaml'
LAUNCH = ROOT / 'launch' / 'hand.launch.py'
#: Config files the suite's issues announce that are not written yet (none at the moment).
COMING_CONFIG_FILES: set[str] = set()

FAKE_NODE = """
import os, sys, time
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

args = rclpy.utilities.remove_ros_args(sys.argv)[1:]
code = int(args[0]) if args else 0  # exit code when told to die on /fake/die
rclpy.init()
node = Node('fake')
print('fake env', os.environ.get('ROS_DOMAIN_ID'), os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'),
      'name', node.get_name(), 'greeting', node.declare_parameter('greeting', 'none').value,
      flush=True)
pub = node.create_publisher(String, '/fake/hello', 10)
node.create_timer(0.05, lambda: pub.publish(String(data=node.get_name())))


def die(msg):
    print('fake node dies now', flush=True)
    os._exit(code)


node.create_subscription(String, '/fake/die', die, 10)
try:
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)
except KeyboardInterrupt:
    pass
print('fake node stopped cleanly', flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def test_default_config_starts_hand_sim_and_four_controllers():
    config = load_bringup_config(CONFIG)
    names = [node.name for node in config.nodes]
    assert names == ['hand_sim', 'thumb_controller', 'index_controller', 'middle_controller',
                     'ring_controller']
    assert config.discovery_range == 'LOCALHOST' and config.sim_mode == 'realtime'
    assert {node.executable for node in config.nodes} <= NODE_EXECUTABLES
    for node in config.nodes:
        for params_file in node.params_files:
            assert params_file.is_file(), params_file


def test_commands_rename_nodes_rekey_params_and_set_lockstep(tmp_path):
    config = with_sim_mode(load_bringup_config(CONFIG), 'lockstep')
    output = io.StringIO()
    supervisor = Supervisor(config, output=output)
    try:
        commands = {spec.name: command for spec, command in supervisor.commands()}
        index = commands['index_controller']
        assert index[index.index('-r') + 1] == '__node:=index_controller'
        assert 'joints:=[index_abd, index_mcp, index_pip]' in index
        # The controllers run on the state stamps: no /clock subscription (one message a
        # step); the glove nodes and the recorder have timers on simulation time.
        assert 'use_sim_time:=true' not in index
        bridge = node_command(NodeSpec('glove_bridge', 'glove_bridge'),
                              Path('/opt/bin/glove_bridge'), (), 'lockstep')
        assert 'use_sim_time:=true' in bridge
        params_file = Path(index[index.index('--params-file') + 1])
        rekeyed = yaml.safe_load(params_file.read_text())
        original = yaml.safe_load((ROOT / 'config' / 'joint_controller.yaml').read_text())
        assert rekeyed == {'index_controller': original['joint_controller']}
        sim = commands['hand_sim']
        assert 'sim_mode:=lockstep' in sim and 'use_sim_time:=true' not in sim
        assert sim[sim.index('--params-file') + 1] == str(ROOT / 'config' / 'hand_sim.yaml')
        assert "section 'joint_controller' applied to node 'ring_controller'" in output.getvalue()
    finally:
        supervisor.close()
    assert not params_file.exists()


def test_values_render_as_rcl_yaml():
    assert render_value([0.1, 2]) == '[0.1, 2]'
    assert render_value(True) == 'true'
    assert render_value('lockstep') == 'lockstep'
    assert render_value(['a', 'b']) == '[a, b]'


def test_environment_keeps_discovery_local_and_sets_the_domain():
    config = load_bringup_config(CONFIG)
    env = bringup_environment(config, {'PATH': '/bin'}, domain_id=42)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    opened = bringup_environment(config, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                          'ROS_DOMAIN_ID': '7'})
    assert opened['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert opened['ROS_DOMAIN_ID'] == '7'


@pytest.mark.parametrize(('text', 'match'), [
    ('nodes: []', 'at least one node'),
    ('nodes: [{name: a, executable: hand_sim}]\nspeed: 3', "unknown key 'speed'"),
    ('nodes: [{name: a}]', r'nodes\[0\].executable: expected str'),
    ('nodes: [{name: a, executable: x}, {name: a, executable: x}]', "'a' is used twice"),
    ('ros_domain_id: 300\nnodes: [{name: a, executable: x}]', 'ROS_DOMAIN_ID must be in'),
    ('sim_mode: fast\nnodes: [{name: a, executable: x}]', 'sim_mode must be one of'),
])
def test_config_errors_name_the_key(tmp_path, text, match):
    path = tmp_path / 'bringup.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_bringup_config(path)


def test_missing_executable_is_reported_before_anything_starts(tmp_path):
    path = tmp_path / 'bringup.yaml'
    path.write_text('nodes: [{name: a, executable: hand_sim}, {name: b, executable: no_such}]')
    supervisor = Supervisor(load_bringup_config(path), output=io.StringIO())
    with pytest.raises(ConfigError, match="executable 'no_such' not found on PATH"):
        supervisor.run()


STOP_LOGGER = """#!{python}
import signal, sys, time
signal.signal(signal.SIGINT, lambda *_: (open({log!r}, 'a').write(
    f'{{sys.argv[0].rsplit("/", 1)[-1]}} {{time.monotonic()}}\\n'), sys.exit(0)))
print('ready', flush=True)
while True:
    time.sleep(0.01)
"""


def test_the_recorder_stops_after_every_other_node(tmp_path):
    """Messages published while nodes stop still reach the bag (the demo lost its tail)."""
    log = tmp_path / 'stops.log'
    nodes = []
    for name in ('hand_sim', 'bag_recorder', 'joint_controller'):
        script = tmp_path / name
        script.write_text(STOP_LOGGER.format(python=sys.executable, log=str(log)))
        script.chmod(0o755)
        nodes.append({'name': name, 'executable': str(script)})
    path = tmp_path / 'bringup.yaml'
    path.write_text(yaml.safe_dump({'stop_timeout_s': 5.0, 'nodes': nodes}))
    output = io.StringIO()
    supervisor = Supervisor(load_bringup_config(path), output=output)
    import threading

    threading.Timer(1.5, supervisor.request_stop).start()
    supervisor.run()
    stops = dict(line.split() for line in log.read_text().splitlines())
    assert set(stops) == {'hand_sim', 'bag_recorder', 'joint_controller'}, output.getvalue()
    last_other = max(float(stops['hand_sim']), float(stops['joint_controller']))
    # SIGINT reaches the recorder only after the others exited plus the grace (0.3 s; 0.25 s
    # leaves room for the timer resolution of a loaded machine).
    assert float(stops['bag_recorder']) - last_other >= 0.25, stops


def test_node_command_order():
    config = load_bringup_config(CONFIG)
    spec = config.nodes[1]
    command = node_command(spec, Path('/x/joint_controller'), [Path('/p.yaml')], 'realtime')
    assert command[:5] == ['/x/joint_controller', '--ros-args', '-r',
                           '__node:=thumb_controller', '--params-file']


# ------------------------------------------------------------------------------------- launch
def _launch_strings() -> tuple[set[str], set[str]]:
    tree = ast.parse(LAUNCH.read_text())
    executables = set()
    files = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'executable':
            assert isinstance(node.value, ast.Constant), 'executables must be literal'
            executables.add(node.value.value)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                node.value.endswith(('.yaml', '.csv')):
            files.add(node.value)
    return executables, files


def test_launch_file_names_only_existing_executables_and_config_files():
    executables, files = _launch_strings()
    assert executables == {'hand_sim', 'joint_controller'}
    assert executables <= NODE_EXECUTABLES
    assert files == {'hand_sim.yaml', 'joint_controller.yaml'}
    for name in files:
        assert (ROOT / 'config' / name).is_file() or name in COMING_CONFIG_FILES, name
    # The launch file and the bringup file describe the same suite.
    config = load_bringup_config(CONFIG)
    assert {node.executable for node in config.nodes} == executables
    assert {path.name for node in config.nodes for path in node.params_files} == files
    assert "'thumb', 'index', 'middle', 'ring'" in LAUNCH.read_text()


def test_setup_installs_the_launch_and_config_files():
    setup = (ROOT / 'setup.py').read_text()
    assert "glob('launch/*.py')" in setup and "glob('config/*.yaml')" in setup


# ---------------------------------------------------------------------------------- processes
def _write_bringup(tmp_path: Path, fake_args: list[str]) -> Path:
    script = tmp_path / 'fake_node.py'
    script.write_text(FAKE_NODE)
    sim = {'name': 'hand_sim', 'executable': 'hand_sim', 'sim_node': True,
           'params_files': [str(ROOT / 'config' / 'hand_sim.yaml')]}
    exe = command_for('hand_sim')
    if len(exe) > 1:  # not installed as a console script: run the module
        sim.update(executable=exe[0], arguments=exe[1:])
    fake = {'name': 'fake_helper', 'executable': sys.executable,
            'arguments': [str(script), *fake_args], 'parameters': {'greeting': 'hi there'}}
    path = tmp_path / 'bringup.yaml'
    path.write_text(yaml.safe_dump({'stop_timeout_s': 10.0, 'nodes': [sim, fake]}))
    return path


def assert_hand_sim_gone(harness: RosHarness, states: Any) -> None:
    """No state stamped (system time in realtime) after bringup returned."""
    stopped_ns = time.time_ns()
    harness.spin(0.7)
    late = [msg for msg in states.messages if stamp_to_ns(msg.header.stamp) > stopped_ns]
    assert not late, harness.log('bringup')


def _bringup(harness: RosHarness, config: Path) -> subprocess.Popen[bytes]:
    return harness.start('bringup', [*command_for('dlr-hand'), 'bringup', '--config',
                                     str(config), '--domain-id', str(harness.domain_id)],
                         env={'ROS_AUTOMATIC_DISCOVERY_RANGE': ''})


@pytest.mark.ros
def test_bringup_starts_prefixes_and_stops_on_sigint(ros_harness: RosHarness, tmp_path):
    harness = ros_harness
    states = harness.collect('/hand/joint_states', JointState)
    hello = harness.collect('/fake/hello', String)
    process = _bringup(harness, _write_bringup(tmp_path, []))
    harness.wait_for('hand_sim and the fake node', lambda: len(states.messages) > 20 and len(
        hello.messages) > 2, 30.0)
    assert hello.messages[-1].data == 'fake_helper'  # renamed by bringup
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0, harness.log('bringup')
    log = harness.log('bringup')
    assert f'[fake_helper] fake env {harness.domain_id} LOCALHOST name fake_helper greeting ' \
           'hi there' in log
    assert '[hand_sim] [INFO]' in log and '[fake_helper] fake node stopped cleanly' in log
    assert 'SIGINT received; stopping every node' in log
    assert '[bringup] all nodes stopped\n' in log
    assert_hand_sim_gone(harness, states)


@pytest.mark.ros
def test_bringup_stops_everything_when_a_node_dies(ros_harness: RosHarness, tmp_path):
    harness = ros_harness
    states = harness.collect('/hand/joint_states', JointState)
    hello = harness.collect('/fake/hello', String)
    process = _bringup(harness, _write_bringup(tmp_path, ['3']))
    harness.wait_for('hand_sim and the fake node', lambda: len(states.messages) > 5 and bool(
        hello.messages), 30.0)
    killer = harness.node.create_publisher(String, '/fake/die', 10)
    harness.wait_for('the fake node to hear us', lambda: killer.get_subscription_count() > 0)
    killer.publish(String(data='die'))
    start = time.monotonic()
    while process.poll() is None and time.monotonic() - start < 20:
        harness.spin(0.1)
    assert process.returncode == 3, harness.log('bringup')
    log = harness.log('bringup')
    assert '[fake_helper] fake node dies now' in log
    assert 'fake_helper exited with code 3; stopping the others' in log
    assert '[bringup] all nodes stopped\n' in log
    assert_hand_sim_gone(harness, states)
