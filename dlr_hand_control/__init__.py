"""Parallel torque/position control stack of the DLR four-finger hand (ROS-free core + nodes)."""
