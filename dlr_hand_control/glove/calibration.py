"""Per-sensor glove calibration: gain/offset or a piecewise-linear table, fit and file I/O.

A raw driver value ``r`` becomes ``gain * r + offset`` or, for a table sensor,
``interp(r, table_raw, table)`` with linear extrapolation past the ends (clamping would hide a
sensor that drifted; the bridge rejects values outside the profile range anyway). Sensors not
listed are identity. All values are in the sensor's unit (rad, or N·m for a torque sensor).

File written by ``dlr-hand calibrate-glove`` and read by ``glove_bridge``::

    glove_calibration:
      profile: cyberglove_22
      sensors:
        index_mcp: {gain: 0.81, offset: -0.079, fit: gain_offset, residual_rms: 0.0021}
        index_pip: {table_raw: [-0.2, 0.8, 1.9], table: [-0.25, 0.9, 2.0]}
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from dlr_hand_control.glove.errors import GloveError, GloveFileError
from dlr_hand_control.glove.yamlio import load_yaml

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

    from dlr_hand_control.glove.profile import GloveProfile

#: Fitted gains outside this range mean the poses were not held (or a sensor is broken).
PLAUSIBLE_GAIN = (0.2, 5.0)
#: Nominal spread below which a sensor's gain is not identifiable from the poses [sensor unit].
MIN_NOMINAL_SPREAD = 1e-3
_INFO_KEYS = {'fit', 'residual_rms', 'samples'}


class FitKind(IntEnum):
    """How a sensor's calibration was obtained."""

    GAIN_OFFSET = 0  #: least squares of gain and offset over all pose samples
    OFFSET_ONLY = 1  #: the poses do not move this sensor: gain kept at 1, offset = mean error
    MANUAL = 2  #: given by hand (a table, or gain/offset typed into a file or parameter)


@dataclass(frozen=True)
class SensorCalibration:
    """Calibration of one sensor: either ``gain``/``offset`` or a ``table_raw`` -> ``table``."""

    sensor: str
    gain: float = 1.0
    offset: float = 0.0
    table_raw: tuple[float, ...] = ()
    table: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.table_raw or self.table:
            if self.gain != 1.0 or self.offset != 0.0:
                msg = 'table: give either gain/offset or table_raw/table, not both'
                raise GloveError(msg)
            if len(self.table_raw) != len(self.table) or len(self.table) < 2:
                msg = (f'table: table_raw and table need the same length >= 2 '
                       f'(got {len(self.table_raw)} and {len(self.table)})')
                raise GloveError(msg)
            if not all(math.isfinite(v) for v in (*self.table_raw, *self.table)):
                msg = 'table: values must be finite'
                raise GloveError(msg)
            steps = np.diff(self.table_raw)
            if np.any(steps <= 0.0):
                where = int(np.argmax(steps <= 0.0)) + 1
                msg = (f'table_raw: must be strictly increasing (entry {where} = '
                       f'{self.table_raw[where]} after {self.table_raw[where - 1]})')
                raise GloveError(msg)
            return
        if not math.isfinite(self.gain) or not 1e-3 <= abs(self.gain) <= 1e3:
            msg = f'gain: must be finite with 1e-3 <= |gain| <= 1e3 (got {self.gain})'
            raise GloveError(msg)
        if not math.isfinite(self.offset) or abs(self.offset) > 10.0:
            msg = f'offset: must be finite with |offset| <= 10 (got {self.offset})'
            raise GloveError(msg)

    @property
    def is_table(self) -> bool:
        """Whether this is a piecewise-linear table."""
        return bool(self.table)


def interp_extrapolate(
    x: NDArray[np.float64] | float, xp: NDArray[np.float64], fp: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Piecewise-linear interpolation through ``(xp, fp)``, extrapolating the end segments."""
    x = np.asarray(x, dtype=float)
    y = np.interp(x, xp, fp)
    low_slope = (fp[1] - fp[0]) / (xp[1] - xp[0])
    high_slope = (fp[-1] - fp[-2]) / (xp[-1] - xp[-2])
    y = np.where(x < xp[0], fp[0] + (x - xp[0]) * low_slope, y)
    return np.where(x > xp[-1], fp[-1] + (x - xp[-1]) * high_slope, y)


@dataclass(frozen=True, eq=False)
class Calibration:
    """Vectorised calibration of a whole frame (profile order)."""

    profile_name: str
    sensor_names: tuple[str, ...]
    gain: NDArray[np.float64]
    offset: NDArray[np.float64]
    tables: Mapping[int, tuple[NDArray[np.float64], NDArray[np.float64]]]

    def apply(self, raw: NDArray[np.float64]) -> NDArray[np.float64]:
        """Calibrated values from raw driver values (profile order)."""
        out = self.gain * raw + self.offset
        for index, (xp, fp) in self.tables.items():
            out[index] = interp_extrapolate(raw[index], xp, fp)
        return out

    @classmethod
    def identity(cls, profile: GloveProfile) -> Calibration:
        """No calibration: every sensor passes through unchanged."""
        return cls.from_sensors(profile, {})

    @classmethod
    def from_sensors(
        cls, profile: GloveProfile, sensors: Mapping[str, SensorCalibration]
    ) -> Calibration:
        """Build from per-sensor entries; unlisted sensors are identity.

        Raises:
            GloveError: an entry names a sensor the profile does not have.
        """
        gain = np.ones(profile.size)
        offset = np.zeros(profile.size)
        tables: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        for name, entry in sensors.items():
            index = profile.index(name)
            if entry.is_table:
                tables[index] = (np.array(entry.table_raw), np.array(entry.table))
            else:
                gain[index] = entry.gain
                offset[index] = entry.offset
        return cls(profile_name=profile.name, sensor_names=profile.sensor_names, gain=gain,
                   offset=offset, tables=tables)


def load_calibration(path: str | Path, profile: GloveProfile) -> dict[str, SensorCalibration]:
    """Read a calibration YAML and check it against ``profile``.

    Raises:
        GloveFileError: unreadable or malformed file, wrong profile, unknown sensor or a
            broken rule; the message names the file, the line and the key.
    """
    doc = load_yaml(path)
    if not isinstance(doc.data, dict) or 'glove_calibration' not in doc.data:
        raise doc.error((), "missing top-level key 'glove_calibration'")
    body = doc.data['glove_calibration']
    base: tuple[str | int, ...] = ('glove_calibration',)
    if not isinstance(body, dict):
        raise doc.error(base, 'must be a mapping')
    for key in body:
        if key not in ('profile', 'sensors', 'created_utc', 'method', 'note'):
            raise doc.error((*base, key), 'unknown key (allowed: created_utc, method, note, '
                            'profile, sensors)')
    if body.get('profile') != profile.name:
        raise doc.error((*base, 'profile'), f'calibration is for glove profile '
                        f'{body.get("profile")!r}, but the bridge uses {profile.name!r} '
                        f'({profile.source})')
    sensors_raw = body.get('sensors', {}) or {}
    if not isinstance(sensors_raw, dict):
        raise doc.error((*base, 'sensors'), 'must be a mapping of sensor -> calibration')
    out: dict[str, SensorCalibration] = {}
    for name, entry in sensors_raw.items():
        key = (*base, 'sensors', name)
        if not profile.has_sensor(name):
            raise doc.error(key, f'{name!r} is not a sensor of glove profile {profile.name!r}')
        try:
            out[name] = sensor_calibration_from_values(name, entry)
        except GloveError as err:
            item = str(err).split(':', 1)[0]
            raise doc.error((*key, item), str(err).split(': ', 1)[-1]) from err
    return out


def sensor_calibration_from_values(name: str, entry: Any) -> SensorCalibration:
    """One :class:`SensorCalibration` from a loosely typed mapping (YAML or ROS parameters)."""
    if not isinstance(entry, dict):
        msg = f'{name}: must be a mapping with gain/offset or table_raw/table'
        raise GloveError(msg)
    allowed = {'gain', 'offset', 'table_raw', 'table'} | _INFO_KEYS
    for key in entry:
        if key not in allowed:
            msg = f'{key}: unknown key (allowed: {", ".join(sorted(allowed))})'
            raise GloveError(msg)
    values: dict[str, Any] = {}
    for key in ('gain', 'offset'):
        if key in entry:
            values[key] = _as_float(key, entry[key])
    for key in ('table_raw', 'table'):
        if key in entry:
            raw = entry[key]
            if not isinstance(raw, list | tuple):
                msg = f'{key}: must be a list of numbers (got {raw!r})'
                raise GloveError(msg)
            values[key] = tuple(_as_float(key, item) for item in raw)
    return SensorCalibration(sensor=name, **values)


def _as_float(key: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        msg = f'{key}: must be a number (got {raw!r})'
        raise GloveError(msg)
    return float(raw)


@dataclass(frozen=True)
class SensorFit:
    """Result of fitting one sensor: ``nominal ≈ gain * raw + offset``."""

    sensor: str
    gain: float
    offset: float
    fit: FitKind
    residual_rms: float
    samples: int


def fit_calibration(
    profile: GloveProfile,
    pose_samples: Mapping[str, NDArray[np.float64]],
    *,
    gain_bounds: tuple[float, float] = PLAUSIBLE_GAIN,
) -> tuple[SensorFit, ...]:
    """Least-squares gain/offset of every sensor against the poses' nominal values.

    Args:
        profile: gives the nominal value of every sensor in every pose.
        pose_samples: raw frames recorded while the user held each pose, ``(m_i, n_sensors)``
            arrays keyed by pose name (profile order of columns).
        gain_bounds: plausible ``|gain|`` range; a fit outside it is an error.

    Returns:
        One fit per sensor, profile order. A sensor whose nominal value is the same in every
        recorded pose (wrist, palm arch, a torque pad) cannot have its gain identified: it gets
        gain 1 and the offset that makes its mean match (``FitKind.OFFSET_ONLY``).

    Raises:
        GloveError: no samples, a pose unknown to the profile, a sensor that did not move
            although the poses say it should, or an implausible gain.
    """
    if not pose_samples:
        msg = 'calibration: no pose samples were recorded'
        raise GloveError(msg)
    raw_parts: list[NDArray[np.float64]] = []
    nominal_parts: list[NDArray[np.float64]] = []
    for pose_name, given in pose_samples.items():
        samples = np.asarray(given, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != profile.size or samples.shape[0] == 0:
            msg = (f'calibration: pose {pose_name!r} needs a non-empty (m, {profile.size}) '
                   f'array of frames (got shape {samples.shape})')
            raise GloveError(msg)
        raw_parts.append(samples)
        nominal_parts.append(np.broadcast_to(profile.pose(pose_name), samples.shape))
    raw = np.vstack(raw_parts)
    nominal = np.vstack(nominal_parts)
    fits: list[SensorFit] = []
    for index, sensor in enumerate(profile.sensors):
        x, y = raw[:, index], nominal[:, index]
        if np.ptp(y) < MIN_NOMINAL_SPREAD:
            offset = float(np.mean(y - x))
            residual = y - (x + offset)
            fits.append(SensorFit(sensor.name, 1.0, offset, FitKind.OFFSET_ONLY,
                                  float(np.sqrt(np.mean(residual**2))), x.size))
            continue
        pose_means = [float(np.mean(part[:, index])) for part in raw_parts]
        if np.ptp(pose_means) < 0.05 * np.ptp(y):
            msg = (f'calibration: sensor {sensor.name!r} hardly changed between the poses '
                   f'(raw spread {np.ptp(pose_means):.4g}, nominal spread {np.ptp(y):.4g} '
                   f'{sensor.unit}); is it connected, and were the poses held?')
            raise GloveError(msg)
        design = np.column_stack([x, np.ones_like(x)])
        (gain, offset), *_ = np.linalg.lstsq(design, y, rcond=None)
        if not gain_bounds[0] <= abs(gain) <= gain_bounds[1]:
            msg = (f'calibration: sensor {sensor.name!r} fitted gain {gain:.4g} is outside '
                   f'the plausible range {gain_bounds}; were the poses held as prompted?')
            raise GloveError(msg)
        residual = y - (gain * x + offset)
        fits.append(SensorFit(sensor.name, float(gain), float(offset), FitKind.GAIN_OFFSET,
                              float(np.sqrt(np.mean(residual**2))), x.size))
    return tuple(fits)


def write_calibration(
    path: str | Path, profile: GloveProfile, fits: tuple[SensorFit, ...], *, note: str = ''
) -> Path:
    """Write fits as a calibration YAML that :func:`load_calibration` and the bridge read.

    Raises:
        GloveFileError: the file cannot be written.
    """
    path = Path(path)
    sensors = {
        fit.sensor: {
            'gain': round(fit.gain, 9),
            'offset': round(fit.offset, 9),
            'fit': fit.fit.name.lower(),
            'residual_rms': round(fit.residual_rms, 9),
            'samples': fit.samples,
        }
        for fit in fits
    }
    body: dict[str, Any] = {
        'profile': profile.name,
        'created_utc': datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%dT%H:%M:%SZ'),
        'method': 'least squares of nominal = gain * raw + offset over the calibration poses',
    }
    if note:
        body['note'] = note
    body['sensors'] = sensors
    header = (f'# Glove calibration for profile {profile.name} ({profile.source}).\n'
              '# Calibrated value = gain * raw + offset (sensor units). Load it in glove_bridge '
              'with -p calibration_file:=<this file>.\n')
    try:
        path.write_text(header + yaml.safe_dump({'glove_calibration': body}, sort_keys=False),
                        encoding='utf-8')
    except OSError as err:
        msg = f'{path}: cannot write calibration: {err.strerror or err}'
        raise GloveFileError(msg) from err
    return path
