"""Shared helpers of the glove tests (no tests here): a tiny profile and the shipped files."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from dlr_hand_control.glove.calibration import Calibration
from dlr_hand_control.glove.mapping import HandMapping, JointLimits, row_from_values
from dlr_hand_control.glove.profile import load_profile

if TYPE_CHECKING:
    from dlr_hand_control.glove.bridge import BridgeConfig, GloveBridgeCore
    from dlr_hand_control.glove.profile import GloveProfile

ROOT = Path(__file__).resolve().parents[1]
PROFILE_DIR = ROOT / 'config' / 'glove_profiles'
CYBERGLOVE = PROFILE_DIR / 'cyberglove_22.yaml'
BRIDGE_YAML = ROOT / 'config' / 'glove_bridge.yaml'

# Line numbers matter: tests check that errors name them.
TINY_PROFILE = """\
glove_profile:
  name: tiny
  sensors:
    - {name: a, kind: flexion, finger: index, range: [-1.0, 2.0], default: 0.0}
    - {name: b, kind: abduction, finger: index, range: [-0.5, 0.5], default: 0.0}
  poses:
    flat: {values: {}}
    fist: {values: {a: 1.5}}
    spread: {values: {b: 0.4}}
    thumb_opposition: {values: {a: 0.2}}
    pinch: {values: {a: 0.8}}
    point: {values: {a: 0.0}}
"""


def write_tiny(tmp_path: Path, text: str = TINY_PROFILE, name: str = 'tiny.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def bridge_mapping_rows(profile_name: str = 'cyberglove_22') -> dict:
    params = yaml.safe_load(BRIDGE_YAML.read_text())['glove_bridge']['ros__parameters']
    rows = params['mapping'][profile_name]
    return {joint: row_from_values(joint, row.get('sensors', []), row.get('weights', []),
                                   row.get('offset_rad', 0.0)) for joint, row in rows.items()}


def cyberglove() -> GloveProfile:
    return load_profile(CYBERGLOVE)


def cyberglove_mapping(profile: GloveProfile | None = None) -> HandMapping:
    return HandMapping.from_rows(bridge_mapping_rows(), profile or cyberglove())


def default_limits() -> JointLimits:
    return JointLimits.from_degrees({'abd': (-30.0, 30.0), 'mcp': (-10.0, 90.0),
                                     'pip': (-5.0, 110.0)}, margin_deg=1.0)


def make_core(config: BridgeConfig, profile: GloveProfile | None = None,
              calibration: Calibration | None = None) -> GloveBridgeCore:
    from dlr_hand_control.glove.bridge import GloveBridgeCore

    profile = profile or cyberglove()
    mapping = (HandMapping.from_rows(profile.mapping_rows, profile) if profile.mapping_rows
               else cyberglove_mapping(profile))
    return GloveBridgeCore(profile, calibration or Calibration.identity(profile), mapping,
                           default_limits(), config)
