"""Controller parameters: config/joint_controller.yaml documents every key, the loader builds
the frozen settings, and every bad value is a clear error naming the key."""

from __future__ import annotations

import dataclasses
import re

import pytest
import yaml

from dlr_hand_control.control import (
    ControllerConfig,
    DynamicReferenceSettings,
    ImpedanceSettings,
    JointSettings,
    ObserverSettings,
    SmcSettings,
    config_from_parameters,
    default_config_path,
    default_plant_bounds,
    load_controller_config,
    read_parameters_file,
)
from dlr_hand_control.control.config import render_parameters_yaml
from dlr_hand_control.control.design import MotorModel, ReferenceBounds
from dlr_hand_control.control.specs import PARAM_SPECS
from dlr_hand_control.errors import ConfigError, DesignError
from dlr_hand_sim.plant import JOINT_NAMES


def test_params_file_is_the_documented_table_and_holds_every_key():
    text = default_config_path().read_text(encoding='utf-8')
    assert text.endswith(render_parameters_yaml())
    flat = read_parameters_file(default_config_path())
    assert set(flat) == {spec.key for spec in PARAM_SPECS}
    for line in text.splitlines():
        if re.match(r'^\s+\w+: \S', line) and 'ros__parameters' not in line:
            # Every value line carries '# [unit] source'.
            assert re.search(r'  # \[[^\]]+\] \S', line), line


def test_paper_values_are_the_defaults_in_si_units():
    flat = read_parameters_file(default_config_path())
    assert flat['impedance.k_d_nm_per_rad'] == 0.57       # 570 N·mm/rad
    assert flat['impedance.b_d_nm_s_per_rad'] == 6.0      # 6000 N·mm·s/rad
    assert flat['impedance.j_d_kg_m2'] == 0.0
    assert flat['observer.torque_threshold_nm'] == 0.0025  # 2.5 N·mm


def test_dataclass_defaults_equal_the_table_and_the_file():
    def as_flat(instance: object, prefix: str) -> dict[str, object]:
        out = {}
        for field in dataclasses.fields(instance):
            value = getattr(instance, field.name)
            if dataclasses.is_dataclass(value) and hasattr(value, 'lower'):
                value = (value.lower, value.upper)
            out[f'{prefix}{field.name}'] = value
        return out

    values = {'current_limit_a': JointSettings().current_limit_a}
    for instance, prefix in ((MotorModel(), 'motor.'), (ReferenceBounds(), 'reference_bounds.'),
                             (SmcSettings(), 'smc.'),
                             (DynamicReferenceSettings(), 'dynamic_reference.'),
                             (ImpedanceSettings(), 'impedance.'),
                             (ObserverSettings(), 'observer.')):
        values.update(as_flat(instance, prefix))
    bounds = as_flat(default_plant_bounds(), 'bounds.')
    bounds.pop('bounds.nominal')
    values.update(bounds)
    table = {spec.key: spec.default for spec in PARAM_SPECS}
    assert values.keys() == table.keys()
    for key, value in table.items():
        assert values[key] == pytest.approx(value, rel=1e-12) if isinstance(value, float) \
            else values[key] == value, key
    assert load_controller_config().joints[0] == JointSettings()


def test_flat_ros_parameters_with_per_joint_overrides():
    config = config_from_parameters({
        'smc.c1': 10000.0,
        'smc.c2': 250,                                    # ints are accepted for floats
        'impedance.k_d_nm_per_rad': 0.8,
        'overrides.index_pip.impedance.k_d_nm_per_rad': 1.2,
        'overrides.thumb_abd.observer.enabled': False,       # a joint this controller does not run
        'joints': ['index_mcp', 'index_pip'],             # the node's selection: ignored
        'use_sim_time': True,
    }, ('index_mcp', 'index_pip'))
    mcp, pip = config.joints
    assert mcp.impedance.k_d_nm_per_rad == 0.8 and pip.impedance.k_d_nm_per_rad == 1.2
    assert mcp.smc.c1 == pip.smc.c1 == 10000.0 and pip.smc.c2 == 250.0
    assert config.arrays.impedance.stiffness_nm_per_rad.tolist() == [0.8, 1.2]
    assert config.designs[0].c1 == 10000.0


@pytest.mark.parametrize(('flat', 'message'), [
    ({'smc.c3': 1.0}, r"unknown parameter 'smc.c3'"),
    ({'impedance.k_d_nm_per_rad': 'stiff'}, r"'impedance.k_d_nm_per_rad' must be a number in "
                                            r'N·m/rad'),
    ({'impedance.k_d_nm_per_rad': True}, r"'impedance.k_d_nm_per_rad' must be a number"),
    ({'impedance.k_d_nm_per_rad': -0.1}, r"'impedance.k_d_nm_per_rad' = -0.1 is out of range "
                                         r'\[0, 10000\] N·m/rad'),
    ({'observer.torque_threshold_nm': 0.0}, r"'observer.torque_threshold_nm' = 0.0 is out of "
                                            r'range \(0, 10\]'),
    ({'smc.equivalent_control': 1}, r"'smc.equivalent_control' must be a bool"),
    ({'smc.switching_gain': 'fast'}, r"'smc.switching_gain' must be one of scheduled, "
                                     r'worst_case'),
    ({'bounds.inertia_kg_m2': [2e-7, 1e-7]}, r"'bounds.inertia_kg_m2': lower 2e-07 must not "
                                             r'exceed upper 1e-07'),
    ({'bounds.inertia_kg_m2': 1.6e-7}, r"'bounds.inertia_kg_m2' must be a pair"),
    ({'bounds.damping_nm_s_per_rad': [2e-4, 3e-4]}, r'must contain the nominal '
                                                    r'motor.damping_nm_s_per_rad'),
    ({'observer.release_hysteresis_nm': 0.003}, r'observer.release_hysteresis_nm = 0.003 N·m '
                                                r'must be below observer.torque_threshold_nm'),
    ({'overrides.index_pip.impedance.kp': 1.0}, r"'overrides.index_pip.impedance.kp': unknown "
                                             r"parameter 'impedance.kp'"),
    ({'overrides.pinky_pip.impedance.k_d_nm_per_rad': 1.0}, r"names unknown joint 'pinky_pip'"),
    ({'overrides.index_pip.current_limit_a': 0.0}, r"'overrides.index_pip.current_limit_a': "
                                                r"parameter 'current_limit_a' = 0.0 is out of"),
])
def test_bad_parameters_are_config_errors_naming_the_key(flat, message):
    with pytest.raises(ConfigError, match=message):
        config_from_parameters(flat, JOINT_NAMES)


def test_a_design_violating_17_or_18_cannot_be_configured():
    with pytest.raises(DesignError, match=r"joint 'index_pip': condition \(17\)"):
        config_from_parameters({'overrides.index_pip.smc.c2': 100.0}, JOINT_NAMES)
    with pytest.raises(DesignError, match=r'condition \(18\)'):
        config_from_parameters({'smc.c1': 1.0e6, 'smc.c2': 7000.0}, JOINT_NAMES)


def test_controller_config_checks_its_joints():
    with pytest.raises(ConfigError, match='unique and non-empty'):
        ControllerConfig.uniform(('index_pip', 'index_pip'))
    with pytest.raises(ConfigError, match='1 joint settings given for 2 joints'):
        ControllerConfig(('index_mcp', 'index_pip'), (JointSettings(),))


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match='cannot read params file'):
        load_controller_config(tmp_path / 'missing.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('joint_controller:\n  ros__parameters: [\n', encoding='utf-8')
    with pytest.raises(ConfigError, match=r'broken.yaml: line \d+, column \d+: not valid YAML'):
        load_controller_config(broken)
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump({'hand_sim': {'ros__parameters': {}}}), encoding='utf-8')
    with pytest.raises(ConfigError, match=r'no "joint_controller: ros__parameters:" section'):
        load_controller_config(other)
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump({'joint_controller': {'ros__parameters': {
        'impedance': {'b_d_nm_s_per_rad': -1.0}}}}), encoding='utf-8')
    with pytest.raises(ConfigError, match=r"wrong.yaml: parameter 'impedance.b_d_nm_s_per_rad'"):
        load_controller_config(wrong)


def test_nested_file_with_per_joint_overrides_and_wildcard_section(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'observer': {'min_dwell_s': 0.1},
        'overrides': {'index_pip': {'observer': {'torque_threshold_nm': 0.004}}},
    }}}), encoding='utf-8')
    config = load_controller_config(path, ('index_mcp', 'index_pip'))
    assert config.joints[0].observer.torque_threshold_nm == 0.0025
    assert config.joints[1].observer.torque_threshold_nm == 0.004
    assert config.joints[1].observer.min_dwell_s == 0.1
