"""The results file: JSON lines, a header then one line per finished sample.

Line 1 is the header (``"type": "header"``): the sweep's specification, so ``--resume`` can
refuse a file of another sweep. Every further line is one :class:`SampleResult`
(``"type": "sample"``), appended and flushed (and fsynced) as soon as the sample finishes, in
completion order. Non-finite floats are written as the strings ``"inf"``, ``"-inf"``,
``"nan"`` so every line is standard JSON. An interrupted write leaves at most one partial last
line; reading ignores it and appending first cuts it off.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING, Any

from dlr_hand_control.sweep.errors import ResultsFileError
from dlr_hand_control.sweep.pid import PidGains
from dlr_hand_control.sweep.sampling import SamplingMethod
from dlr_hand_control.sweep.tasks import ControllerKind, SampleResult, TargetOutcome

if TYPE_CHECKING:
    from pathlib import Path
    from types import TracebackType

#: Version of the line format.
FORMAT_VERSION = 1


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs; equal specs plan equal samples and give equal results.

    Attributes:
        experiment: ``fig7b``, ``fig7c`` or ``fig7d``.
        controllers: Controllers under test, each on every sample.
        samples: Number of plants N.
        spread: ±fraction of the defaults.
        seed: Seed of the sampling.
        method: ``uniform`` or ``lhs``.
        config_path: Controller params file ('' = config/joint_controller.yaml).
        pid_gains: Gains of the PID baseline.
        design_bounds: J_m, B_m, K_I, R_m, L_m and the motor friction span the controller's
            design bounds (``bounds.*`` of the params file) instead of ±spread.
    """

    experiment: str
    controllers: tuple[ControllerKind, ...]
    samples: int
    spread: float
    seed: int
    method: SamplingMethod
    config_path: str = ''
    pid_gains: PidGains = field(default_factory=PidGains)
    design_bounds: bool = False

    def header(self) -> dict[str, Any]:
        """The header line's content."""
        return {
            'type': 'header', 'format': FORMAT_VERSION, 'experiment': self.experiment,
            'controllers': [c.value for c in self.controllers], 'samples': self.samples,
            'spread': self.spread, 'seed': self.seed, 'method': self.method.value,
            'config_path': self.config_path, 'pid_gains': self.pid_gains.as_dict(),
            'design_bounds': self.design_bounds,
        }


def encode_float(value: float) -> float | str:
    """A float for JSON: finite as is, else ``'inf'``, ``'-inf'`` or ``'nan'``."""
    if math.isfinite(value):
        return value
    if math.isnan(value):
        return 'nan'
    return 'inf' if value > 0 else '-inf'


def decode_float(value: Any) -> float:
    """Inverse of :func:`encode_float` (None reads as NaN)."""
    if value is None:
        return math.nan
    return float(value)


def _encode(value: Any) -> Any:
    if isinstance(value, float):
        return encode_float(value)
    if isinstance(value, list | tuple):
        return [_encode(item) for item in value]
    return value


def _decode_metric(value: Any) -> Any:
    if isinstance(value, str) and value in {'inf', '-inf', 'nan'}:
        return float(value)
    if isinstance(value, list):
        return [_decode_metric(item) for item in value]
    return value


def result_to_json(result: SampleResult) -> dict[str, Any]:
    """One sample line's content."""
    return {
        'type': 'sample', 'index': result.index, 'controller': result.controller,
        'factors': dict(result.factors),
        'failure': result.failure, 'passed': result.passed,
        'targets': [{'metric': t.metric, 'op': t.op, 'limit': t.limit,
                     'value': encode_float(t.value), 'passed': t.passed}
                    for t in result.targets],
        'metrics': {key: _encode(value) for key, value in result.metrics.items()},
        'elapsed_s': result.elapsed_s,
    }


def result_from_json(line: dict[str, Any]) -> SampleResult:
    """Parse one sample line (KeyError/TypeError/ValueError on a malformed one)."""
    return SampleResult(
        index=int(line['index']),
        controller=str(ControllerKind(line['controller'])),
        factors=tuple((str(name), float(factor)) for name, factor in line['factors'].items()),
        failure=str(line['failure']),
        targets=tuple(TargetOutcome(str(t['metric']), str(t['op']), float(t['limit']),
                                    decode_float(t['value']), bool(t['passed']))
                      for t in line['targets']),
        metrics={str(key): _decode_metric(value) for key, value in line['metrics'].items()},
        elapsed_s=float(line.get('elapsed_s', 0.0)),
    )


@dataclass(frozen=True)
class ResultsContent:
    """What a results file holds: its header, the finished samples, and its good length."""

    header: dict[str, Any]
    results: tuple[SampleResult, ...]
    good_bytes: int


def read_results(path: Path) -> ResultsContent:
    """Read a results file; a partial last line (interrupted write) is ignored.

    Raises:
        ResultsFileError: unreadable, no header, or a malformed complete line (named).
    """
    try:
        data = path.read_bytes()
    except OSError as err:
        msg = f'{path}: cannot read results file: {err.strerror or err}'
        raise ResultsFileError(msg) from err
    end = data.rfind(b'\n') + 1
    lines = data[:end].splitlines()
    if not lines:
        msg = f'{path}: empty results file (no header line)'
        raise ResultsFileError(msg)
    parsed: list[dict[str, Any]] = []
    for number, raw in enumerate(lines, 1):
        try:
            item = json.loads(raw)
            if not isinstance(item, dict):
                raise TypeError('not an object')
        except (ValueError, TypeError) as err:
            msg = f'{path}: line {number} is not a JSON object: {err}'
            raise ResultsFileError(msg) from err
        parsed.append(item)
    header = parsed[0]
    if header.get('type') != 'header' or header.get('format') != FORMAT_VERSION:
        msg = f'{path}: line 1 is not a sweep header of format {FORMAT_VERSION}'
        raise ResultsFileError(msg)
    seen: dict[tuple[int, str], SampleResult] = {}
    for number, item in enumerate(parsed[1:], 2):
        try:
            result = result_from_json(item)
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            msg = f'{path}: line {number} is not a sample record: {err!r}'
            raise ResultsFileError(msg) from err
        seen.setdefault(result.key, result)
    return ResultsContent(header, tuple(seen.values()), end)


def check_header(path: Path, header: dict[str, Any], spec: SweepSpec) -> None:
    """Raise ResultsFileError naming the first field in which the file's sweep differs."""
    expected = spec.header()
    for key, value in expected.items():
        if header.get(key) != value:
            msg = (f'{path}: the results file belongs to another sweep: {key} is '
                   f'{header.get(key)!r} there, {value!r} here (use another --results file, '
                   'or the same options)')
            raise ResultsFileError(msg)


class ResultsWriter:
    """Appends sample lines to a results file, each flushed and fsynced (a context manager)."""

    def __init__(self, path: Path, spec: SweepSpec, *, resume_at_bytes: int | None = None
                 ) -> None:
        """Create ``path`` with the header, or reopen it to append after ``resume_at_bytes``.

        Raises:
            ResultsFileError: the file exists (when not resuming) or cannot be written.
        """
        self.path = path
        stream: IO[str]
        try:
            if resume_at_bytes is None:
                path.parent.mkdir(parents=True, exist_ok=True)
                stream = path.open('x', encoding='utf-8')
                stream.write(json.dumps(spec.header()) + '\n')
            else:
                with path.open('r+b') as raw:
                    raw.truncate(resume_at_bytes)
                stream = path.open('a', encoding='utf-8')
        except FileExistsError as err:
            msg = (f'{path}: results file exists; pass --resume to continue it, or choose '
                   'another --results file')
            raise ResultsFileError(msg) from err
        except OSError as err:
            msg = f'{path}: cannot write results file: {err.strerror or err}'
            raise ResultsFileError(msg) from err
        self._stream = stream
        self._sync()

    def write(self, result: SampleResult) -> None:
        """Append one sample line, flushed to disk."""
        self._stream.write(json.dumps(result_to_json(result)) + '\n')
        self._sync()

    def _sync(self) -> None:
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()
