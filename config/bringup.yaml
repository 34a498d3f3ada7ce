# What `dlr-hand bringup` starts (and launch/hand.launch.py, for `ros2 launch`): hand_sim and one
# joint_controller per finger, each a separate process. Relative params files are next to this
# file. A params file whose only section is for another node name (joint_controller:) is
# applied to the renamed node (thumb_controller, ...).
ros_domain_id: null        # [0..232] null = keep the environment's ROS_DOMAIN_ID (or 0)
discovery_range: LOCALHOST  # ROS_AUTOMATIC_DISCOVERY_RANGE unless the environment sets it
sim_mode: realtime         # realtime | lockstep (lockstep: use_sim_time on the nodes but the controllers)
stop_timeout_s: 10.0       # [s] after SIGINT, then SIGKILL
nodes:
  - name: hand_sim
    executable: hand_sim
    sim_node: true
    # SCHED_FIFO keeps the 1 kHz loop on time on a loaded 2-core machine (999.7 Hz, 0.2 % late
    # vs 842 Hz, 10 % late without); falls back to normal scheduling without the permission.
    arguments: [--realtime-priority, '10']
    params_files: [hand_sim.yaml]
  - name: thumb_controller
    executable: joint_controller
    params_files: [joint_controller.yaml]
    parameters: {joints: [thumb_abd, thumb_mcp, thumb_pip]}
  - name: index_controller
    executable: joint_controller
    params_files: [joint_controller.yaml]
    parameters: {joints: [index_abd, index_mcp, index_pip]}
  - name: middle_controller
    executable: joint_controller
    params_files: [joint_controller.yaml]
    parameters: {joints: [middle_abd, middle_mcp, middle_pip]}
  - name: ring_controller
    executable: joint_controller
    params_files: [joint_controller.yaml]
    parameters: {joints: [ring_abd, ring_mcp, ring_pip]}
