"""Simulated DLR hand: ROS-free plant core and the simulation nodes."""
