"""When the controller node starts a ``/hand/reference`` target, and how fast it may be (ROS-free).

``trajectory_msgs/JointTrajectory`` carries its start time in ``header.stamp`` (zero: start
now) and, per point, ``time_from_start``: when to reach the point. The node keeps targets
that start later in a :class:`ReferenceSchedule` and starts each one in the first control
cycle at or after its start stamp (within half a period, as the offline experiment runner
does), so a sender can stamp references in simulation time and they start at exactly that
cycle, whatever the transport delay. A target that arrives after its start stamp still aims
at ``stamp + time_from_start`` (see :func:`remaining_duration_s`).

:func:`feasible_duration_s` stretches a segment that would exceed the reference bounds the
sliding mode design assumed, evaluating the actual quintic (start and end speeds and
accelerations included), not a rest-to-rest approximation.

Times are integer nanoseconds on the clock of the hand state stamps (simulation time in
lockstep, hand_sim's clock in realtime).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.control.reference import (
    MIN_DURATION_S,
    JointReference,
    quintic_coefficients,
    rest_to_rest_duration_s,
)
from dlr_hand_control.joint_io import Rejected, Rejection

if TYPE_CHECKING:
    from dlr_hand_control.joint_io import ReferenceUpdate

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]

NS_PER_S = 1_000_000_000
#: Stretch factors tried by :func:`feasible_duration_s` (1 to about 12 times).
STRETCH_FACTORS: FloatArray = np.power(1.25, np.arange(12, dtype=np.float64))
#: Samples per segment when looking for the peaks of speed, acceleration and jerk.
PEAK_SAMPLES = 41


@dataclass(frozen=True, order=True)
class ScheduledTarget:
    """A target waiting for its start.

    Attributes:
        start_ns: ``header.stamp`` [ns]; 0 means "at the next cycle".
        sequence: Arrival order (ties of equal stamps keep it).
        update: The validated targets of our joints.
    """

    start_ns: int
    sequence: int
    update: ReferenceUpdate = field(compare=False)


@dataclass
class ReferenceSchedule:
    """Targets by start stamp; :meth:`due` hands out those whose time has come, in order.

    Attributes:
        capacity: At most this many waiting targets (a sender cannot grow the queue forever).
        max_lead_ns: Targets stamped further ahead of the latest state are rejected [ns].
    """

    capacity: int = 256
    max_lead_ns: int = 3600 * NS_PER_S
    _queue: list[ScheduledTarget] = field(default_factory=list)
    _sequence: int = 0

    def __len__(self) -> int:
        return len(self._queue)

    def add(self, start_ns: int, update: ReferenceUpdate, latest_state_ns: int | None
            ) -> Rejected | None:
        """Queue a target; the reason if it cannot be queued.

        Args:
            start_ns: ``header.stamp`` of the message [ns] (0: at the next cycle).
            update: Its validated targets.
            latest_state_ns: Stamp of the latest hand state, None before the first one
                (then any stamp is accepted: the time base is not known yet).
        """
        if start_ns < 0:
            return Rejected(Rejection.TIME, f'negative header.stamp {start_ns} ns')
        if (start_ns and latest_state_ns is not None
                and start_ns - latest_state_ns > self.max_lead_ns):
            ahead_s = (start_ns - latest_state_ns) / NS_PER_S
            return Rejected(Rejection.TIME, f'reference stamped {ahead_s:.1f} s ahead of the '
                                            f'latest hand state (limit '
                                            f'{self.max_lead_ns / NS_PER_S:g} s)')
        if len(self._queue) >= self.capacity:
            return Rejected(Rejection.TIME, f'{self.capacity} references already waiting')
        self._sequence += 1
        bisect.insort(self._queue, ScheduledTarget(start_ns, self._sequence, update))
        return None

    def due(self, now_ns: int, half_period_ns: int) -> list[ScheduledTarget]:
        """Remove and return the targets that start at or before ``now_ns + half_period_ns``."""
        limit = now_ns + half_period_ns
        count = 0
        for target in self._queue:
            if target.start_ns > limit:
                break
            count += 1
        if not count:
            return []
        ready, self._queue = self._queue[:count], self._queue[count:]
        return ready

    def clear(self) -> int:
        """Forget every waiting target; how many there were."""
        count = len(self._queue)
        self._queue.clear()
        return count


def remaining_duration_s(target: ScheduledTarget, now_ns: int, half_period_ns: int
                         ) -> tuple[float, bool]:
    """The segment duration to use when ``target`` starts at ``now_ns``, and whether it is late.

    On time (within half a period of its stamp, or unstamped) it is ``time_from_start``;
    late, the segment still ends at ``stamp + time_from_start`` (at least
    :data:`~dlr_hand_control.control.reference.MIN_DURATION_S`).
    """
    duration_s = target.update.duration_s
    if target.start_ns == 0 or now_ns - target.start_ns <= half_period_ns:
        return duration_s, False
    late_s = (now_ns - target.start_ns) / NS_PER_S
    return max(duration_s - late_s, MIN_DURATION_S), True


def feasible_duration_s(
    present: JointReference,
    update: ReferenceUpdate,
    duration_s: float | FloatArray,
    *,
    max_velocity_rad_s: float,
    max_acceleration_rad_s2: float,
    max_jerk_rad_s3: float,
) -> FloatArray:
    """Per joint, the shortest duration ≥ ``duration_s`` (scalar or (n,)) within the bounds.

    The quintic from the present reference (position, speed, acceleration) to the target is
    sampled at :data:`PEAK_SAMPLES` points for each stretch factor in
    :data:`STRETCH_FACTORS`; the first factor whose peaks stay inside the bounds is taken.
    Where none does (e.g. a target speed beyond the bound), the rest-to-rest duration of the
    distance or the longest candidate is used, whichever is longer. Joints not addressed by
    ``update.mask`` get ``duration_s`` (they are not retargeted).

    Returns:
        (n,) durations [s].
    """
    count = update.mask.size
    base: FloatArray = np.maximum(np.broadcast_to(np.asarray(duration_s, dtype=np.float64),
                                                  (count,)), MIN_DURATION_S)
    durations: FloatArray = STRETCH_FACTORS[:, None] * base[None, :]
    shape = durations.shape
    def grid(values: FloatArray) -> FloatArray:
        out: FloatArray = np.broadcast_to(values, shape)
        return out

    c = quintic_coefficients(  # (6, factors, n)
        (grid(present.position_rad), grid(present.velocity_rad_s),
         grid(present.acceleration_rad_s2)),
        (grid(update.position_rad), grid(update.velocity_rad_s),
         grid(update.acceleration_rad_s2)), durations)
    tau = np.linspace(0.0, 1.0, PEAK_SAMPLES)[:, None, None] * durations  # (samples, f, n)
    velocity = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    acceleration = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
    jerk = 6 * c[3] + tau * (24 * c[4] + tau * 60 * c[5])
    slack = 1.0 + 1e-9
    ok: BoolArray = ((np.abs(velocity).max(axis=0) <= max_velocity_rad_s * slack)
                     & (np.abs(acceleration).max(axis=0) <= max_acceleration_rad_s2 * slack)
                     & (np.abs(jerk).max(axis=0) <= max_jerk_rad_s3 * slack))
    first = np.argmax(ok, axis=0)
    chosen = durations[first, np.arange(count)]
    fallback = np.maximum(durations[-1], rest_to_rest_duration_s(
        update.position_rad - present.position_rad, max_velocity_rad_s=max_velocity_rad_s,
        max_acceleration_rad_s2=max_acceleration_rad_s2, max_jerk_rad_s3=max_jerk_rad_s3))
    result: FloatArray = np.where(ok.any(axis=0), chosen, fallback)
    return np.where(update.mask, result, base)
