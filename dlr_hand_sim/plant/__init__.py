"""ROS-free model of the DLR hand's tendon-driven joints (paper eqs 1-7, Table 1).

Typical use::

    from dlr_hand_sim.plant import HandPlant, default_plant_params
    plant = HandPlant(default_plant_params())
    state = plant.initial_state()
    state, measurement = plant.step(state, current_command_a, dt_s=1e-3)
"""

from __future__ import annotations

from dlr_hand_sim.plant.config import load_plant_params, plant_params_from_tree
from dlr_hand_sim.plant.joints import DIP_NAMES, FINGERS, JOINT_NAMES, finger_joints
from dlr_hand_sim.plant.model import HandPlant, Measurement, PlantState
from dlr_hand_sim.plant.params import (
    PARAM_SPECS,
    EnvironmentParams,
    PlantParams,
    build_plant_params,
    default_plant_params,
)

__all__ = [
    'DIP_NAMES',
    'FINGERS',
    'JOINT_NAMES',
    'PARAM_SPECS',
    'EnvironmentParams',
    'HandPlant',
    'Measurement',
    'PlantParams',
    'PlantState',
    'build_plant_params',
    'default_plant_params',
    'finger_joints',
    'load_plant_params',
    'plant_params_from_tree',
]
