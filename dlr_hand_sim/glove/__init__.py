"""Simulated dataglove (ROS-free): built-in motions with minimum-jerk timing, glove CSV files.

The ``glove_publisher`` node (:mod:`dlr_hand_sim.glove_publisher`) publishes what these produce
on ``/glove/joint_states``.
"""

from __future__ import annotations

from dlr_hand_sim.glove.csvfile import (
    CsvSource,
    GloveCsvWriter,
    GloveRecording,
    read_glove_csv,
    write_glove_csv,
)
from dlr_hand_sim.glove.minjerk import min_jerk, quintic_coefficients, quintic_eval
from dlr_hand_sim.glove.motions import (
    Keyframe,
    KeyframeTrajectory,
    MotionKind,
    MotionSource,
    build_keyframes,
)

__all__ = [
    'CsvSource',
    'GloveCsvWriter',
    'GloveRecording',
    'Keyframe',
    'KeyframeTrajectory',
    'MotionKind',
    'MotionSource',
    'build_keyframes',
    'min_jerk',
    'quintic_coefficients',
    'quintic_eval',
    'read_glove_csv',
    'write_glove_csv',
]
