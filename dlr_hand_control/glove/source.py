"""Glove sources: anything that yields glove frames (a live topic, a CSV file, a built-in motion).

The seam is a :class:`typing.Protocol`, so the calibration tool, the glove publisher and tests
accept any of them: ``dlr_hand_sim.glove.motions.MotionSource`` (built-in human-like motions),
``dlr_hand_sim.glove.csvfile.CsvSource`` (a recorded glove file) and
:class:`BufferedSource` (frames pushed in by a ROS subscription).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray


@dataclass(frozen=True, eq=False)
class GloveSample:
    """One glove frame: sensor values in profile order at source time ``t_ns``."""

    t_ns: int  #: time since the source started [ns] (or an absolute stamp for live frames)
    values: NDArray[np.float64]  #: sensor values, profile order [rad; N·m for torque sensors]
    phase: str = ''  #: name of the motion phase, if the source knows it


@runtime_checkable
class GloveSource(Protocol):
    """A source of glove frames, polled by its consumer."""

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Sensor names, the order of :attr:`GloveSample.values`."""
        ...

    def poll(self, t_ns: int) -> list[GloveSample]:
        """Frames that became due since the previous poll, up to time ``t_ns`` [ns]."""
        ...

    def finished(self, t_ns: int) -> bool:
        """Whether the source has nothing more to give after ``t_ns``."""
        ...


class BufferedSource:
    """A :class:`GloveSource` fed by a subscription callback (live ``/glove/joint_states``)."""

    def __init__(self, sensor_names: tuple[str, ...], *, capacity: int = 100_000) -> None:
        self._names = sensor_names
        self._frames: deque[GloveSample] = deque(maxlen=capacity)

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Sensor names of the profile the frames were reordered to."""
        return self._names

    def push(self, sample: GloveSample) -> None:
        """Add one received frame (values already in profile order)."""
        self._frames.append(sample)

    def poll(self, t_ns: int) -> list[GloveSample]:
        """All frames received so far that were not returned yet (``t_ns`` is unused)."""
        out = list(self._frames)
        self._frames.clear()
        return out

    def finished(self, t_ns: int) -> bool:
        """A live glove never finishes."""
        return False
