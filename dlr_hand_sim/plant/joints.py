"""Names and layout of the hand's joints (REP-144 style, lower case with underscores).

The hand has four identical fingers; each has three actuated joints (abduction, MCP flexion,
PIP flexion) and a distal DIP joint that is coupled to the PIP joint through the tendons.
"""

from __future__ import annotations

FINGERS: tuple[str, ...] = ('thumb', 'index', 'middle', 'ring')
ACTUATED_SUFFIXES: tuple[str, ...] = ('abd', 'mcp', 'pip')

#: The 12 actuated joints, finger-major: thumb_abd, thumb_mcp, thumb_pip, index_abd, ...
JOINT_NAMES: tuple[str, ...] = tuple(
    f'{finger}_{suffix}' for finger in FINGERS for suffix in ACTUATED_SUFFIXES
)
#: The coupled, non-actuated distal joints, one per finger, in finger order.
DIP_NAMES: tuple[str, ...] = tuple(f'{finger}_dip' for finger in FINGERS)
#: The PIP joint each DIP joint is coupled to, in the same order as :data:`DIP_NAMES`.
DIP_DRIVERS: tuple[str, ...] = tuple(f'{finger}_pip' for finger in FINGERS)


def joint_kind(joint_name: str) -> str:
    """Return ``'abd'``, ``'mcp'`` or ``'pip'`` for an actuated joint name."""
    finger, _, suffix = joint_name.partition('_')
    if finger and suffix in ACTUATED_SUFFIXES:
        return suffix
    msg = f'{joint_name!r} is not an actuated joint name (expected <finger>_abd|mcp|pip)'
    raise ValueError(msg)


def finger_joints(finger: str) -> tuple[str, ...]:
    """The three actuated joints of one finger, e.g. ``finger_joints('index')``."""
    if finger not in FINGERS:
        msg = f'unknown finger {finger!r}; expected one of {", ".join(FINGERS)}'
        raise ValueError(msg)
    return tuple(f'{finger}_{suffix}' for suffix in ACTUATED_SUFFIXES)


def hand_joint_names(hands: int = 1) -> tuple[str, ...]:
    """Joint names for ``hands`` hands (benchmarks scale to 24 and 48 joints).

    The first hand keeps the plain names; further hands are prefixed ``hand2_``, ``hand3_`` ...
    """
    names = list(JOINT_NAMES)
    for index in range(2, hands + 1):
        names.extend(f'hand{index}_{name}' for name in JOINT_NAMES)
    return tuple(names)
