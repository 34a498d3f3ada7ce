"""Every command in README.md is run here (or parsed by the real CLI), so the README cannot rot.

* short ``dlr-hand`` commands run to completion with the README's arguments, in a scratch
  directory (their relative ``bags/...`` paths land there);
* long-running ``dlr-hand`` commands (sweeps, experiments over ROS) are parsed by the real
  argument parser, and the ones they call are covered by their own tests;
* node commands and ``dlr-hand bringup`` are started with the README's arguments, must come up
  and stay up for a few seconds, and must stop cleanly on SIGINT;
* the Python example compiles; ``make``, ``colcon``/``ros2`` lines are covered by
  test_package.py (colcon build + ament index), test_demo.py and CI itself.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dlr_hand_control.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
README = (ROOT / 'README.md').read_text(encoding='utf-8')
RUN_TO_COMPLETION = ('design-smc', 'experiment', 'analyze', 'bag-info', 'plant-report')
NODES = ('hand_sim', 'joint_controller', 'glove_bridge', 'glove_publisher', 'bag_recorder',
         'bag_player')


def _blocks(language: str) -> list[str]:
    return re.findall(rf'```{language}\n(.*?)```', README, flags=re.DOTALL)


def _commands() -> list[list[str]]:
    commands = []
    for block in _blocks('sh'):
        for raw_line in block.splitlines():
            line = raw_line.strip()
            if line.startswith('.venv/bin/'):
                commands.append(shlex.split(line))
    return commands


def _dlr_hand() -> list[list[str]]:
    return [c for c in _commands() if c[0] == '.venv/bin/dlr-hand']


def _long_running(args: list[str]) -> bool:
    subcommand = args[1]
    if subcommand == 'experiment' and '--offline' not in args:
        return True  # over ROS: test_experiments_ros.py runs it
    return subcommand not in RUN_TO_COMPLETION


def test_readme_starts_with_the_two_commands():
    first_block = _blocks('sh')[0]
    assert first_block.split() == ['make', 'demo', 'make', 'test']
    assert README.index('make demo') < README.index('## Architecture')


def test_readme_has_commands_of_every_kind():
    executables = {Path(c[0]).name for c in _commands()}
    assert {'dlr-hand', 'hand_sim', 'joint_controller', 'glove_bridge'} <= executables
    subcommands = {c[1] for c in _dlr_hand()}
    assert {'experiment', 'analyze', 'design-smc', 'bringup', 'sweep'} <= subcommands


@pytest.mark.parametrize('args', _dlr_hand(), ids=lambda a: ' '.join(a[1:4]))
def test_every_dlr_hand_command_parses(args):
    parsed = build_parser().parse_args(args[1:])
    assert callable(parsed.func)


def test_short_dlr_hand_commands_run_in_readme_order(tmp_path):
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    ran = 0
    for args in _dlr_hand():
        if _long_running(args):
            continue
        result = subprocess.run([str(BIN / 'dlr-hand'), *args[1:]], cwd=tmp_path, env=env,
                                capture_output=True, text=True, timeout=300, check=False)
        assert result.returncode == 0, (args, result.stdout[-2000:], result.stderr[-2000:])
        ran += 1
    assert ran >= 5
    assert (tmp_path / 'bags' / 'fig7b' / 'metadata.yaml').is_file()
    assert sorted((tmp_path / 'bags' / 'fig7b' / 'plots').glob('*.png'))


def test_the_python_example_compiles():
    (example,) = _blocks('python')
    compile(example, 'README.md', 'exec')
    assert "'/glove/joint_states'" in example


@pytest.mark.ros
def test_node_and_bringup_commands_start_and_stop(tmp_path):
    from ros_helpers import DomainLease

    lease = DomainLease()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(lease.domain_id),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    started = []
    try:
        for args in _commands():
            name = Path(args[0]).name
            if name == 'bag_player' or (name == 'dlr-hand' and args[1] != 'bringup'):
                continue  # the player needs the bag the experiment wrote: test_bag_nodes.py
            if name not in NODES and name != 'dlr-hand':
                continue
            argv = [str(BIN / name), *args[1:]]
            argv = [a.replace('bags/my_run', str(tmp_path / 'my_run')) for a in argv]
            log = (tmp_path / f'{name}-{len(started)}.log').open('w')
            process = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=log,
                                       stderr=subprocess.STDOUT, start_new_session=True)
            started.append((name, process, log))
        time.sleep(6.0)
        for name, process, _ in started:
            assert process.poll() is None, f'{name} exited early with {process.returncode}'
    finally:
        for _, process, _ in started:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
        codes = {}
        for name, process, log in started:
            try:
                codes[name] = process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                codes[name] = 'killed'
            log.close()
        lease.release()
    assert len(started) >= 6
    assert all(code in (0, -signal.SIGINT) for code in codes.values()), codes
