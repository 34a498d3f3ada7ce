"""ROS-free logic of the ``hand_sim`` node: configuration, command merging, watchdog, lockstep.

The node (:mod:`dlr_hand_sim.hand_sim`) only moves data between ROS messages and these objects,
so everything that decides *what* the simulated hand does can be tested without ROS:

* :class:`SimConfig` -- the node's own (non-plant) parameters, validated, with integer
  nanosecond periods.
* :class:`CommandTable` -- motor current commands [A] merged *by joint name* from any number of
  controller nodes, each sending some joints; malformed messages are rejected whole and counted
  by :class:`RejectReason`; a per-joint watchdog zeroes a joint whose commands stop.
* :class:`LockstepGate` -- decides when a complete command set has answered the latest state, so
  that lockstep advances exactly one period per set.
* :class:`LoopStats` -- realtime timer overruns and late commands.
* :class:`CommandLatency` -- realtime histogram of state → command latency (``/diagnostics``).
* :class:`StatePacker` -- writes a plant :class:`~dlr_hand_sim.plant.Measurement` into the
  preallocated float64 buffers of the two JointState messages without allocating.

Times: ``*_ns`` are integer nanoseconds. Wall times are ``time.monotonic_ns()``; stamps are the
``header.stamp`` of messages (node clock in realtime, simulation time in lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant.compiled import ENGINES
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Mapping

    from dlr_hand_sim.plant import Measurement

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
IntArray = np.ndarray[Any, np.dtype[np.int64]]
IndexArray = np.ndarray[Any, np.dtype[np.intp]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]

NS_PER_S = 1_000_000_000


class SimMode(IntEnum):
    """How simulation time advances."""

    REALTIME = 0  #: a wall-clock timer steps the plant at ``publish_rate``; commands are held
    LOCKSTEP = 1  #: one period per complete command set; ``/clock`` is published

    @classmethod
    def parse(cls, text: object) -> SimMode:
        """``'realtime'`` or ``'lockstep'`` (case-insensitive) to a mode; raises ConfigError."""
        if isinstance(text, str) and text.strip().upper() in cls.__members__:
            return cls[text.strip().upper()]
        choices = ', '.join(mode.label for mode in cls)
        msg = f"parameter 'sim_mode' must be one of {choices}, got {text!r}"
        raise ConfigError(msg)

    @property
    def label(self) -> str:
        """The parameter value of this mode (lower case)."""
        return self.name.lower()


class RejectReason(IntEnum):
    """Why a ``/hand/motor_current_command`` message was rejected (never partly applied)."""

    EMPTY = 0            #: no joint names
    LENGTH_MISMATCH = 1  #: ``len(effort) != len(name)``
    DUPLICATE_NAME = 2   #: a joint named twice in one message
    UNKNOWN_JOINT = 3    #: a name that is not a simulated joint
    NON_FINITE = 4       #: NaN or ±Inf current
    STALE_STAMP = 5      #: older than this joint's last command, or (lockstep) than the state
    FUTURE_STAMP = 6     #: newer than the latest published state (answers no state)
    MALFORMED = 7        #: bytes that do not decode as a JointState

    @property
    def label(self) -> str:
        """Lower-case name used in logs and diagnostics keys."""
        return self.name.lower()


@dataclass(frozen=True)
class NodeParam:
    """One of the node's own parameters: name, default, unit, description, runtime-settable."""

    name: str
    default: Any
    unit: str
    description: str
    read_only: bool = True


#: hand_sim's default ``lockstep_republish_period`` [s wall].
REPUBLISH_PERIOD_S = 0.5


def node_params(joint_names: Sequence[str] = JOINT_NAMES) -> tuple[NodeParam, ...]:
    """The node's top-level parameters (``plant.*`` come from the plant's PARAM_SPECS)."""
    names = list(joint_names)
    return (
        NodeParam('joints', names, 'names',
                  'actuated joints to simulate, in array order (default: all 12)'),
        NodeParam('publish_rate', 1000.0, 'Hz',
                  'plant step and state publish rate; one period = 1/publish_rate; (0, 20000]'),
        NodeParam('sim_mode', 'realtime', 'realtime|lockstep',
                  'realtime: wall-clock timer, last command held; lockstep: one period per '
                  'complete command set, /clock published'),
        NodeParam('command_timeout', 0.02, 's',
                  'realtime watchdog: a commanded joint without a new command for this long '
                  'gets 0 A; (0, 10]', read_only=False),
        NodeParam('initial_positions', [0.0] * len(names), 'rad',
                  'joint angles of the initial state and of ~/reset, one per joint (clipped '
                  'to the joint limits)', read_only=False),
        NodeParam('lockstep_joints', names, 'names',
                  'lockstep starts once every one of these joints has answered the initial '
                  'state (default: all simulated joints)'),
        NodeParam('lockstep_timeout', 1.0, 's (wall)',
                  'lockstep watchdog: a commanded joint that has not answered for this long '
                  '(wall time) is dropped from the command set and gets 0 A; (0, 3600]',
                  read_only=False),
        NodeParam('lockstep_clock_subscribers', 0, 'readers',
                  'lockstep: the first step also waits until this many readers have matched '
                  '/clock (the nodes on simulation time: glove nodes, recorder), so that they '
                  'connect before the loop takes the CPU; 0: do not wait; [0, 100]'),
        NodeParam('lockstep_republish_period', REPUBLISH_PERIOD_S, 's (wall)',
                  'lockstep: re-publish the latest state (same stamp) when no step happened '
                  'for this long, so late joiners can answer; (0, 60]', read_only=False),
        NodeParam('diagnostics_rate', 2.0, 'Hz', '/diagnostics publish rate (wall time); '
                  '(0, 100]'),
        NodeParam('engine', 'reference', 'reference|compiled|auto',
                  'plant code: reference (numpy, the default), compiled (numba kernels, same '
                  'results, ~10x cheaper per period; opt-in, see docs/benchmarks.md), auto '
                  '(compiled where it can run)'),
    )


@dataclass(frozen=True)
class SimConfig:
    """The validated top-level parameters of ``hand_sim``."""

    joint_names: tuple[str, ...] = JOINT_NAMES
    publish_rate_hz: float = 1000.0
    sim_mode: SimMode = SimMode.REALTIME
    command_timeout_ns: int = 20_000_000
    initial_positions_rad: tuple[float, ...] = (0.0,) * len(JOINT_NAMES)
    lockstep_joints: tuple[str, ...] = JOINT_NAMES
    lockstep_timeout_ns: int = NS_PER_S
    republish_period_ns: int = round(REPUBLISH_PERIOD_S * NS_PER_S)
    lockstep_clock_subscribers: int = 0
    diagnostics_rate_hz: float = 2.0
    engine: str = 'reference'

    @property
    def period_ns(self) -> int:
        """One plant step [ns] (1 000 000 at 1 kHz)."""
        return round(NS_PER_S / self.publish_rate_hz)

    @property
    def period_s(self) -> float:
        """One plant step [s], exactly ``period_ns / 1e9``."""
        return self.period_ns / NS_PER_S


def _number(name: str, value: object, low: float, high: float, unit: str) -> float:
    """A finite number in ``(low, high]`` or raise ConfigError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        msg = f'parameter {name!r} must be a number in {unit}, got {value!r}'
        raise ConfigError(msg)
    number = float(value)
    if not (math.isfinite(number) and low < number <= high):
        msg = f'parameter {name!r} = {value!r} is out of range ({low:g}, {high:g}] {unit}'
        raise ConfigError(msg)
    return number


def _names(name: str, value: object, *, allow_empty: bool = False) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        msg = f'parameter {name!r} must be a list of joint names, got {value!r}'
        raise ConfigError(msg)
    names = tuple(value)
    if not all(isinstance(item, str) and item for item in names):
        msg = f'parameter {name!r} must hold non-empty strings, got {value!r}'
        raise ConfigError(msg)
    if len(set(names)) != len(names):
        msg = f'parameter {name!r} names a joint twice: {list(names)!r}'
        raise ConfigError(msg)
    if not names and not allow_empty:
        msg = f'parameter {name!r} must name at least one joint'
        raise ConfigError(msg)
    return names


def seconds_to_ns(seconds: float) -> int:
    """Seconds to integer nanoseconds (rounded)."""
    return round(seconds * NS_PER_S)


def validate_command_timeout(value: object) -> int:
    """``command_timeout`` [s] to ns; raises ConfigError."""
    return seconds_to_ns(_number('command_timeout', value, 0.0, 10.0, 's'))


def validate_lockstep_timeout(value: object) -> int:
    """``lockstep_timeout`` [s] to ns; raises ConfigError."""
    return seconds_to_ns(_number('lockstep_timeout', value, 0.0, 3600.0, 's'))


def validate_republish_period(value: object) -> int:
    """``lockstep_republish_period`` [s] to ns; raises ConfigError."""
    return seconds_to_ns(_number('lockstep_republish_period', value, 0.0, 60.0, 's'))


def validate_initial_positions(value: object, joint_count: int) -> tuple[float, ...]:
    """``initial_positions`` [rad]: one finite number per joint; raises ConfigError."""
    if isinstance(value, str) or not isinstance(value, Sequence):
        msg = f"parameter 'initial_positions' must be a list of angles [rad], got {value!r}"
        raise ConfigError(msg)
    if len(value) != joint_count:
        msg = (f"parameter 'initial_positions' must have one angle per joint "
               f'({joint_count}), got {len(value)}')
        raise ConfigError(msg)
    angles = []
    for index, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(
                float(item)):
            msg = f"parameter 'initial_positions'[{index}] must be a finite angle [rad], " \
                  f'got {item!r}'
            raise ConfigError(msg)
        angles.append(float(item))
    return tuple(angles)


def sim_config_from_parameters(values: Mapping[str, object]) -> SimConfig:
    """Validate the node's top-level parameter values (missing ones take their defaults).

    Raises:
        ConfigError: naming the parameter and the rule it breaks.
    """
    joints = _names('joints', values.get('joints', list(JOINT_NAMES)))
    lockstep = _names('lockstep_joints', values.get('lockstep_joints', list(joints)),
                      allow_empty=True)
    unknown = [name for name in lockstep if name not in joints]
    if unknown:
        msg = f"parameter 'lockstep_joints' names joints that are not simulated: {unknown}"
        raise ConfigError(msg)
    initial = values.get('initial_positions', [0.0] * len(joints))
    return SimConfig(
        joint_names=joints,
        publish_rate_hz=_number('publish_rate', values.get('publish_rate', 1000.0), 0.0,
                                20000.0, 'Hz'),
        sim_mode=SimMode.parse(values.get('sim_mode', 'realtime')),
        command_timeout_ns=validate_command_timeout(values.get('command_timeout', 0.02)),
        initial_positions_rad=validate_initial_positions(initial, len(joints)),
        lockstep_joints=lockstep,
        lockstep_timeout_ns=validate_lockstep_timeout(values.get('lockstep_timeout', 1.0)),
        republish_period_ns=validate_republish_period(
            values.get('lockstep_republish_period', REPUBLISH_PERIOD_S)),
        diagnostics_rate_hz=_number('diagnostics_rate', values.get('diagnostics_rate', 2.0),
                                    0.0, 100.0, 'Hz'),
        engine=_engine(values.get('engine', 'reference')),
        lockstep_clock_subscribers=_count('lockstep_clock_subscribers',
                                          values.get('lockstep_clock_subscribers', 0), 100),
    )


def _count(name: str, value: object, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
        msg = f'parameter {name!r} must be an integer in [0, {high}] (got {value!r})'
        raise ConfigError(msg)
    return value


def _engine(value: object) -> str:
    if value not in ENGINES:
        msg = f"parameter 'engine' must be one of {', '.join(ENGINES)} (got {value!r})"
        raise ConfigError(msg)
    return str(value)


class CommandTable:
    """Motor current commands [A] of every joint, merged by name from any number of senders.

    Each accepted message overwrites the commands of the joints it names and leaves the others
    alone, so one controller per finger (or any split) merges into one command vector. A message
    is rejected whole -- never partly applied -- when it is malformed (see :class:`RejectReason`).

    Watchdog: :meth:`expire` zeroes the command of every *active* joint (commanded and not yet
    timed out) whose last accepted command is older than ``timeout_ns`` of wall time; the next
    command for that joint makes it active again (listed in :attr:`recovered`).

    Attributes:
        current_a: The held command of every joint [A], what the plant gets.
        last_rx_ns: Wall time of each joint's last accepted command [ns] (-1: never).
        stamp_ns: ``header.stamp`` of each joint's last accepted command [ns].
        commanded: True for joints that have been commanded since start or :meth:`reset`.
        active: Commanded and not timed out.
        accepted: Number of accepted messages.
        rejected: Number of rejected messages, indexed by :class:`RejectReason`.
        recovered: Names of joints that came back from a timeout since the caller last cleared
            the list.
    """

    def __init__(self, joint_names: Sequence[str], *, timeout_ns: int) -> None:
        self.joint_names = tuple(joint_names)
        count = len(self.joint_names)
        self.timeout_ns = int(timeout_ns)
        self._index = {name: index for index, name in enumerate(self.joint_names)}
        self._lookup_cache: dict[tuple[str, ...], IndexArray | RejectReason] = {}
        self.current_a: FloatArray = np.zeros(count)
        self.last_rx_ns: IntArray = np.full(count, -1, dtype=np.int64)
        self.stamp_ns: IntArray = np.zeros(count, dtype=np.int64)
        self.commanded: BoolArray = np.zeros(count, dtype=bool)
        self.active: BoolArray = np.zeros(count, dtype=bool)
        self.accepted = 0
        self.rejected = [0] * len(RejectReason)
        self.recovered: list[str] = []
        self._earliest_rx_ns = _NEVER_NS

    @property
    def timed_out(self) -> BoolArray:
        """Joints that were commanded and whose commands stopped (0 A applied)."""
        mask: BoolArray = self.commanded & ~self.active
        return mask

    def lookup(self, names: Sequence[str]) -> IndexArray | RejectReason:
        """Array indices of ``names`` or the reason they cannot be used (cached per name list)."""
        key = tuple(names)
        cached = self._lookup_cache.get(key)
        if cached is not None:
            return cached
        result: IndexArray | RejectReason
        if not key:
            result = RejectReason.EMPTY
        elif len(set(key)) != len(key):
            result = RejectReason.DUPLICATE_NAME
        elif any(name not in self._index for name in key):
            result = RejectReason.UNKNOWN_JOINT
        else:
            result = np.array([self._index[name] for name in key], dtype=np.intp)
        if len(self._lookup_cache) < 4096:  # bounded: hostile senders cannot grow it forever
            self._lookup_cache[key] = result
        return result

    def submit(
        self,
        names: Sequence[str],
        effort_a: Any,
        stamp_ns: int,
        now_ns: int,
        *,
        expected_stamp_ns: int | None = None,
        latest_stamp_ns: int | None = None,
    ) -> IndexArray | RejectReason:
        """Apply one command message, or reject it whole.

        Args:
            names: Joint names of the message.
            effort_a: The message's ``effort`` [A], anything numpy reads as float64.
            stamp_ns: The message's ``header.stamp`` [ns]; 0 means unstamped.
            now_ns: Wall time of reception [ns] (monotonic).
            expected_stamp_ns: Lockstep: the stamp of the latest published state; a stamped
                command must carry exactly this stamp (older: stale, newer: future). Realtime
                (None): a stamped command older than a joint's last command is stale
                (out of order).
            latest_stamp_ns: Realtime: the stamp of the latest published state; a stamped
                command newer than it answers no state and is rejected as future. Without
                this check one command stamped, say, a year ahead made every later command of
                its joints stale, so the real controller was locked out (found by fuzzing).

        Returns:
            The indices of the joints set, or the reason of the rejection (also counted).
        """
        indices = self.lookup(names)
        if isinstance(indices, RejectReason):
            return self._reject(indices)
        values = np.asarray(effort_a, dtype=np.float64)
        if values.shape != indices.shape:
            return self._reject(RejectReason.LENGTH_MISMATCH)
        if not np.isfinite(values).all():
            return self._reject(RejectReason.NON_FINITE)
        if stamp_ns:
            if expected_stamp_ns is not None:
                if stamp_ns < expected_stamp_ns:
                    return self._reject(RejectReason.STALE_STAMP)
                if stamp_ns > expected_stamp_ns:
                    return self._reject(RejectReason.FUTURE_STAMP)
            elif latest_stamp_ns is not None and stamp_ns > latest_stamp_ns:
                return self._reject(RejectReason.FUTURE_STAMP)
            elif stamp_ns < self.stamp_ns[indices].max():
                return self._reject(RejectReason.STALE_STAMP)
        self.current_a[indices] = values
        self.last_rx_ns[indices] = now_ns
        self.stamp_ns[indices] = stamp_ns if stamp_ns else (
            expected_stamp_ns if expected_stamp_ns is not None else 0)
        if not self.active[indices].all():
            back = indices[self.commanded[indices] & ~self.active[indices]]
            self.recovered.extend(self.joint_names[index] for index in back)
            self.active[indices] = True
            self.commanded[indices] = True
            self._earliest_rx_ns = min(self._earliest_rx_ns, now_ns)
        self.accepted += 1
        return indices

    def reject(self, reason: RejectReason) -> RejectReason:
        """Count a message rejected before :meth:`submit` could look at it (e.g. malformed)."""
        return self._reject(reason)

    def _reject(self, reason: RejectReason) -> RejectReason:
        self.rejected[reason] += 1
        return reason

    def expire(self, now_ns: int) -> IndexArray:
        """Zero the command of active joints silent for more than ``timeout_ns``; their indices.

        Called every period, so the common case is pure Python: ``_earliest_rx_ns`` is a lower
        bound of the last reception of every active joint, refreshed only when it is too old.
        """
        if now_ns - self._earliest_rx_ns <= self.timeout_ns:
            return _NO_INDICES
        active = self.active
        silent = active & (now_ns - self.last_rx_ns > self.timeout_ns)
        indices: IndexArray = np.flatnonzero(silent) if silent.any() else _NO_INDICES
        if indices.size:
            self.current_a[indices] = 0.0
            active[indices] = False
        self._earliest_rx_ns = (int(self.last_rx_ns[active].min()) if active.any()
                                else _NEVER_NS)
        return indices

    def drop(self, indices: IndexArray) -> None:
        """Zero and deactivate these joints (the lockstep watchdog's verdict)."""
        self.current_a[indices] = 0.0
        self.active[indices] = False

    def reset(self) -> None:
        """Forget every command (0 A everywhere, nothing commanded); counters are kept."""
        self.current_a[:] = 0.0
        self.last_rx_ns[:] = -1
        self.stamp_ns[:] = 0
        self.commanded[:] = False
        self.active[:] = False
        self.recovered.clear()
        self._earliest_rx_ns = _NEVER_NS

    def rejected_by_reason(self) -> dict[str, int]:
        """Rejection counts keyed by reason label."""
        return {reason.label: self.rejected[reason] for reason in RejectReason}

    def names_of(self, mask_or_indices: Any) -> list[str]:
        """Joint names of a boolean mask or an index array."""
        array = np.asarray(mask_or_indices)
        indices = np.flatnonzero(array) if array.dtype == bool else array
        return [self.joint_names[int(index)] for index in indices]


_NEVER_NS = 2**62  # "no active joint": later than any wall time
_NO_INDICES: IndexArray = np.zeros(0, dtype=np.intp)
_NO_INDICES.setflags(write=False)


class LockstepGate:
    """Decides when a complete command set has answered the latest published state.

    * Start: the first step happens once every joint of ``expected`` (``lockstep_joints``)
      -- and any other joint that is commanding -- has answered the initial state.
    * Then: a step happens once every *active* joint (see :class:`CommandTable`) has answered
      the latest state; a joint joins the set with its first command and leaves it when the
      watchdog drops it.
    * A command answers the latest state when it is accepted while that state is the latest
      (the node checks stamps through :meth:`CommandTable.submit`).
    * Watchdog (wall time): :meth:`overdue` names the active joints that have not answered the
      latest state within a timeout after it was first published. Joints that did answer are
      waiting for the simulation, not dead, so silence alone is not held against them.
    """

    def __init__(self, joint_count: int, expected: BoolArray) -> None:
        self.expected: BoolArray = np.array(expected, dtype=bool)
        if self.expected.shape != (joint_count,):
            msg = f'expected mask must have shape ({joint_count},), got {self.expected.shape}'
            raise ValueError(msg)
        self.answered: BoolArray = np.zeros(joint_count, dtype=bool)
        self.started = False
        self.state_stamp_ns = 0
        self.state_wall_ns = -1  # wall time the latest state was first published (-1: not yet)

    def mark(self, indices: IndexArray) -> None:
        """Record that these joints answered the latest state."""
        self.answered[indices] = True

    def needed(self, active: BoolArray) -> BoolArray:
        """Joints whose answers the next step waits for."""
        mask: BoolArray = (active | self.expected) if not self.started else active
        return mask

    def ready(self, active: BoolArray) -> bool:
        """True when every needed joint has answered (and at least one joint is needed)."""
        need = self.needed(active)
        return bool(need.any() and self.answered[need].all())

    def missing(self, active: BoolArray) -> BoolArray:
        """Needed joints that have not answered yet."""
        mask: BoolArray = self.needed(active) & ~self.answered
        return mask

    def overdue(self, active: BoolArray, now_ns: int, timeout_ns: int) -> IndexArray:
        """Active joints that have not answered a state published more than ``timeout_ns`` ago."""
        if self.state_wall_ns < 0 or now_ns - self.state_wall_ns <= timeout_ns:
            return _NO_INDICES
        indices: IndexArray = np.flatnonzero(active & ~self.answered)
        return indices

    def published(self, now_ns: int) -> None:
        """The latest state went out at wall time ``now_ns`` (re-publishing keeps the first)."""
        if self.state_wall_ns < 0:
            self.state_wall_ns = now_ns

    def advance(self, stamp_ns: int, now_ns: int) -> None:
        """A step was taken and its state published with ``stamp_ns``: wait for new answers."""
        self.started = True
        self.answered[:] = False
        self.state_stamp_ns = int(stamp_ns)
        self.state_wall_ns = now_ns

    def restart(self, stamp_ns: int, now_ns: int) -> None:
        """Back to the start condition (after ``~/reset``): wait for the expected joints."""
        self.started = False
        self.answered[:] = False
        self.state_stamp_ns = int(stamp_ns)
        self.state_wall_ns = now_ns


class LoopStats:
    """Realtime loop bookkeeping: steps, timer overruns and late commands.

    A step is *late* when the wall interval since the previous step exceeds 1.5 periods (the
    timer overran); ``missed_periods`` counts the periods that were skipped. A *late command
    step* is a step at which some active, stamped joint still held a command that did not
    answer the latest published state (the controller missed its period).
    """

    def __init__(self, period_ns: int) -> None:
        self.period_ns = int(period_ns)
        self._late_threshold_ns = self.period_ns * 3 // 2
        self.steps = 0
        self.late_steps = 0
        self.missed_periods = 0
        self.late_command_steps = 0
        self.max_interval_ns = 0
        self.step_cost_sum_ns = 0
        self.step_cost_max_ns = 0
        self._window_cost_sum_ns = 0
        self._window_steps = 0
        self._last_tick_ns = -1

    def tick(self, now_ns: int) -> None:
        """Record the start of a step at wall time ``now_ns``."""
        last = self._last_tick_ns
        self._last_tick_ns = now_ns
        self.steps += 1
        self._window_steps += 1
        if last < 0:
            return
        interval = now_ns - last
        self.max_interval_ns = max(self.max_interval_ns, interval)
        if interval > self._late_threshold_ns:
            self.late_steps += 1
            self.missed_periods += max(round(interval / self.period_ns) - 1, 0)

    def cost(self, cost_ns: int) -> None:
        """Record the wall time one step's work took [ns]."""
        self.step_cost_sum_ns += cost_ns
        self._window_cost_sum_ns += cost_ns
        self.step_cost_max_ns = max(self.step_cost_max_ns, cost_ns)

    def window_mean_cost_ns(self) -> float:
        """Mean step cost since the previous call [ns]; starts a new window."""
        mean = self._window_cost_sum_ns / self._window_steps if self._window_steps else 0.0
        self._window_cost_sum_ns = 0
        self._window_steps = 0
        return mean

    def check_answers(self, table: CommandTable, state_stamp_ns: int) -> None:
        """Count a late command step if an active joint did not answer the latest state.

        Only meaningful when controllers stamp their commands with the state they answer; a
        step with any unstamped active joint is not judged.
        """
        # Plain Python on 12 numbers is cheaper than numpy's reductions with a mask.
        oldest = min((stamp for stamp, active in zip(table.stamp_ns.tolist(),
                                                     table.active.tolist(), strict=True)
                      if active), default=_NEVER_NS)
        if 0 < oldest < state_stamp_ns:
            self.late_command_steps += 1

    @property
    def late_fraction(self) -> float:
        """Late steps over all steps."""
        return self.late_steps / self.steps if self.steps else 0.0


class StatePacker:
    """Writes a plant measurement into the float64 buffers of the two JointState messages.

    ``joint_*`` buffers have ``n + dip`` entries (the actuated joints, then the coupled DIP
    joints: position only, velocity and effort 0); ``motor_*`` buffers have ``n``. The buffers
    are anything exposing a writable float64 buffer (``array.array('d')``, as rclpy messages
    hold their sequences), viewed once by numpy and overwritten in place each step.
    """

    def __init__(self, joint_count: int, dip_count: int, *, joint_position: Any,
                 joint_velocity: Any, joint_effort: Any, motor_position: Any,
                 motor_velocity: Any, motor_effort: Any) -> None:
        self.joint_count = joint_count
        self._joint_position = _view(joint_position, joint_count + dip_count, 'joint_position')
        self._joint_velocity = _view(joint_velocity, joint_count + dip_count, 'joint_velocity')
        self._joint_effort = _view(joint_effort, joint_count + dip_count, 'joint_effort')
        self._motor_position = _view(motor_position, joint_count, 'motor_position')
        self._motor_velocity = _view(motor_velocity, joint_count, 'motor_velocity')
        self._motor_effort = _view(motor_effort, joint_count, 'motor_effort')
        self._joint_velocity[joint_count:] = 0.0
        self._joint_effort[joint_count:] = 0.0

    def pack(self, measurement: Measurement) -> None:
        """Copy positions [rad], velocities [rad/s], torque [N·m] and current [A] in place."""
        count = self.joint_count
        self._joint_position[:count] = measurement.joint_angle_rad
        self._joint_position[count:] = measurement.dip_angle_rad
        self._joint_velocity[:count] = measurement.joint_velocity_rad_s
        self._joint_effort[:count] = measurement.joint_torque_nm
        self._motor_position[:] = measurement.motor_angle_rad
        self._motor_velocity[:] = measurement.motor_velocity_rad_s
        self._motor_effort[:] = measurement.motor_current_a


def _view(buffer: Any, length: int, what: str) -> FloatArray:
    view: FloatArray = np.frombuffer(buffer, dtype=np.float64)
    if view.shape != (length,) or not view.flags.writeable:
        msg = f'{what}: need a writable float64 buffer of {length} entries, got {view.shape}'
        raise ValueError(msg)
    return view


def state_names(joint_names: Sequence[str], dip_names: Sequence[str]) -> list[str]:
    """The ``name`` field of ``/hand/joint_states``: actuated joints, then the DIP joints."""
    return [*joint_names, *dip_names]


def contact_mask(measurement: Measurement) -> BoolArray:
    """Joints pressing on an obstacle (ground-truth environment torque non-zero)."""
    mask: BoolArray = measurement.environment_torque_nm != 0.0
    return mask


@dataclass(frozen=True)
class CdrLayout:
    """Where the stamp and the three float64 arrays sit in a serialized JointState [bytes]."""

    stamp_offset: int
    position_offset: int
    velocity_offset: int
    effort_offset: int
    length: int


def locate_joint_state_layout(
    blob: bytes, *, sec: int, nanosec: int, position: Sequence[float],
    velocity: Sequence[float], effort: Sequence[float],
) -> CdrLayout:
    """Find the stamp and the arrays in a little-endian CDR JointState serialized with sentinels.

    The node serializes one JointState with unmistakable values once, finds them here, and from
    then on writes stamps and measurements straight into a copy of those bytes and publishes
    them raw -- about a third of the cost of converting a Python message each period.

    Raises:
        ValueError: if the blob is not little-endian CDR or a sentinel is missing or ambiguous.
    """
    if blob[:2] != b'\x00\x01':
        msg = f'expected a little-endian CDR encapsulation header, got {blob[:4]!r}'
        raise ValueError(msg)

    def unique(pattern: bytes, what: str) -> int:
        offset = blob.find(pattern)
        if offset < 0 or blob.find(pattern, offset + 1) >= 0:
            msg = f'cannot locate the {what} in the serialized JointState'
            raise ValueError(msg)
        return offset

    lengths = {len(position), len(velocity), len(effort)}
    if len(lengths) != 1:
        msg = 'position, velocity and effort sentinels must have the same length'
        raise ValueError(msg)
    return CdrLayout(
        stamp_offset=unique(np.array([sec], '<i4').tobytes() + np.array([nanosec], '<u4')
                            .tobytes(), 'stamp'),
        position_offset=unique(np.asarray(position, '<f8').tobytes(), 'position'),
        velocity_offset=unique(np.asarray(velocity, '<f8').tobytes(), 'velocity'),
        effort_offset=unique(np.asarray(effort, '<f8').tobytes(), 'effort'),
        length=lengths.pop(),
    )


class CommandLatency:
    """Histogram of state → command latency: receipt of a command minus its stamp [ns].

    Realtime only: a command carries the stamp of the state it answers, and that stamp is the
    node clock just before the state was published, so ``receipt - stamp`` is the whole round
    trip through a controller as the plant sees it. Recording costs one subtraction and one list
    increment per command (measuring here, not in an observer process, adds no subscriber and no
    process to the loop it measures). Bins are ``bin_ns`` wide; the last one collects everything
    from ``bin_ns * (bins - 1)`` on. Cumulative since start: a reader takes two snapshots
    (:meth:`encode`, :func:`decode_latency_histogram`) and subtracts them for a window.
    """

    def __init__(self, bin_ns: int = 10_000, bins: int = 2_000) -> None:
        if bin_ns <= 0 or bins < 2:
            msg = f'latency histogram needs bin_ns > 0 and bins >= 2, got {bin_ns}, {bins}'
            raise ValueError(msg)
        self.bin_ns = int(bin_ns)
        self.counts = [0] * int(bins)
        self.samples = 0
        self._last = int(bins) - 1

    def record(self, latency_ns: int) -> None:
        """Count one command; a negative latency (clock step) counts in the first bin."""
        index = latency_ns // self.bin_ns
        self.counts[min(max(index, 0), self._last)] += 1
        self.samples += 1

    def encode(self) -> str:
        """``'<bin_ns>;<index>:<count> ...'`` of the non-empty bins (a diagnostics value)."""
        cells = ' '.join(f'{index}:{count}' for index, count in enumerate(self.counts) if count)
        return f'{self.bin_ns};{cells}'


def decode_latency_histogram(text: str) -> tuple[int, dict[int, int]]:
    """Inverse of :meth:`CommandLatency.encode`: ``(bin_ns, {bin index: count})``."""
    head, _, cells = text.partition(';')
    try:
        bin_ns = int(head)
        counts = {int(index): int(count) for index, count in
                  (cell.split(':') for cell in cells.split())}
    except ValueError as err:
        msg = f'not a latency histogram: {text[:60]!r}'
        raise ValueError(msg) from err
    return bin_ns, counts


def latency_percentile_ns(bin_ns: int, counts: Mapping[int, int], fraction: float) -> float:
    """The ``fraction`` quantile [ns] of a histogram: upper edge of the bin that reaches it.

    The upper edge, so a reported p99 is never below the true one by more than ``bin_ns``
    (never optimistic). NaN for an empty histogram.
    """
    total = sum(counts.values())
    if total <= 0:
        return math.nan
    needed = fraction * total
    running = 0
    for index in sorted(counts):
        running += counts[index]
        if running >= needed:
            return float((index + 1) * bin_ns)
    return float((max(counts) + 1) * bin_ns)
