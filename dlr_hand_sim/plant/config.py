"""Reading the plant's parameters from a ROS 2 params file (``hand_sim: ros__parameters:``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant.joints import JOINT_NAMES
from dlr_hand_sim.plant.params import (
    PARAM_SPECS,
    PlantParams,
    build_plant_params,
    flatten_mapping,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

DEFAULT_NODE_NAME = 'hand_sim'


def read_ros_params_file(path: str | Path, node_name: str) -> dict[str, Any]:
    """Return the ``ros__parameters`` mapping of ``node_name`` (or ``/**``) in a params file.

    Raises:
        ConfigError: if the file is missing, not YAML, or has no section for the node.
    """
    file_path = Path(path)
    try:
        text = file_path.read_text(encoding='utf-8')
    except OSError as err:
        msg = f'{file_path}: cannot read params file: {err.strerror or err}'
        raise ConfigError(msg) from err
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' line {mark.line + 1}, column {mark.column + 1}:' if mark else ''
        msg = f'{file_path}:{where} not valid YAML: {getattr(err, "problem", err)}'
        raise ConfigError(msg) from err
    if not isinstance(document, dict):
        msg = f'{file_path}: expected a mapping with a {node_name!r} section'
        raise ConfigError(msg)
    for section_name in (node_name, f'/{node_name}', '/**'):
        section = document.get(section_name)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            parameters: dict[str, Any] = section['ros__parameters']
            return parameters
    msg = f'{file_path}: no "{node_name}: ros__parameters:" section'
    raise ConfigError(msg)


def plant_params_from_tree(
    parameters: Mapping[str, Any],
    joint_names: Sequence[str] = JOINT_NAMES,
    *,
    origin: str = '<parameters>',
) -> PlantParams:
    """Build plant parameters from a node's nested parameters (only the ``plant`` group)."""
    plant_tree = parameters.get('plant', {})
    if not isinstance(plant_tree, dict):
        msg = f'{origin}: "plant" must be a mapping'
        raise ConfigError(msg)
    try:
        return build_plant_params(flatten_mapping(plant_tree), joint_names)
    except ConfigError as err:
        msg = f'{origin}: {err}'
        raise ConfigError(msg) from err


def load_plant_params(
    path: str | Path,
    joint_names: Sequence[str] = JOINT_NAMES,
    *,
    node_name: str = DEFAULT_NODE_NAME,
) -> PlantParams:
    """Load and validate the plant parameters of a params file such as config/hand_sim.yaml."""
    parameters = read_ros_params_file(path, node_name)
    return plant_params_from_tree(parameters, joint_names, origin=str(path))


def render_plant_yaml(indent: str = '    ') -> str:
    """The ``plant:`` block of config/hand_sim.yaml, every key with unit and source."""
    lines = [f'{indent}plant:']
    current_group = ''
    for spec in PARAM_SPECS:
        group, _, name = spec.key.rpartition('.')
        if group != current_group:
            lines.append(f'{indent}  {group}:')
            current_group = group
        depth = indent + ('    ' if group else '  ')
        value = _yaml_number(spec.default, integer=spec.integer)
        lines.append(f'{depth}{name}: {value}  # [{spec.unit}] {spec.source}')
    return '\n'.join(lines) + '\n'


def _yaml_number(value: float, *, integer: bool) -> str:
    if integer:
        return str(int(value))
    if value == float('inf'):
        return '.inf'
    if value == float('-inf'):
        return '-.inf'
    # YAML 1.1 (PyYAML, the ROS parser) reads '1e-05' as a string: keep a '.' in the mantissa.
    mantissa, sep, exponent = repr(float(value)).partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return f'{mantissa}{sep}{exponent}'
