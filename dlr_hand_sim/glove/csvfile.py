"""Glove recordings as CSV files: one row per frame, a time column plus one column per sensor.

Format (UTF-8, comma separated, ``#`` lines are comments and may precede the header)::

    # recorded by dlr-hand glove-record-csv, profile cyberglove_22
    time_s,thumb_rotation,thumb_mcp,...,phase
    0.000000000,0.0123,0.2010,...,open
    0.010000000,0.0125,0.2024,...,open

* ``time_s``: seconds since the first frame, strictly increasing, >= 0 (read exactly to the
  nanosecond, written with 9 decimals, so a replay has the original frame intervals).
* one column per sensor of the profile, named as in the profile, any order, every sensor
  present, values in the sensor's unit and inside its range.
* an optional ``phase`` column (text) with the motion phase; replay republishes it.

Any deviation is a :class:`~dlr_hand_control.glove.errors.GloveFileError` that names the file,
the line and the column.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from dlr_hand_control.glove.errors import GloveFileError
from dlr_hand_control.glove.source import GloveSample

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import NDArray

    from dlr_hand_control.glove.profile import GloveProfile

TIME_COLUMN = 'time_s'
PHASE_COLUMN = 'phase'


@dataclass(frozen=True, eq=False)
class GloveRecording:
    """A glove file in memory: ``values[i]`` (profile order) was sampled at ``times_ns[i]``."""

    path: str
    sensor_names: tuple[str, ...]
    times_ns: NDArray[np.int64]
    values: NDArray[np.float64]
    phases: tuple[str, ...] | None

    @property
    def duration_ns(self) -> int:
        """Time of the last frame [ns]."""
        return int(self.times_ns[-1])

    def samples(self) -> list[GloveSample]:
        """All frames as :class:`GloveSample` (t_ns = time since the first frame)."""
        return [GloveSample(t_ns=int(t), values=self.values[i].copy(),
                            phase=self.phases[i] if self.phases else '')
                for i, t in enumerate(self.times_ns)]


def format_time_s(t_ns: int) -> str:
    """Exact decimal seconds with 9 digits from integer nanoseconds."""
    sign = '-' if t_ns < 0 else ''
    seconds, nanoseconds = divmod(abs(int(t_ns)), 1_000_000_000)
    return f'{sign}{seconds}.{nanoseconds:09d}'


def parse_time_ns(text: str) -> int:
    """Integer nanoseconds from decimal seconds, exactly (no float rounding).

    Raises:
        ValueError: not a finite decimal number.
    """
    try:
        value = Decimal(text.strip())
    except InvalidOperation:
        msg = f'{text!r} is not a number'
        raise ValueError(msg) from None
    if not value.is_finite():
        msg = f'{text!r} is not finite'
        raise ValueError(msg)
    return int((value * 1_000_000_000).to_integral_value())


def read_glove_csv(path: str | Path, profile: GloveProfile) -> GloveRecording:
    """Read and validate a glove CSV against ``profile``.

    Raises:
        GloveFileError: unreadable file, or a header/row that breaks the format; the message
            is ``file:line, column N (name): rule``.
    """
    path = Path(path)
    try:
        handle = path.open(encoding='utf-8', newline='')
    except OSError as err:
        msg = f'{path}: cannot read glove file: {err.strerror or err}'
        raise GloveFileError(msg) from err
    with handle:
        try:
            return _read(handle, path, profile)
        except UnicodeDecodeError as err:
            msg = f'{path}: not a UTF-8 text file ({err.reason})'
            raise GloveFileError(msg) from err
        except csv.Error as err:
            msg = f'{path}: malformed CSV: {err}'
            raise GloveFileError(msg) from err


def _read(handle: TextIO, path: Path, profile: GloveProfile) -> GloveRecording:
    reader = csv.reader(handle)
    header: list[str] | None = None
    header_line = 0
    for row in reader:
        if not row or (row[0].lstrip().startswith('#')):
            continue
        header = [cell.strip() for cell in row]
        header_line = reader.line_num
        break
    if header is None:
        msg = f'{path}:1: empty glove file (no header line {TIME_COLUMN},<sensor>,...)'
        raise GloveFileError(msg)

    def place(line: int, column: int) -> str:
        return f'{path}:{line}, column {column + 1} ({header[column]!r})'

    if header[0] != TIME_COLUMN:
        msg = f'{place(header_line, 0)}: the first column must be {TIME_COLUMN!r}'
        raise GloveFileError(msg)
    sensor_columns: dict[int, int] = {}
    phase_column: int | None = None
    seen: dict[str, int] = {}
    for column, name in enumerate(header[1:], start=1):
        if name in seen:
            msg = (f'{place(header_line, column)}: duplicate column (first is column '
                   f'{seen[name] + 1})')
            raise GloveFileError(msg)
        seen[name] = column
        if name == PHASE_COLUMN:
            phase_column = column
        elif profile.has_sensor(name):
            sensor_columns[column] = profile.index(name)
        else:
            msg = (f'{place(header_line, column)}: not a sensor of glove profile '
                   f'{profile.name!r} ({profile.source})')
            raise GloveFileError(msg)
    missing = [name for name in profile.sensor_names if name not in seen]
    if missing:
        msg = (f'{path}:{header_line}: missing column(s) for sensor(s) {", ".join(missing)} '
               f'of glove profile {profile.name!r}')
        raise GloveFileError(msg)
    lower, upper = profile.lower, profile.upper
    times: list[int] = []
    rows: list[NDArray[np.float64]] = []
    phases: list[str] = []
    for row in reader:
        line = reader.line_num
        if not row or row[0].lstrip().startswith('#'):
            continue
        if len(row) != len(header):
            msg = f'{path}:{line}: expected {len(header)} columns, found {len(row)}'
            raise GloveFileError(msg)
        try:
            t_ns = parse_time_ns(row[0])
        except ValueError as err:
            msg = f'{place(line, 0)}: {err}'
            raise GloveFileError(msg) from None
        if t_ns < 0 or (times and t_ns <= times[-1]):
            previous = format_time_s(times[-1]) if times else 'start'
            msg = (f'{place(line, 0)}: time must be >= 0 and strictly increasing '
                   f'({row[0].strip()} after {previous})')
            raise GloveFileError(msg)
        values = np.empty(profile.size)
        for column, index in sensor_columns.items():
            text = row[column].strip()
            try:
                value = float(text)
            except ValueError:
                msg = f'{place(line, column)}: {text!r} is not a number'
                raise GloveFileError(msg) from None
            if not math.isfinite(value):
                msg = f'{place(line, column)}: {text!r} is not finite'
                raise GloveFileError(msg)
            if not lower[index] <= value <= upper[index]:
                sensor = profile.sensors[index]
                msg = (f'{place(line, column)}: {value:g} is outside the sensor range '
                       f'[{sensor.lower:g}, {sensor.upper:g}] {sensor.unit}')
                raise GloveFileError(msg)
            values[index] = value
        times.append(t_ns)
        rows.append(values)
        if phase_column is not None:
            phases.append(row[phase_column].strip())
    if not rows:
        msg = f'{path}:{header_line}: the glove file has a header but no frames'
        raise GloveFileError(msg)
    return GloveRecording(path=str(path), sensor_names=profile.sensor_names,
                          times_ns=np.array(times, dtype=np.int64), values=np.vstack(rows),
                          phases=tuple(phases) if phase_column is not None else None)


class GloveCsvWriter:
    """Writes a glove CSV row by row (a context manager; the file is complete on close).

    Values are written with ``repr`` (exact round trip) unless ``decimals`` is given.
    """

    def __init__(
        self,
        path: str | Path,
        profile: GloveProfile,
        *,
        with_phase: bool = True,
        comment: str = '',
        decimals: int | None = None,
    ) -> None:
        self.path = Path(path)
        self.profile = profile
        self.with_phase = with_phase
        self.decimals = decimals
        self.rows = 0
        self._t0_ns: int | None = None
        try:
            self._handle = self.path.open('w', encoding='utf-8', newline='')
        except OSError as err:
            msg = f'{self.path}: cannot write glove file: {err.strerror or err}'
            raise GloveFileError(msg) from err
        self._writer = csv.writer(self._handle, lineterminator='\n')
        for line in comment.splitlines():
            self._handle.write(f'# {line}\n')
        header = [TIME_COLUMN, *profile.sensor_names]
        if with_phase:
            header.append(PHASE_COLUMN)
        self._writer.writerow(header)

    def write(self, sample: GloveSample) -> None:
        """Append one frame; ``time_s`` is relative to the first frame written."""
        if self._t0_ns is None:
            self._t0_ns = sample.t_ns
        if self.decimals is None:
            cells = [repr(float(value)) for value in sample.values]
        else:
            cells = [f'{value:.{self.decimals}f}' for value in sample.values]
        row = [format_time_s(sample.t_ns - self._t0_ns), *cells]
        if self.with_phase:
            row.append(sample.phase)
        self._writer.writerow(row)
        self.rows += 1

    def close(self) -> None:
        """Flush and close the file."""
        self._handle.close()

    def __enter__(self) -> GloveCsvWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_glove_csv(
    path: str | Path, profile: GloveProfile, samples: Iterable[GloveSample], **options: object
) -> Path:
    """Write all ``samples`` to ``path`` (see :class:`GloveCsvWriter` for options)."""
    with GloveCsvWriter(path, profile, **options) as writer:  # type: ignore[arg-type]
        for sample in samples:
            writer.write(sample)
    return Path(path)


class CsvSource:
    """A :class:`~dlr_hand_control.glove.source.GloveSource` replaying a recording in time.

    ``poll(t)`` returns every frame whose time has come since the previous poll. With ``loop``
    the file repeats with period ``last time + median frame interval``, so loop boundaries keep
    the recording's rate; frame times keep increasing across loops.
    """

    def __init__(self, recording: GloveRecording, *, loop: bool = False) -> None:
        self.recording = recording
        self.loop = loop
        intervals = np.diff(recording.times_ns)
        step = int(np.median(intervals)) if intervals.size else 10_000_000
        self.period_ns = recording.duration_ns + max(step, 1)
        self._next = 0  # index of the next frame in the flat (looped) sequence

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The profile's sensor names."""
        return self.recording.sensor_names

    def _time_of(self, flat_index: int) -> int:
        count = self.recording.times_ns.size
        cycle, index = divmod(flat_index, count)
        return int(self.recording.times_ns[index]) + cycle * self.period_ns

    def poll(self, t_ns: int) -> list[GloveSample]:
        """Frames with time <= ``t_ns`` that were not returned yet."""
        count = self.recording.times_ns.size
        out: list[GloveSample] = []
        while (self.loop or self._next < count) and self._time_of(self._next) <= t_ns:
            index = self._next % count
            phase = self.recording.phases[index] if self.recording.phases else ''
            out.append(GloveSample(t_ns=self._time_of(self._next),
                                   values=self.recording.values[index].copy(), phase=phase))
            self._next += 1
        return out

    def finished(self, t_ns: int) -> bool:
        """Every frame of a non-looping recording has been returned."""
        return not self.loop and self._next >= self.recording.times_ns.size
