"""``dlr-hand plant-report``: the simulated hand's characteristic numbers, measured."""

from __future__ import annotations

import json
import math
import sys
from typing import TYPE_CHECKING

from dlr_hand_sim.errors import ConfigError
from dlr_hand_sim.plant import HandPlant, default_plant_params, load_plant_params
from dlr_hand_sim.plant.characterize import (
    electrical_time_constant_s,
    hysteresis_width_rad,
    static_contact,
    steps_per_second,
)

if TYPE_CHECKING:
    import argparse


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``plant-report`` subcommand."""
    parser = subparsers.add_parser(
        'plant-report',
        help='measure the simulated joint: time constants, hysteresis, contact, speed',
        description=('Drive the simulated hand with open-loop test signals and report the '
                     'electrical time constant, the motor/joint hysteresis loop (Fig. 7a), a '
                     'static contact and the stepping speed of the whole hand.'),
    )
    parser.add_argument('--config', metavar='FILE',
                        help='params file with a "hand_sim: ros__parameters: plant:" section '
                             '(default: built-in defaults, identical to config/hand_sim.yaml)')
    parser.add_argument('--joint', default='index_pip', help='joint to characterise')
    parser.add_argument('--json', action='store_true', help='print one JSON object last')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Measure and print; return the exit code."""
    try:
        params = load_plant_params(args.config) if args.config else default_plant_params()
        plant = HandPlant(params)
        joint = params.index_of(args.joint)
    except ConfigError as err:
        print(f'dlr-hand plant-report: {err}', file=sys.stderr)
        return 2
    report: dict[str, float] = {}
    steps = (
        ('electrical time constant', 'electrical_time_constant_ms',
         lambda: 1e3 * electrical_time_constant_s(plant, joint)),
        ('hysteresis loop (Fig. 7a)', 'hysteresis_width_deg',
         lambda: math.degrees(hysteresis_width_rad(plant, joint))),
        ('static contact', 'contact', lambda: _contact(plant, joint, report)),
        ('stepping speed', 'steps_per_second', lambda: steps_per_second(plant)),
    )
    for index, (label, key, measure) in enumerate(steps, start=1):
        print(f'[{index}/{len(steps)}] {label} ...', file=sys.stderr, flush=True)
        value = measure()
        if key != 'contact':
            report[key] = value
    configured_ms = 1e3 * params.motor.inductance_h[joint] / params.motor.resistance_ohm[joint]
    backlash_deg = math.degrees(params.transmission.backlash_rad[joint])
    print(f'joint {args.joint}:')
    print(f'  electrical time constant  {report["electrical_time_constant_ms"]:.4f} ms '
          f'(L/R = {configured_ms:.4f} ms)')
    print(f'  hysteresis loop width     {report["hysteresis_width_deg"]:.3f} deg '
          f'(configured backlash {backlash_deg:.3f} deg)')
    print(f'  static contact            sensor {report["contact_sensor_torque_nmm"]:.2f} N·mm, '
          f'K_e x penetration {report["contact_environment_torque_nmm"]:.2f} N·mm, '
          f'motor - joint {report["contact_motor_minus_joint_deg"]:.3f} deg')
    print(f'  whole hand ({params.joint_count} joints, {params.substeps} substeps/ms): '
          f'{report["steps_per_second"]:.0f} steps/s = '
          f'{report["steps_per_second"] / 1000.0:.2f} x real time at 1 kHz')
    if args.json:
        print(json.dumps(report, sort_keys=True))
    return 0


def _contact(plant: HandPlant, joint: int, report: dict[str, float]) -> float:
    result = static_contact(plant, joint)
    report['contact_sensor_torque_nmm'] = 1e3 * result.sensor_torque_nm
    report['contact_environment_torque_nmm'] = 1e3 * result.environment_torque_nm
    report['contact_motor_minus_joint_deg'] = math.degrees(result.motor_minus_joint_rad)
    return result.sensor_torque_nm
