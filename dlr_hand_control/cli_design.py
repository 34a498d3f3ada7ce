"""``dlr-hand design-smc``: the sliding mode gains and the margins of (17) and (18).

Reads the bounds and surface weights from config/joint_controller.yaml (or ``--config``),
designs every joint (joints with the same settings share one design) and prints α1, β1, α2, β2,
the dither d of (13), the nominal equivalent control and the margins. With ``--json`` the last
line is one JSON object. Exit codes: 0 design valid, 1 a condition of the paper is violated,
2 the config file is wrong.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dlr_hand_control.control.config import default_config_path, load_controller_config
from dlr_hand_control.errors import ConfigError, DesignError

if TYPE_CHECKING:
    import argparse

    from dlr_hand_control.control.design import SmcDesign
    from dlr_hand_control.control.settings import ControllerConfig, JointSettings


def register(subparsers: Any) -> None:
    """Add the ``design-smc`` subcommand to the umbrella CLI."""
    parser = subparsers.add_parser(
        'design-smc',
        help='design the sliding mode gains from plant bounds and print the margins',
        description=('Design α1, β1, α2, β2 and d of the sliding mode position controller '
                     '(paper eqs 13-15) from the bounds in the controller params file and check '
                     'the stability condition (17) and the hitting condition (18).'),
    )
    parser.add_argument('--config', type=Path, default=None, metavar='FILE',
                        help='params file (default: config/joint_controller.yaml)')
    parser.add_argument('--json', action='store_true',
                        help='also print the design as one JSON object on the last line')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Design, print, return the exit code."""
    path = args.config if args.config is not None else default_config_path()
    try:
        config = load_controller_config(path)
    except DesignError as err:
        return _fail(args, 1, 'design', str(err))
    except ConfigError as err:
        return _fail(args, 2, 'config', str(err))
    groups = _group_joints(config)
    print(f'Sliding mode design (paper eqs 13-18) from {path}')
    for joints, (settings, design) in groups.items():
        print()
        print(_format_design(joints, settings, design, config.joint_count))
    if args.json:
        print(json.dumps({
            'ok': True,
            'config': str(path),
            'designs': [{'joints': list(joints), **_json_design(settings, design)}
                        for joints, (settings, design) in groups.items()],
        }))
    return 0


def _fail(args: argparse.Namespace, code: int, kind: str, message: str) -> int:
    print(f'dlr-hand design-smc: {kind} error: {message}', file=sys.stderr)
    if args.json:
        print(json.dumps({'ok': False, 'error': kind, 'message': message}))
    return code


def _group_joints(config: ControllerConfig
                  ) -> dict[tuple[str, ...], tuple[JointSettings, SmcDesign]]:
    by_settings: dict[JointSettings, list[str]] = {}
    for name, joint in zip(config.joint_names, config.joints, strict=True):
        by_settings.setdefault(joint, []).append(name)
    designs = dict(zip(config.joints, config.designs, strict=True))
    return {tuple(names): (joint, designs[joint]) for joint, names in by_settings.items()}


def _surface_poles(c1: float, c2: float) -> tuple[float, float]:
    """Real roots of p² + c2·p + c1 (real by (17)) [1/s]."""
    root = math.sqrt(max(c2 * c2 - 4.0 * c1, 0.0))
    return (-c2 + root) / 2.0, (-c2 - root) / 2.0


def _format_design(joints: tuple[str, ...], settings: JointSettings, d: SmcDesign,
                   total: int) -> str:
    g = d.gear_ratio
    ref = settings.reference_bounds
    slow, fast = _surface_poles(d.c1, d.c2)
    which = f'all {total}' if len(joints) == total else str(len(joints))
    lines = [
        f'joints ({which}): {", ".join(joints)}',
        f'  surface s = c1·e1 + c2·e2 + e3: c1 = {d.c1:g} 1/s², c2 = {d.c2:g} 1/s '
        f'(poles on s = 0: {slow:.4g}, {fast:.4g} 1/s)',
        f'  ψ1: α1 = {d.alpha1_a_per_rad:.6g} (e1·s > 0), β1 = {d.beta1_a_per_rad:.6g} '
        f'(e1·s < 0) A per motor rad = {d.alpha1_a_per_rad * g:.4g} / '
        f'{d.beta1_a_per_rad * g:.4g} A per joint rad',
        f'  ψ2: α2 = {d.alpha2_a_s_per_rad:.6g} (e2·s > 0), β2 = {d.beta2_a_s_per_rad:.6g} '
        f'(e2·s < 0) A per motor rad/s',
        f'  d (13): {d.d_a:.4g} A worst case at |dθ_d/dt| <= {ref.velocity_rad_s:g} rad/s, '
        f'|d²θ_d/dt²| <= {ref.acceleration_rad_s2:g} rad/s², '
        f'|d³θ_d/dt³| <= {ref.jerk_rad_s3:g} rad/s³',
        f'          scheduled: {d.d0_a:.4g} A + {d.d_velocity_a_s_per_rad:.4g}·|r2| + '
        f'{d.d_acceleration_a_s2_per_rad:.4g}·|r3| + {d.d_jerk_a_s3_per_rad:.4g}·|dr3/dt| '
        f'({settings.smc.switching_gain} in use)',
        _equivalent_line(d),
        f'  (17) c2 >= 2·sqrt(c1): {d.c2:g} >= {2.0 * math.sqrt(d.c1):g} 1/s, '
        f'margin {d.stability_margin_per_s:.4g} 1/s: ok',
        f'  (18) c2 < min(B_m/J_m + R_m/L_m) = {d.min_a2_per_s:.5g} 1/s: '
        f'margin {d.hitting_margin_per_s:.5g} 1/s '
        f'({d.c2 / d.min_a2_per_s:.1%} of the limit): ok',
    ]
    return '\n'.join(lines)


def _equivalent_line(d: SmcDesign) -> str:
    if not d.equivalent_control:
        return '  u_eq: off (d covers all of (13))'
    return (f'  u_eq (nominal): {d.ueq_velocity_a_s_per_rad:.5g}·r2 + '
            f'{d.ueq_acceleration_a_s2_per_rad:.5g}·r3 + {d.ueq_jerk_a_s3_per_rad:.5g}·dr3/dt '
            f'+ {d.ueq_disturbance_a:.4g} A (motor-shaft units)')


def _json_design(settings: JointSettings, d: SmcDesign) -> dict[str, Any]:
    result: dict[str, Any] = {key: (float(value) if not isinstance(value, bool) else value)
                              for key, value in d.as_dict().items()}
    result['switching_gain'] = settings.smc.switching_gain
    result['boundary_layer_rad_s2'] = settings.smc.boundary_layer_rad_s2
    result['surface_poles_per_s'] = list(_surface_poles(d.c1, d.c2))
    result['condition_17_ok'] = d.stability_margin_per_s >= 0.0
    result['condition_18_ok'] = d.hitting_margin_per_s > 0.0
    return result
