"""The ament_python contract: package.xml, colcon build, and what `ros2 run` would resolve."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
NODE_EXECUTABLES = {'hand_sim', 'joint_controller', 'glove_bridge', 'glove_publisher',
                    'bag_recorder', 'bag_player'}
PACKAGE_DEPENDS = {'rclpy', 'sensor_msgs', 'trajectory_msgs', 'std_msgs', 'std_srvs',
                   'diagnostic_msgs', 'rosgraph_msgs', 'builtin_interfaces'}


def _console_scripts() -> set[str]:
    dist = metadata.distribution('dlr_hand_control')
    return {ep.name for ep in dist.entry_points if ep.group == 'console_scripts'}


def test_package_xml_is_valid_format_3_ament_python():
    package = parse_package(str(ROOT / 'package.xml'))
    package.validate()  # raises InvalidPackage, e.g. on a malformed maintainer e-mail
    assert package.package_format == 3
    assert package.name == 'dlr_hand_control'
    assert package.get_build_type() == 'ament_python'
    assert {dep.name for dep in package.exec_depends} >= PACKAGE_DEPENDS


def test_console_scripts_are_the_design_cards_names():
    scripts = _console_scripts()
    assert 'dlr-hand' in scripts
    assert scripts - {'dlr-hand'} <= NODE_EXECUTABLES, scripts


def test_layout_files_exist():
    for relative in ('setup.py', 'setup.cfg', 'resource/dlr_hand_control', 'README.md',
                     'config/hand_sim.yaml', 'bags/README.md', 'dlr_hand_control/__init__.py',
                     'dlr_hand_sim/__init__.py'):
        assert (ROOT / relative).exists(), relative
    setup_cfg = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/dlr_hand_control' in setup_cfg
    assert 'install_scripts=$base/lib/dlr_hand_control' in setup_cfg


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp('colcon')
    colcon = BIN / 'colcon'
    listing = subprocess.run([str(colcon), 'list', '--base-paths', str(ROOT)],
                             capture_output=True, text=True, check=True, cwd=work)
    assert 'dlr_hand_control' in listing.stdout
    assert '(ros.ament_python)' in listing.stdout, listing.stdout
    subprocess.run(
        [str(colcon), '--log-base', str(work / 'log'), 'build', '--base-paths', str(ROOT),
         '--build-base', str(work / 'build'), '--install-base', str(work / 'install')],
        capture_output=True, text=True, check=True, cwd=work, timeout=300)
    return work / 'install'


def test_colcon_build_installs_resolvable_executables(colcon_install, monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix_dir = colcon_install / 'dlr_hand_control'
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix_dir))
    prefix = Path(get_package_prefix('dlr_hand_control'))
    assert prefix == prefix_dir
    share = Path(get_package_share_directory('dlr_hand_control'))
    assert (share / 'package.xml').exists()
    assert (share / 'config' / 'hand_sim.yaml').exists()
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env = {**os.environ, 'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': str(prefix_dir)}
    for name in sorted(_console_scripts()):
        # Exactly what `ros2 run dlr_hand_control <name>` executes on a full install.
        executable = prefix / 'lib' / 'dlr_hand_control' / name
        assert executable.is_file() and os.access(executable, os.X_OK), executable
        result = subprocess.run([str(executable), '--help'], capture_output=True, text=True,
                                env=env, timeout=60, check=False)
        assert result.returncode == 0, (name, result.stderr)
        assert 'usage' in result.stdout.lower(), (name, result.stdout)
