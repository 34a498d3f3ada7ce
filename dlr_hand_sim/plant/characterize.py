"""Open-loop characterisation of the plant: the numbers the paper's Fig. 7(a) and Table 1 give.

These drive the plant with simple test signals (not the project's controllers) and measure the
electrical time constant, the hysteresis loop between motor and joint angle, a static contact,
and the stepping speed. ``dlr-hand plant-report`` prints them; the physics tests assert them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dlr_hand_sim.plant.model import HandPlant


@dataclass(frozen=True)
class ContactResult:
    """Static contact against an upper obstacle of one joint."""

    sensor_torque_nm: float
    environment_torque_nm: float
    penetration_rad: float
    motor_minus_joint_rad: float


def electrical_time_constant_s(plant: HandPlant, joint: int, *, step_a: float = 0.2) -> float:
    """Time for the current to reach 1 - 1/e of a current-command step [s]."""
    count = plant.params.joint_count
    state = plant.initial_state()
    dt_s = 2e-6
    currents = [0.0]
    command = np.zeros(count)
    command[joint] = step_a
    for _ in range(400):
        state, measurement = plant.step(state, command, dt_s)
        currents.append(float(measurement.motor_current_a[joint]))
    times = np.arange(len(currents)) * dt_s
    return float(np.interp(step_a * (1.0 - math.exp(-1.0)), currents, times))


def hysteresis_width_rad(
    plant: HandPlant,
    joint: int,
    *,
    centre_rad: float = math.radians(20.0),
    amplitude_rad: float = math.radians(10.0),
    period_s: float = 2.5,
) -> float:
    """Drive the motor slowly through ``centre ± amplitude``; return the loop width [rad].

    A PD loop on the motor angle makes the slow cycle; the width is the mean (motor - joint)
    gap while the motor rises minus that while it falls, where the joint is within 3° of the
    centre, over the second half of two periods.
    """
    count = plant.params.joint_count
    state = plant.initial_state(np.full(count, centre_rad))
    dt_s, gain_a_per_rad, damping_a_s_per_rad = 1e-3, 40.0, 0.5
    rising: list[float] = []
    falling: list[float] = []
    command = np.zeros(count)
    for k in range(int(2.0 * period_s / dt_s)):
        t = (k + 1) * dt_s
        phase = 2.0 * math.pi * t / period_s
        target = centre_rad + amplitude_rad * math.sin(phase)
        rate = amplitude_rad * 2.0 * math.pi / period_s * math.cos(phase)
        command[joint] = (gain_a_per_rad * (target - state.motor_angle_rad[joint])
                          + damping_a_s_per_rad * (rate - state.motor_velocity_rad_s[joint]))
        state, m = plant.step(state, command, dt_s)
        near_centre = abs(m.joint_angle_rad[joint] - centre_rad) < math.radians(3.0)
        if t > 0.5 * period_s and near_centre:
            gap = float(m.motor_angle_rad[joint] - m.joint_angle_rad[joint])
            (rising if m.motor_velocity_rad_s[joint] > 0 else falling).append(gap)
    if len(rising) < 10 or len(falling) < 10:
        msg = 'the hysteresis cycle did not pass the centre often enough to measure a width'
        raise RuntimeError(msg)
    return float(np.mean(rising) - np.mean(falling))


def static_contact(
    plant: HandPlant,
    joint: int,
    *,
    obstacle_rad: float = math.radians(10.0),
    target_nm: float = 0.06,
) -> ContactResult:
    """Press one joint against an upper obstacle with ~``target_nm`` and let it settle.

    A torque loop on the sensor presses for 1.5 s (the reflected motor damping makes a plain
    small current take many seconds), then the current is frozen for 1.5 s of settling.
    """
    contact_plant = plant.with_environment(upper_obstacle_rad=obstacle_rad)
    count = plant.params.joint_count
    state = contact_plant.initial_state(np.full(count, obstacle_rad - math.radians(2.0)))
    command = np.zeros(count)
    m = contact_plant.measure(state)
    for k in range(3000):
        if k < 1500:
            error_nm = target_nm - m.joint_torque_nm[joint]
            command[joint] = float(np.clip(0.02 + 40.0 * error_nm, -1.0, 1.0))
        state, m = contact_plant.step(state, command, 1e-3)
    return ContactResult(
        sensor_torque_nm=float(m.joint_torque_nm[joint]),
        environment_torque_nm=float(m.environment_torque_nm[joint]),
        penetration_rad=float(state.joint_angle_rad[joint] - obstacle_rad),
        motor_minus_joint_rad=float(state.motor_angle_rad[joint] - state.joint_angle_rad[joint]),
    )


def steps_per_second(plant: HandPlant, *, dt_s: float = 1e-3, duration_s: float = 1.0) -> float:
    """Wall-clock plant steps per second for the whole hand with a varying current command."""
    count = plant.params.joint_count
    state = plant.initial_state()
    steps = int(duration_s / dt_s)
    commands = 0.2 * np.sin(np.linspace(0.0, 20.0, steps))[:, None] * np.ones(count)
    start_s = time.perf_counter()
    for command in commands:
        state, _ = plant.step(state, command, dt_s)
    return steps / (time.perf_counter() - start_s)
