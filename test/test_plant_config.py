"""Loading and validating the plant's parameters (config/hand_sim.yaml)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant import (
    PARAM_SPECS,
    HandPlant,
    build_plant_params,
    default_plant_params,
    load_plant_params,
)
from dlr_hand_sim.plant.config import render_plant_yaml
from dlr_hand_sim.plant.params import flatten_mapping

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'hand_sim.yaml'


def test_config_file_documents_every_parameter_with_its_default():
    tree = yaml.safe_load(CONFIG.read_text())['hand_sim']['ros__parameters']['plant']
    flat = flatten_mapping(tree)
    assert set(flat) == {spec.key for spec in PARAM_SPECS}
    for spec in PARAM_SPECS:
        assert flat[spec.key] == pytest.approx(spec.default), spec.key
    # Every line carries the unit and the source: the file holds the rendered block verbatim.
    assert render_plant_yaml() in CONFIG.read_text()


def test_config_file_loads_to_the_defaults():
    loaded = load_plant_params(CONFIG)
    default = default_plant_params()
    np.testing.assert_array_equal(loaded.motor.torque_constant_nm_per_a,
                                  default.motor.torque_constant_nm_per_a)
    assert loaded.substeps == default.substeps
    assert math.isinf(loaded.environment.upper_obstacle_rad[0])


def test_table1_values_and_derived_gear_ratio():
    params = default_plant_params()
    assert params.motor.torque_constant_nm_per_a[0] == 9.0e-3
    assert params.motor.rotor_inertia_kg_m2[0] == 1.62e-7
    assert params.motor.resistance_ohm[0] == 7.0
    assert params.transmission.sensing_joint_stiffness_nm_per_rad[0] == 27.3
    assert params.gear_ratio[0] == pytest.approx(1.05 * 323)
    # The reflected motor inertia at the joint the controller issue quotes (~0.017 kg·m²).
    reflected = params.motor.rotor_inertia_kg_m2[0] * params.gear_ratio[0] ** 2
    assert reflected == pytest.approx(0.0186, rel=0.01)


def test_per_joint_overrides_apply_to_one_joint_only():
    params = build_plant_params({
        'joints.index_pip.environment.upper_obstacle_rad': 0.25,
        'joints.index_pip.limits.upper_rad': 1.5,
        'motor.current_limit_a': 3.0,
    })
    pip = params.index_of('index_pip')
    assert params.environment.upper_obstacle_rad[pip] == 0.25
    assert math.isinf(params.environment.upper_obstacle_rad[pip - 1])
    assert params.link.upper_limit_rad[pip] == 1.5
    assert np.all(params.motor.current_limit_a == 3.0)


@pytest.mark.parametrize(('flat', 'pattern'), [
    ({'motor.resistance_ohm': 'seven'}, r"'motor.resistance_ohm' must be a number in Ω"),
    ({'motor.resistance_ohm': -1.0}, r"'motor.resistance_ohm' = -1.0 is out of range"),
    ({'motor.resistance_ohm': float('nan')}, r"'motor.resistance_ohm' = nan is out of range"),
    ({'motor.resistence_ohm': 7.0}, r"unknown parameter 'motor.resistence_ohm'"),
    ({'substeps': 2.5}, r"'substeps' must be an integer"),
    ({'substeps': True}, r"'substeps' must be a number"),
    ({'joints.pinky_pip.motor.resistance_ohm': 7.0}, r"unknown joint 'pinky_pip'"),
    ({'joints.index_pip.substeps': 8}, r"'substeps' cannot be set per joint"),
    ({'joints.index_pip.limits.upper_rad': -0.5}, r'index_pip.*lower_rad must be below'),
    ({'environment.lower_obstacle_rad': 1.0, 'environment.upper_obstacle_rad': 0.5},
     r'lower_obstacle_rad must be below'),
])
def test_bad_values_are_rejected_naming_the_key(flat, pattern):
    with pytest.raises(ConfigError, match=pattern):
        build_plant_params(flat)


def test_broken_files_are_clear_errors(tmp_path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ConfigError, match=r'missing.yaml: cannot read params file'):
        load_plant_params(missing)
    broken = tmp_path / 'broken.yaml'
    broken.write_text('hand_sim:\n  ros__parameters:\n    plant: [1, 2\n')
    with pytest.raises(ConfigError, match=r'broken.yaml: line \d+, column \d+: not valid YAML'):
        load_plant_params(broken)
    other = tmp_path / 'other.yaml'
    other.write_text('joint_controller:\n  ros__parameters: {}\n')
    with pytest.raises(ConfigError, match=r'no "hand_sim: ros__parameters:" section'):
        load_plant_params(other)
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('hand_sim:\n  ros__parameters:\n    plant:\n      motor:\n'
                     '        current_limit_a: 500.0\n')
    with pytest.raises(ConfigError, match=r"wrong.yaml: parameter 'motor.current_limit_a'"):
        load_plant_params(wrong)


def test_environment_changes_are_validated():
    plant = HandPlant(default_plant_params())
    moved = plant.with_environment(upper_obstacle_rad=0.3)
    assert np.all(moved.params.environment.upper_obstacle_rad == 0.3)
    assert math.isinf(plant.params.environment.upper_obstacle_rad[0])  # original unchanged
    with pytest.raises(ConfigError, match='unknown environment field'):
        plant.with_environment(wall_rad=0.3)
    with pytest.raises(ConfigError, match='must not be NaN'):
        plant.with_environment(upper_obstacle_rad=float('nan'))
    with pytest.raises(ConfigError, match='must be >= 0'):
        plant.with_environment(stiffness_nm_per_rad=-1.0)
    with pytest.raises(ConfigError, match='below upper_obstacle_rad'):
        plant.with_environment(lower_obstacle_rad=0.5, upper_obstacle_rad=0.2)
