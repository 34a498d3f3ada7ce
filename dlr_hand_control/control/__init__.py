"""The ROS-free controller core: sliding mode, impedance, parallel observer (paper Fig. 5).

Typical use (one instance for 1 to 12 joints)::

    from dlr_hand_control.control import ParallelController, load_controller_config
    controller = ParallelController(load_controller_config(joint_names=names))
    state = controller.initial_state(measurement)
    command_a, state, status = controller.step(state, measurement, reference, dt_s=1e-3)
"""

from __future__ import annotations

from dlr_hand_control.control.config import (
    config_from_parameters,
    default_config_path,
    load_controller_config,
    read_parameters_file,
)
from dlr_hand_control.control.controller import (
    ControllerInput,
    ControllerState,
    ControllerStatus,
    FaultFlag,
    MeasurementLike,
    ParallelController,
)
from dlr_hand_control.control.design import (
    Interval,
    MotorModel,
    PlantBounds,
    ReferenceBounds,
    SmcDesign,
    check_conditions,
    design_smc,
)
from dlr_hand_control.control.observer import ControlMode
from dlr_hand_control.control.reference import (
    JointReference,
    QuinticTrajectory,
    evaluate,
    quintic_coefficients,
    rest_to_rest_duration_s,
    retarget,
)
from dlr_hand_control.control.settings import (
    ControllerConfig,
    DynamicReferenceSettings,
    ImpedanceSettings,
    JointSettings,
    ObserverSettings,
    SmcSettings,
    default_plant_bounds,
)

__all__ = [
    'ControlMode',
    'ControllerConfig',
    'ControllerInput',
    'ControllerState',
    'ControllerStatus',
    'DynamicReferenceSettings',
    'FaultFlag',
    'ImpedanceSettings',
    'Interval',
    'JointReference',
    'JointSettings',
    'MeasurementLike',
    'MotorModel',
    'ObserverSettings',
    'ParallelController',
    'PlantBounds',
    'QuinticTrajectory',
    'ReferenceBounds',
    'SmcDesign',
    'SmcSettings',
    'check_conditions',
    'config_from_parameters',
    'default_config_path',
    'default_plant_bounds',
    'design_smc',
    'evaluate',
    'load_controller_config',
    'quintic_coefficients',
    'read_parameters_file',
    'rest_to_rest_duration_s',
    'retarget',
]
