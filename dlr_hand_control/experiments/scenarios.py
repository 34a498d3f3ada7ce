"""The Fig. 7 experiments as data: reference waypoints, environment and controller options.

Every experiment moves joint ``index_pip`` (the paper's third joint) while the other joints hold
their start position. References are sequences of quintic segments (the controller's own
reference generator); a ramp "at 50°/s" is a quintic acceleration blend, a constant-speed
segment and a quintic deceleration blend.

Environments (chosen, see docs/control.md): obstacles are stiff objects of
K_e = 150 N·m/rad with 0.02 N·m·s/rad of damping (the plant's defaults). With J_d = 0 the
contact torque then follows τ_d with the time constant B_d/(K_d + K_e) = 6/150.6 = 40 ms, a
10-90 % rise of 88 ms (target ≤ 150 ms needs K_e ≳ 90 N·m/rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

JOINT = 'index_pip'
DEG = math.pi / 180.0
OBSTACLE_STIFFNESS_NM_PER_RAD = 150.0
OBSTACLE_DAMPING_NM_S_PER_RAD = 0.02


@dataclass(frozen=True)
class Segment:
    """Start a quintic segment at ``time_s`` that reaches the target after ``duration_s``.

    Attributes:
        time_s: Start of the segment [s].
        position_rad: Target angle [rad].
        velocity_rad_s: Target speed [rad/s].
        duration_s: Time to reach the target [s]; 0.001 or less is a step.
    """

    time_s: float
    position_rad: float
    velocity_rad_s: float
    duration_s: float


@dataclass(frozen=True)
class Scenario:
    """One offline experiment.

    Attributes:
        name: ``fig7a`` ... ``fig7d``.
        description: One line for reports.
        duration_s: Simulated time [s].
        start_angle_rad: Start angle of the joint [rad] (all other joints start at 0).
        segments: The reference of the joint, in time order.
        lower_obstacle_rad: Obstacle below the joint (-inf = none) [rad].
        upper_obstacle_rad: Obstacle above the joint (inf = none) [rad].
        controller_overrides: Flat controller parameters applied on top of the config.
        marks: Named instants of the scenario [s] (for the metrics).
    """

    name: str
    description: str
    duration_s: float
    start_angle_rad: float
    segments: tuple[Segment, ...]
    lower_obstacle_rad: float = -math.inf
    upper_obstacle_rad: float = math.inf
    controller_overrides: dict[str, object] = field(default_factory=dict)
    marks: dict[str, float] = field(default_factory=dict)


def ramp(start_s: float, from_rad: float, to_rad: float, speed_rad_s: float,
         blend_s: float) -> tuple[Segment, ...]:
    """Move at ``speed_rad_s`` with quintic blends of ``blend_s`` at both ends."""
    direction = math.copysign(1.0, to_rad - from_rad)
    speed = direction * speed_rad_s
    blend_distance = 0.5 * speed_rad_s * blend_s
    cruise_s = (abs(to_rad - from_rad) - 2.0 * blend_distance) / speed_rad_s
    if cruise_s < 0.0:
        msg = f'ramp of {abs(to_rad - from_rad):g} rad too short for {blend_s:g} s blends'
        raise ValueError(msg)
    return (
        Segment(start_s, from_rad + direction * blend_distance, speed, blend_s),
        Segment(start_s + blend_s, to_rad - direction * blend_distance, speed, cruise_s),
        Segment(start_s + blend_s + cruise_s, to_rad, 0.0, blend_s),
    )


def ramp_duration_s(from_rad: float, to_rad: float, speed_rad_s: float, blend_s: float) -> float:
    """Total time of :func:`ramp`."""
    return abs(to_rad - from_rad) / speed_rad_s + blend_s


def fig7a() -> Scenario:
    """Slow position cycles in free space: 0 → 30° → 0 → 30°, 1.5 s per stroke."""
    stroke_s, top = 1.5, 30.0 * DEG
    start = 0.2
    segments = tuple(Segment(start + i * stroke_s, top if i % 2 == 0 else 0.0, 0.0, stroke_s)
                     for i in range(3))
    return Scenario(
        name='fig7a',
        description='tendon hysteresis: slow 0-30° cycles in free space',
        duration_s=start + 3 * stroke_s + 0.3,
        start_angle_rad=0.0,
        segments=segments,
        marks={'down_start': start + stroke_s, 'up_start': start + 2 * stroke_s,
               'up_end': start + 3 * stroke_s},
    )


def fig7b(*, backlash_compensation: bool = True) -> Scenario:
    """Position step 0 → 20°: a 0.8 s quintic (peak 47°/s), then 0.7 s of holding."""
    start, move = 0.1, 0.8
    overrides: dict[str, object] = {}
    if not backlash_compensation:
        overrides['dynamic_reference.enabled'] = False
    return Scenario(
        name='fig7b',
        description='sliding mode position control 0 → 20° in free space'
                    + ('' if backlash_compensation else ' (no backlash compensation)'),
        duration_s=start + move + 0.7,
        start_angle_rad=0.0,
        segments=(Segment(start, 20.0 * DEG, 0.0, move),),
        controller_overrides=overrides,
        marks={'reference_end': start + move, 'target_rad': 20.0 * DEG},
    )


#: Desired torques of Fig. 7(c) [N·m]: -10 → -20 → -30 → -40 → -30 → -20 → -10 N·mm.
FIG7C_LEVELS_NM: tuple[float, ...] = (-0.010, -0.020, -0.030, -0.040, -0.030, -0.020, -0.010)


def fig7c(*, stiffness_nm_per_rad: float = 0.57) -> Scenario:
    """Torque steps in contact with an obstacle 10° below a joint that starts at 12°.

    The desired torque is set the paper's way, through the programmable spring of (21):
    θ_d = θ_obstacle + τ/K_d, so that K_d·(θ_d - θ) = τ at the obstacle surface. The joint
    first presses to -10 N·mm (approach and 0.6 s of settling), then the levels follow 1 s
    each, as steps of θ_d.
    """
    obstacle, first = 10.0 * DEG, 1.0
    approach = Segment(0.1, obstacle + FIG7C_LEVELS_NM[0] / stiffness_nm_per_rad, 0.0, 0.4)
    steps = tuple(Segment(first + i, obstacle + level / stiffness_nm_per_rad, 0.0, 0.001)
                  for i, level in enumerate(FIG7C_LEVELS_NM) if i > 0)
    return Scenario(
        name='fig7c',
        description='impedance torque steps -10 → -40 → -10 N·mm, 1 s each, K_e = 150 N·m/rad',
        duration_s=first + len(FIG7C_LEVELS_NM),
        start_angle_rad=12.0 * DEG,
        segments=(approach, *steps),
        lower_obstacle_rad=obstacle,
        marks={'first_level': first, 'obstacle_rad': obstacle},
    )


def fig7d(*, observer: bool = True) -> Scenario:
    """Transition: obstacle at 15°, reference to 21° at 50°/s, hold, back to 0° at 50°/s."""
    speed, blend = 50.0 * DEG, 0.1
    up_start, down_start = 0.2, 1.5
    target, obstacle = 21.0 * DEG, 15.0 * DEG
    overrides: dict[str, object] = {}
    if not observer:
        overrides['observer.enabled'] = False
    down_end = down_start + ramp_duration_s(target, 0.0, speed, blend)
    return Scenario(
        name='fig7d',
        description='free → contact → free: obstacle at 15°, reference 0 → 21° → 0 at 50°/s'
                    + ('' if observer else ' (position control only)'),
        duration_s=down_end + 0.8,
        start_angle_rad=0.0,
        segments=ramp(up_start, 0.0, target, speed, blend)
        + ramp(down_start, target, 0.0, speed, blend),
        upper_obstacle_rad=obstacle,
        controller_overrides=overrides,
        marks={'up_start': up_start, 'hold_end': down_start, 'down_end': down_end,
               'target_rad': target, 'obstacle_rad': obstacle},
    )


EXPERIMENT_NAMES: tuple[str, ...] = ('fig7a', 'fig7b', 'fig7c', 'fig7d')
