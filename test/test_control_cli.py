"""``dlr-hand design-smc``: report, JSON last line, and exit codes for bad designs/configs."""

from __future__ import annotations

import json

import yaml

from dlr_hand_control.cli import main


def _write(tmp_path, parameters):
    path = tmp_path / 'joint_controller.yaml'
    path.write_text(yaml.safe_dump({'joint_controller': {'ros__parameters': parameters}}),
                    encoding='utf-8')
    return path


def test_design_smc_prints_gains_and_margins_with_json_last(capsys):
    assert main(['design-smc', '--json']) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    report = json.loads(lines[-1])
    assert report['ok'] is True
    (design,) = report['designs']
    assert len(design['joints']) == 12
    assert design['condition_17_ok'] and design['condition_18_ok']
    assert design['c2'] == 300.0 and design['surface_poles_per_s'] == [-150.0, -150.0]
    assert design['alpha1_a_per_rad'] > design['beta1_a_per_rad'] > 0.0
    text = '\n'.join(lines[:-1])
    assert '(17) c2 >= 2·sqrt(c1)' in text and '(18) c2 < min(B_m/J_m + R_m/L_m)' in text


def test_per_joint_overrides_get_their_own_design(tmp_path, capsys):
    path = _write(tmp_path, {'overrides': {'index_pip': {'smc': {'c1': 10000.0, 'c2': 200.0}}}})
    assert main(['design-smc', '--config', str(path), '--json']) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    joints = {tuple(d['joints']): d['c1'] for d in report['designs']}
    assert joints[('index_pip',)] == 10000.0 and len(joints) == 2


def test_violated_condition_exits_1_and_names_it(tmp_path, capsys):
    path = _write(tmp_path, {'smc': {'c1': 40000.0, 'c2': 300.0}})
    assert main(['design-smc', '--config', str(path), '--json']) == 1
    captured = capsys.readouterr()
    assert 'condition (17) c2 >= 2·sqrt(c1) violated' in captured.err
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert report == {'ok': False, 'error': 'design', 'message': report['message']}
    assert '(17)' in report['message']


def test_bad_config_exits_2_naming_the_key(tmp_path, capsys):
    path = _write(tmp_path, {'smc': {'gain': 1.0}})
    assert main(['design-smc', '--config', str(path)]) == 2
    assert "unknown parameter 'smc.gain'" in capsys.readouterr().err
