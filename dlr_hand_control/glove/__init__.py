"""The dataglove teleoperation core (ROS-free): profiles, calibration, mapping, filters, safety.

The ``glove_bridge`` node (:mod:`dlr_hand_control.glove_bridge`) wraps
:class:`~dlr_hand_control.glove.bridge.GloveBridgeCore`; ``dlr-hand calibrate-glove``
(:mod:`dlr_hand_control.cli_glove`) uses
:func:`~dlr_hand_control.glove.calibration.fit_calibration`.
"""

from __future__ import annotations

from dlr_hand_control.glove.bridge import (
    BridgeConfig,
    BridgeState,
    EffortSource,
    FrameValidator,
    GloveBridgeCore,
    Reference,
    Rejection,
    RejectReason,
)
from dlr_hand_control.glove.calibration import (
    Calibration,
    FitKind,
    SensorCalibration,
    SensorFit,
    fit_calibration,
    load_calibration,
    write_calibration,
)
from dlr_hand_control.glove.errors import GloveError, GloveFileError
from dlr_hand_control.glove.filters import (
    Deadband,
    DifferenceEstimator,
    FilterOrder,
    LowPassFilter,
    RateLimiter,
)
from dlr_hand_control.glove.mapping import HandMapping, JointLimits, MappingRow
from dlr_hand_control.glove.profile import (
    GloveProfile,
    GloveSensor,
    SensorKind,
    load_profile,
    resolve_config_path,
)
from dlr_hand_control.glove.source import BufferedSource, GloveSample, GloveSource

__all__ = [
    'BridgeConfig',
    'BridgeState',
    'BufferedSource',
    'Calibration',
    'Deadband',
    'DifferenceEstimator',
    'EffortSource',
    'FilterOrder',
    'FitKind',
    'FrameValidator',
    'GloveBridgeCore',
    'GloveError',
    'GloveFileError',
    'GloveProfile',
    'GloveSample',
    'GloveSensor',
    'GloveSource',
    'HandMapping',
    'JointLimits',
    'LowPassFilter',
    'MappingRow',
    'RateLimiter',
    'Reference',
    'RejectReason',
    'Rejection',
    'SensorCalibration',
    'SensorFit',
    'SensorKind',
    'fit_calibration',
    'load_calibration',
    'load_profile',
    'resolve_config_path',
    'write_calibration',
]
