"""Glove profiles: which sensors a glove has, their valid ranges, rest values and nominal poses.

A profile is a YAML file (``config/glove_profiles/*.yaml``), so supporting another glove is a
new file, not new code. Layout (every value in the sensor's ``unit``; angles in radians)::

    glove_profile:
      name: cyberglove_22            # [a-z0-9_], used to key per-glove bridge parameters
      description: free text
      sensors:                       # order = column order of arrays in the core
        - {name: index_mcp, kind: flexion, finger: index, range: [-0.5, 1.9], default: 0.0}
      poses:                         # nominal sensor values of named hand poses
        flat: {prompt: 'Lay the hand flat', values: {index_mcp: 0.0}}   # unnamed -> default
      mapping:                       # optional default glove -> hand mapping (see mapping.py)
        index_mcp: {sensors: [index_mcp], weights: [1.0], offset_rad: 0.0}

``range`` is what the glove driver can physically report: a frame with a value outside it is
rejected by the bridge. The poses ``flat``, ``fist``, ``spread`` and ``thumb_opposition`` are
the calibration poses (their values are the targets of the least-squares fit); ``pinch`` and
``point`` complete the built-in motions of ``glove_publisher``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.glove.errors import GloveError, GloveFileError
from dlr_hand_control.glove.yamlio import YamlDoc, load_yaml

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

    from dlr_hand_control.glove.mapping import MappingRow

CALIBRATION_POSES: tuple[str, ...] = ('flat', 'fist', 'spread', 'thumb_opposition')
MOTION_POSES: tuple[str, ...] = ('pinch', 'point')
REQUIRED_POSES: tuple[str, ...] = CALIBRATION_POSES + MOTION_POSES
FINGER_GROUPS: tuple[str, ...] = (
    'thumb', 'index', 'middle', 'ring', 'pinky', 'palm', 'wrist', 'none',
)
UNITS: tuple[str, ...] = ('rad', 'nm')
_NAME_RE = re.compile(r'^[a-z][a-z0-9_]*$')
#: The sensor name that, when a profile has it, carries a desired grasp torque [N·m].
GRASP_TORQUE_SENSOR = 'grasp_torque'


class SensorKind(IntEnum):
    """What a glove sensor measures."""

    FLEXION = 0  #: bending of a finger joint (or of a whole finger on simple gloves) [rad]
    ABDUCTION = 1  #: spread between neighbouring fingers or of the thumb [rad]
    ROTATION = 2  #: thumb roll across the palm [rad]
    OTHER = 3  #: palm arch, wrist: measured but usually without a hand counterpart [rad]
    TORQUE = 4  #: a desired grasp torque (e.g. from a fingertip pressure pad) [N·m]


@dataclass(frozen=True)
class GloveSensor:
    """One glove sensor. ``lower``/``upper``/``default`` are in ``unit`` (``rad`` or ``nm``)."""

    name: str
    kind: SensorKind
    finger: str
    lower: float
    upper: float
    default: float
    unit: str = 'rad'

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            msg = f'name {self.name!r}: must match [a-z][a-z0-9_]* (it becomes a CSV column)'
            raise GloveError(msg)
        if self.finger not in FINGER_GROUPS:
            msg = f'finger {self.finger!r}: must be one of {", ".join(FINGER_GROUPS)}'
            raise GloveError(msg)
        if self.unit not in UNITS:
            msg = f'unit {self.unit!r}: must be one of {", ".join(UNITS)}'
            raise GloveError(msg)
        if (self.kind == SensorKind.TORQUE) != (self.unit == 'nm'):
            msg = f'unit {self.unit!r}: kind torque needs unit nm, and only torque uses nm'
            raise GloveError(msg)
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            msg = f'range [{self.lower}, {self.upper}]: needs finite lower < upper'
            raise GloveError(msg)
        if not self.lower <= self.default <= self.upper:
            msg = f'default {self.default}: must lie inside range [{self.lower}, {self.upper}]'
            raise GloveError(msg)


@dataclass(frozen=True, eq=False)
class GlovePose:
    """A named hand pose: the nominal value of every sensor (profile order) and a user prompt."""

    name: str
    prompt: str
    values: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class GloveProfile:
    """A glove's sensor layout. Arrays are in sensor order (the order of :attr:`sensors`)."""

    name: str
    description: str
    sensors: tuple[GloveSensor, ...]
    poses: Mapping[str, GlovePose]
    mapping_rows: Mapping[str, MappingRow] | None = None
    source: str = '<memory>'
    _index: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            msg = f'name {self.name!r}: must match [a-z][a-z0-9_]* (it keys bridge parameters)'
            raise GloveError(msg)
        if not self.sensors:
            msg = 'sensors: a profile needs at least one sensor'
            raise GloveError(msg)
        index: dict[str, int] = {}
        for position, sensor in enumerate(self.sensors):
            if sensor.name in index:
                msg = f'sensors[{position}].name {sensor.name!r}: duplicate sensor name'
                raise GloveError(msg)
            index[sensor.name] = position
        object.__setattr__(self, '_index', index)
        missing = [name for name in REQUIRED_POSES if name not in self.poses]
        if missing:
            msg = f'poses: missing required pose(s) {", ".join(missing)}'
            raise GloveError(msg)
        for pose in self.poses.values():
            if pose.values.shape != (len(self.sensors),):
                msg = f'poses.{pose.name}: needs one value per sensor'
                raise GloveError(msg)

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Sensor names in profile order (= JointState names a glove publishes)."""
        return tuple(sensor.name for sensor in self.sensors)

    @property
    def size(self) -> int:
        """Number of sensors."""
        return len(self.sensors)

    def index(self, name: str) -> int:
        """Position of sensor ``name`` in profile order.

        Raises:
            GloveError: the profile has no sensor of that name.
        """
        try:
            return self._index[name]
        except KeyError:
            msg = f'sensor {name!r} is not in glove profile {self.name!r} ({self.source})'
            raise GloveError(msg) from None

    def has_sensor(self, name: str) -> bool:
        """Whether the profile has a sensor called ``name``."""
        return name in self._index

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower bounds of the valid ranges (a copy), profile order."""
        return np.array([sensor.lower for sensor in self.sensors])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper bounds of the valid ranges (a copy), profile order."""
        return np.array([sensor.upper for sensor in self.sensors])

    @property
    def defaults(self) -> NDArray[np.float64]:
        """Rest values (a copy), profile order."""
        return np.array([sensor.default for sensor in self.sensors])

    def pose(self, name: str) -> NDArray[np.float64]:
        """Nominal sensor values of pose ``name`` (a copy).

        Raises:
            GloveError: the profile has no such pose.
        """
        try:
            return self.poses[name].values.copy()
        except KeyError:
            msg = (f'glove profile {self.name!r} ({self.source}) has no pose {name!r}; '
                   f'it has {", ".join(self.poses)}')
            raise GloveError(msg) from None

    def sensors_of(self, finger: str, kind: SensorKind | None = None) -> tuple[int, ...]:
        """Indices of the sensors of one finger group (optionally only one kind)."""
        return tuple(
            index for index, sensor in enumerate(self.sensors)
            if sensor.finger == finger and (kind is None or sensor.kind == kind)
        )


def load_profile(path: str | Path) -> GloveProfile:
    """Load and validate a glove profile YAML file.

    Raises:
        GloveFileError: unreadable file, bad YAML, or a broken rule; the message names the
            file, the line and the key.
    """
    doc = load_yaml(path)
    root = _mapping(doc, (), doc.data)
    body = _mapping(doc, ('glove_profile',), _require(doc, (), root, 'glove_profile'))
    _no_unknown(doc, ('glove_profile',), body,
                {'name', 'description', 'sensors', 'poses', 'mapping'})
    _no_unknown(doc, (), root, {'glove_profile'})
    base = ('glove_profile',)
    name = _string(doc, (*base, 'name'), _require(doc, base, body, 'name'))
    description = str(body.get('description', ''))
    raw_sensors = _require(doc, base, body, 'sensors')
    if not isinstance(raw_sensors, list) or not raw_sensors:
        raise doc.error((*base, 'sensors'), 'must be a non-empty list of sensors')
    sensors: list[GloveSensor] = []
    seen: dict[str, int] = {}
    for position, raw in enumerate(raw_sensors):
        key = (*base, 'sensors', position)
        sensor = _sensor(doc, key, raw)
        if sensor.name in seen:
            raise doc.error((*key, 'name'), f'duplicate sensor name {sensor.name!r} '
                            f'(first at sensors[{seen[sensor.name]}])')
        seen[sensor.name] = position
        sensors.append(sensor)
    poses = _poses(doc, (*base, 'poses'), _require(doc, base, body, 'poses'), sensors)
    try:
        profile = GloveProfile(name=name, description=description, sensors=tuple(sensors),
                               poses=poses, source=str(doc.path))
    except GloveError as err:
        raise doc.error(base, str(err)) from err
    if 'mapping' in body:
        from dlr_hand_control.glove.mapping import HandMapping, rows_from_yaml

        rows = rows_from_yaml(doc, (*base, 'mapping'), body['mapping'])
        try:
            HandMapping.from_rows(rows, profile, where=lambda joint, item: doc.where(
                tuple(part for part in (*base, 'mapping', joint, item) if part)))
        except GloveError as err:
            raise GloveFileError(str(err)) from err
        profile = GloveProfile(name=name, description=description, sensors=tuple(sensors),
                               poses=poses, mapping_rows=rows, source=str(doc.path))
    return profile


def _sensor(doc: YamlDoc, key: tuple[str | int, ...], raw: Any) -> GloveSensor:
    body = _mapping(doc, key, raw)
    _no_unknown(doc, key, body, {'name', 'kind', 'finger', 'unit', 'range', 'default'})
    name = _string(doc, (*key, 'name'), _require(doc, key, body, 'name'))
    kind_text = _string(doc, (*key, 'kind'), _require(doc, key, body, 'kind'))
    try:
        kind = SensorKind[kind_text.upper()]
    except KeyError:
        choices = ', '.join(kind.name.lower() for kind in SensorKind)
        raise doc.error((*key, 'kind'), f'{kind_text!r} is not one of {choices}') from None
    finger = _string(doc, (*key, 'finger'), body.get('finger', 'none'))
    unit = _string(doc, (*key, 'unit'), body.get('unit', 'nm' if kind == SensorKind.TORQUE
                                                   else 'rad'))
    bounds = _require(doc, key, body, 'range')
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise doc.error((*key, 'range'), 'must be a list [lower, upper]')
    lower = _number(doc, (*key, 'range', 0), bounds[0])
    upper = _number(doc, (*key, 'range', 1), bounds[1])
    default = _number(doc, (*key, 'default'), body.get('default', 0.0))
    try:
        return GloveSensor(name=name, kind=kind, finger=finger, lower=lower, upper=upper,
                           default=default, unit=unit)
    except GloveError as err:
        field_name = str(err).split(' ', 1)[0]
        raise doc.error((*key, field_name if field_name in body else 'name'), str(err)) from err


def _poses(
    doc: YamlDoc, key: tuple[str | int, ...], raw: Any, sensors: list[GloveSensor]
) -> dict[str, GlovePose]:
    body = _mapping(doc, key, raw)
    index = {sensor.name: position for position, sensor in enumerate(sensors)}
    missing = [name for name in REQUIRED_POSES if name not in body]
    if missing:
        raise doc.error(key, f'missing required pose(s) {", ".join(missing)} '
                        f'(required: {", ".join(REQUIRED_POSES)})')
    poses: dict[str, GlovePose] = {}
    for pose_name, pose_raw in body.items():
        pose_key = (*key, pose_name)
        pose_body = _mapping(doc, pose_key, pose_raw)
        _no_unknown(doc, pose_key, pose_body, {'prompt', 'values'})
        values = np.array([sensor.default for sensor in sensors])
        given = _mapping(doc, (*pose_key, 'values'), pose_body.get('values', {}) or {})
        for sensor_name, value_raw in given.items():
            value_key = (*pose_key, 'values', sensor_name)
            if sensor_name not in index:
                raise doc.error(value_key, f'{sensor_name!r} is not a sensor of this profile')
            value = _number(doc, value_key, value_raw)
            sensor = sensors[index[sensor_name]]
            if not sensor.lower <= value <= sensor.upper:
                raise doc.error(value_key, f'{value} is outside the sensor range '
                                f'[{sensor.lower}, {sensor.upper}]')
            values[index[sensor_name]] = value
        prompt = str(pose_body.get('prompt', pose_name.replace('_', ' ')))
        poses[pose_name] = GlovePose(name=pose_name, prompt=prompt, values=values)
    return poses


def _require(doc: YamlDoc, key: tuple[str | int, ...], body: dict[str, Any], name: str) -> Any:
    if name not in body:
        raise doc.error(key, f'missing required key {name!r}')
    return body[name]


def _mapping(doc: YamlDoc, key: tuple[str | int, ...], raw: Any) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise doc.error(key, f'must be a mapping (got {type(raw).__name__})')
    return raw


def _no_unknown(
    doc: YamlDoc, key: tuple[str | int, ...], body: dict[str, Any], allowed: set[str]
) -> None:
    for name in body:
        if name not in allowed:
            raise doc.error((*key, name), f'unknown key (allowed: {", ".join(sorted(allowed))})')


def _string(doc: YamlDoc, key: tuple[str | int, ...], raw: Any) -> str:
    if not isinstance(raw, str) or not raw:
        raise doc.error(key, f'must be a non-empty string (got {raw!r})')
    return raw


def _number(doc: YamlDoc, key: tuple[str | int, ...], raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise doc.error(key, f'must be a number (got {raw!r})')
    value = float(raw)
    if not math.isfinite(value):
        raise doc.error(key, f'must be finite (got {raw!r})')
    return value


def config_roots() -> tuple[Path, ...]:
    """Where relative config paths are looked up after the working directory.

    The installed package share directory (``ros2 run`` on a full install), then the source
    tree this module lives in (editable install, tests).
    """
    roots: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        roots.append(Path(get_package_share_directory('dlr_hand_control', print_warning=False)))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    roots.append(Path(__file__).resolve().parents[2])
    return tuple(roots)


def resolve_config_path(path: str | Path) -> Path:
    """Resolve a config path: absolute as is; relative against cwd, then :func:`config_roots`.

    Returns the path unchanged when nothing matches, so the reader's error names what was asked.
    """
    path = Path(path).expanduser()
    if path.is_absolute() or path.exists():
        return path
    for root in config_roots():
        candidate = root / path
        if candidate.exists():
            return candidate
    return path


DEFAULT_PROFILE = 'config/glove_profiles/cyberglove_22.yaml'
