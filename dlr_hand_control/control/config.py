"""Loading :class:`ControllerConfig` from ROS-style parameters or a params file.

ROS 2 hands a node its parameters as a flat mapping of dotted names (``smc.c1``,
``impedance.k_d_nm_per_rad``); a params file nests them under
``joint_controller: ros__parameters:``. Per-joint overrides are
``overrides.<joint>.<key>`` (e.g. ``overrides.index_pip.impedance.k_d_nm_per_rad``; the
node's own ``joints`` parameter is the list of joints it drives). Unknown keys,
wrong types and out-of-range values are a :class:`~dlr_hand_control.errors.ConfigError` naming
the key; a design that violates (17)/(18) is a :class:`~dlr_hand_control.errors.DesignError`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dlr_hand_control.control.design import Interval, MotorModel, PlantBounds, ReferenceBounds
from dlr_hand_control.control.settings import (
    ControllerConfig,
    DynamicReferenceSettings,
    ImpedanceSettings,
    JointSettings,
    ObserverSettings,
    SmcSettings,
)
from dlr_hand_control.control.specs import PARAM_SPECS, SPECS_BY_KEY, check_value
from dlr_hand_control.errors import ConfigError, DesignError
from dlr_hand_sim.errors import ConfigError as SimConfigError
from dlr_hand_sim.plant.config import read_ros_params_file
from dlr_hand_sim.plant.joints import JOINT_NAMES
from dlr_hand_sim.plant.params import flatten_mapping

if TYPE_CHECKING:
    from collections.abc import Collection, Mapping, Sequence

NODE_NAME = 'joint_controller'
#: Per-joint overrides are ``overrides.<joint>.<key>``.
OVERRIDE_PREFIX = 'overrides.'
#: Keys a node may carry that are not controller settings (ignored by the loader).
NODE_KEYS: frozenset[str] = frozenset({'use_sim_time'})
_EXTRA_HAND = re.compile(r'^hand\d+_(.+)$')

Value = float | bool | str | tuple[float, float]


def default_config_path() -> Path:
    """``config/joint_controller.yaml`` of the source tree, else of the installed package."""
    source = Path(__file__).resolve().parents[2] / 'config' / f'{NODE_NAME}.yaml'
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return source
    try:
        share = Path(get_package_share_directory('dlr_hand_control'))
    except (LookupError, ValueError):
        return source
    return share / 'config' / f'{NODE_NAME}.yaml'


def _is_hand_joint(name: str) -> bool:
    match = _EXTRA_HAND.match(name)
    return name in JOINT_NAMES or (match is not None and match.group(1) in JOINT_NAMES)


def parse_flat_parameters(
    flat: Mapping[str, object],
    joint_names: Sequence[str],
    *,
    ignore: Collection[str] = NODE_KEYS,
) -> tuple[dict[str, Value], dict[str, dict[str, Value]]]:
    """Validate flat parameters; return (global values, per-joint overrides), by key.

    A ``joints`` entry that is a list (the node's joint selection) is ignored, as are the
    ``ignore`` keys. Overrides for hand joints this controller does not run are dropped.
    """
    names = set(joint_names)
    values: dict[str, Value] = {}
    overrides: dict[str, dict[str, Value]] = {}
    for key, value in flat.items():
        if key in ignore or (key == 'joints' and isinstance(value, list | tuple)):
            continue
        if not key.startswith(OVERRIDE_PREFIX):
            values[key] = check_value(key, value)
            continue
        joint, _, sub_key = key.removeprefix(OVERRIDE_PREFIX).partition('.')
        if joint not in names and not _is_hand_joint(joint):
            msg = f'parameter {key!r} names unknown joint {joint!r}'
            raise ConfigError(msg)
        try:
            checked = check_value(sub_key, value)
        except ConfigError as err:
            msg = f'parameter {key!r}: {err}'
            raise ConfigError(msg) from err
        if joint in names:
            overrides.setdefault(joint, {})[sub_key] = checked
    return values, overrides


def settings_from_values(values: Mapping[str, Value]) -> JointSettings:
    """One joint's settings from validated values by key (missing keys take defaults)."""
    merged: dict[str, Value] = {spec.key: spec.default for spec in PARAM_SPECS}
    merged.update(values)

    def group(prefix: str) -> dict[str, Any]:
        return {key.removeprefix(prefix + '.'): value for key, value in merged.items()
                if key.startswith(prefix + '.')}

    motor = MotorModel(**group('motor'))
    bounds = PlantBounds(nominal=motor, **{name: Interval(*pair) for name, pair
                                           in group('bounds').items()})
    top: dict[str, Any] = {key: value for key, value in merged.items() if '.' not in key}
    return JointSettings(
        **top,
        bounds=bounds,
        reference_bounds=ReferenceBounds(**group('reference_bounds')),
        smc=SmcSettings(**group('smc')),
        dynamic_reference=DynamicReferenceSettings(**group('dynamic_reference')),
        impedance=ImpedanceSettings(**group('impedance')),
        observer=ObserverSettings(**group('observer')),
    )


def config_from_parameters(
    flat: Mapping[str, object],
    joint_names: Sequence[str] = JOINT_NAMES,
    *,
    ignore: Collection[str] = NODE_KEYS,
) -> ControllerConfig:
    """Build a validated, designed :class:`ControllerConfig` from flat dotted parameters.

    Args:
        flat: Parameters by dotted key, as a ROS 2 node gets them.
        joint_names: The joints of this controller, in array order.
        ignore: Node-level keys that are not controller settings.

    Raises:
        ConfigError: unknown key, wrong type, out-of-range value (the key is named).
        DesignError: the design of a joint violates (17) or (18) (joint and condition named).
    """
    names = tuple(joint_names)
    values, overrides = parse_flat_parameters(flat, names, ignore=ignore)
    cache: dict[tuple[tuple[str, Value], ...], JointSettings] = {}
    joints = []
    for name in names:
        joint_values = {**values, **overrides.get(name, {})}
        signature = tuple(sorted(joint_values.items()))
        if signature not in cache:
            try:
                cache[signature] = settings_from_values(joint_values)
            except ConfigError as err:
                where = f'joint {name!r}: ' if name in overrides else ''
                msg = f'{where}{err}'
                raise ConfigError(msg) from err
        joints.append(cache[signature])
    return ControllerConfig(names, tuple(joints))


def flatten_tree(tree: Mapping[str, Any], prefix: str = '') -> dict[str, object]:
    """Flatten nested mappings into dotted keys, as ROS 2 reads a nested params file."""
    return flatten_mapping(tree, prefix)


def read_parameters_file(path: str | Path, node_name: str = NODE_NAME) -> dict[str, object]:
    """The flat ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params file.

    Raises:
        ConfigError: the file is missing, not YAML, or has no section for the node.
    """
    try:
        return flatten_mapping(read_ros_params_file(path, node_name))
    except SimConfigError as err:
        raise ConfigError(str(err)) from err


def load_controller_config(
    path: str | Path | None = None,
    joint_names: Sequence[str] = JOINT_NAMES,
    *,
    node_name: str = NODE_NAME,
    overrides: Mapping[str, object] | None = None,
) -> ControllerConfig:
    """Load, validate and design the controller config of a params file.

    Args:
        path: The params file (default :func:`default_config_path`).
        joint_names: The joints of this controller.
        node_name: The node section to read.
        overrides: Flat parameters applied on top of the file (e.g. from a command line).

    Raises:
        ConfigError: as :func:`config_from_parameters`, prefixed with the file name.
        DesignError: likewise.
    """
    file_path = Path(path) if path is not None else default_config_path()
    flat = read_parameters_file(file_path, node_name)
    flat.update(overrides or {})
    try:
        return config_from_parameters(flat, joint_names)
    except DesignError as err:
        msg = f'{file_path}: {err}'
        raise DesignError(msg) from err
    except ConfigError as err:
        msg = f'{file_path}: {err}'
        raise ConfigError(msg) from err


def _yaml_scalar(value: Value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return value
    if isinstance(value, tuple):
        return '[' + ', '.join(_yaml_float(item) for item in value) + ']'
    return _yaml_float(value)


def _yaml_float(value: float) -> str:
    # YAML 1.1 (PyYAML, the ROS parser) reads '1e-05' as a string: keep a '.' in the mantissa.
    mantissa, sep, exponent = repr(float(value)).partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return f'{mantissa}{sep}{exponent}'


def render_parameters_yaml(indent: str = '    ') -> str:
    """The ``ros__parameters`` body of config/joint_controller.yaml, every key documented."""
    lines: list[str] = []
    current_group = None
    for spec in PARAM_SPECS:
        group, _, name = spec.key.rpartition('.')
        if group != current_group:
            if group:
                lines.append(f'{indent}{group}:')
            current_group = group
        depth = indent + ('  ' if group else '')
        value = _yaml_scalar(spec.default)
        lines.append(f'{depth}{name}: {value}  # [{spec.unit}] {spec.source}')
    return '\n'.join(lines) + '\n'


def known_keys() -> tuple[str, ...]:
    """Every key a params file may set (without the per-joint ``overrides.<joint>.`` prefix)."""
    return tuple(SPECS_BY_KEY)
