""":class:`CompiledPlant`: ``HandPlant.step`` per period through the compiled kernels.

hand_sim steps the plant once per 1 ms period. The reference
:class:`~dlr_hand_sim.plant.model.HandPlant` spends 100-200 µs of that on numpy's per-call
overhead; :func:`dlr_hand_sim.plant.fast.step_joints` and :func:`~dlr_hand_sim.plant.fast.
measure_joints` do the same arithmetic per joint in compiled code. This wrapper gives them the
reference plant's interface (``step``, ``measure``, ``initial_state``, ``with_environment``,
``params``), so the node swaps one for the other:

* the results equal the reference's (bit for bit without gravity; with gravity within the
  ulps a different ``cos`` implementation may give), ``test/test_plant_compiled.py``;
* a command that is not finite or has the wrong shape goes to the reference plant, which
  zeroes and flags it (or raises) as it always did;
* a plant the kernels cannot mirror (sensor noise: numpy's generator) is refused by
  :func:`make_plant` with the reason, and ``auto`` then runs the reference plant.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_sim.plant import fast
from dlr_hand_sim.plant.model import HandPlant, Measurement, PlantState

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from dlr_hand_sim.plant.params import FloatArray


#: Values of the nodes' ``engine`` parameter (hand_sim's plant, joint_controller's law).
ENGINES = ('auto', 'compiled', 'reference')


def check_engine(engine: str) -> None:
    """Raise ValueError unless ``engine`` is one of :data:`ENGINES`."""
    if engine not in ENGINES:
        msg = f"engine must be 'auto', 'compiled' or 'reference' (got {engine!r})"
        raise ValueError(msg)


class CompiledPlant:
    """A :class:`HandPlant` whose periods run in the compiled kernels; same results.

    Raises:
        ValueError: the kernels cannot mirror ``plant`` (the message says why).
    """

    def __init__(self, plant: HandPlant) -> None:
        reason = fast.supported(plant)
        if reason is not None:
            raise ValueError(reason)
        self.reference = plant
        self.params = plant.params
        count = plant.params.joint_count
        self._packed_dt_s = 1e-3
        self._packed, self._flags = fast.pack(plant, self._packed_dt_s)
        self._dip_index = np.asarray(plant.params.dip_driver_index, dtype=np.intp)
        self._dip_ratio = np.asarray(plant.params.link.dip_coupling_ratio,
                                     dtype=np.float64)[self._dip_index]
        self._no_fault = np.zeros(count, dtype=bool)
        self._no_fault.setflags(write=False)
        #: Periods stepped by the kernels and by the reference plant (faulted commands).
        self.compiled_steps = 0
        self.reference_steps = 0

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The actuated joints, in array order."""
        return self.params.joint_names

    def with_environment(self, **values: ArrayLike) -> CompiledPlant:
        """As :meth:`HandPlant.with_environment`, compiled again."""
        return CompiledPlant(self.reference.with_environment(**values))

    def initial_state(self, joint_angle_rad: ArrayLike | None = None) -> PlantState:
        """As :meth:`HandPlant.initial_state`."""
        return self.reference.initial_state(joint_angle_rad)

    def measure(self, state: PlantState, applied_command_a: FloatArray | None = None,
                command_fault: Any = None) -> Measurement:
        """As :meth:`HandPlant.measure` (not per period: the reference's code is used)."""
        return self.reference.measure(state, applied_command_a, command_fault)

    def warm_up(self) -> float:
        """Run the kernels once on scratch arrays (load or compile them now); seconds taken."""
        started = time.perf_counter()
        count = self.params.joint_count
        scratch = np.zeros((fast.STATE_FIELDS, count))
        fast.step_joints(self._packed, self._flags, scratch, np.zeros(count),
                         self._packed_dt_s, np.zeros(count))
        fast.measure_joints(self._packed, self._flags, scratch,
                            np.zeros((fast.MEAS_FIELDS, count)))
        return time.perf_counter() - started

    def step(self, state: PlantState, current_command_a: ArrayLike, dt_s: float
             ) -> tuple[PlantState, Measurement]:
        """As :meth:`HandPlant.step`: one period of ``dt_s`` [s] with the command held."""
        command = np.asarray(current_command_a, dtype=np.float64)
        count = self.params.joint_count
        if (command.shape != (count,) or not (dt_s > 0.0 and math.isfinite(dt_s))
                or not np.isfinite(command).all()):
            self.reference_steps += 1
            return self.reference.step(state, command, dt_s)  # its checks and fault flags
        if dt_s != self._packed_dt_s:
            self._packed, self._flags = fast.pack(self.reference, dt_s)
            self._packed_dt_s = dt_s
        x = np.array((state.current_a, state.motor_angle_rad, state.motor_velocity_rad_s,
                      state.joint_angle_rad, state.joint_velocity_rad_s))
        applied = np.empty(count)
        fast.step_joints(self._packed, self._flags, x, command, dt_s, applied)
        meas = np.empty((fast.MEAS_FIELDS, count))
        fast.measure_joints(self._packed, self._flags, x, meas)
        self.compiled_steps += 1
        new_state = PlantState(
            time_ns=state.time_ns + round(dt_s * 1e9),
            step_count=state.step_count + 1,
            current_a=x[fast.S_CURRENT],
            motor_angle_rad=x[fast.S_MOTOR_ANGLE],
            motor_velocity_rad_s=x[fast.S_MOTOR_VELOCITY],
            joint_angle_rad=x[fast.S_JOINT_ANGLE],
            joint_velocity_rad_s=x[fast.S_JOINT_VELOCITY],
        )
        measurement = Measurement(
            stamp_ns=new_state.time_ns,
            motor_angle_rad=meas[fast.M_MOTOR_ANGLE],
            motor_velocity_rad_s=meas[fast.M_MOTOR_VELOCITY],
            joint_angle_rad=meas[fast.M_JOINT_ANGLE],
            joint_velocity_rad_s=meas[fast.M_JOINT_VELOCITY],
            joint_torque_nm=meas[fast.M_JOINT_TORQUE],
            motor_current_a=meas[fast.M_MOTOR_CURRENT],
            applied_command_a=applied,
            command_fault=self._no_fault,
            dip_angle_rad=self._dip_ratio * x[fast.S_JOINT_ANGLE][self._dip_index],
            environment_torque_nm=meas[fast.M_ENVIRONMENT_TORQUE],
        )
        return new_state, measurement


def make_plant(plant: HandPlant, engine: str = 'auto') -> tuple[HandPlant | CompiledPlant, str]:
    """The plant a node steps, and why when ``auto`` chose the reference.

    ``engine``: ``compiled``, ``reference``, or ``auto`` (compiled when numba is installed
    and the kernels support the plant).

    Raises:
        ValueError: an unknown engine, or ``compiled`` where it cannot run.
    """
    check_engine(engine)
    if engine == 'reference':
        return plant, 'engine reference'
    reason = 'numba is not installed' if not fast.COMPILED else fast.supported(plant)
    if reason is None:
        return CompiledPlant(plant), ''
    if engine == 'compiled':
        msg = f"engine 'compiled' cannot run this plant: {reason}"
        raise ValueError(msg)
    return plant, reason
