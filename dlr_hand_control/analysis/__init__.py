"""ROS-free analysis of hand recordings: fast loading, per-joint metrics, Fig. 7 plots.

* :func:`load_hand_data` -- read the hand topics of a bag (also a truncated one) into tracks.
* :func:`analyze` -- per-joint metrics (:class:`AnalysisReport`).
* :func:`write_plots` -- the Fig. 7 panels and an all-joint overview as PNG.
"""

from __future__ import annotations

from .data import (
    ANALYSED_TOPICS,
    ControllerTrack,
    HandData,
    JointTrack,
    ReferenceTrack,
    load_hand_data,
)
from .metrics import (
    ErrorStats,
    ImpedanceFit,
    ModeSwitch,
    StepMetrics,
    error_stats,
    fit_impedance,
    mode_switches,
    saturation_time_s,
    sign_changes,
    step_metrics,
)
from .plots import write_plots
from .report import AnalysisOptions, AnalysisReport, JointReport, analyze, analyze_joint

__all__ = [
    'ANALYSED_TOPICS',
    'AnalysisOptions',
    'AnalysisReport',
    'ControllerTrack',
    'ErrorStats',
    'HandData',
    'ImpedanceFit',
    'JointReport',
    'JointTrack',
    'ModeSwitch',
    'ReferenceTrack',
    'StepMetrics',
    'analyze',
    'analyze_joint',
    'error_stats',
    'fit_impedance',
    'load_hand_data',
    'mode_switches',
    'saturation_time_s',
    'sign_changes',
    'step_metrics',
    'write_plots',
]
