# glove_bridge: /glove/joint_states (sensor_msgs/JointState, one value per glove sensor)
#            -> /hand/reference (trajectory_msgs/JointTrajectory, the 12 actuated joints).
# ROS 2 params-file format. Run:
#   glove_bridge --ros-args --params-file config/glove_bridge.yaml
# Relative paths are looked up in the working directory, then the package share directory.
# Keep arrays homogeneous (write 1.0, not 1): the ROS params parser rejects mixed int/float lists.
# Parameters marked (runtime) can be changed while running (ros2 param set); the change is
# validated and applied without a jump. The others are read at start.
glove_bridge:
  ros__parameters:
    # Glove profile: sensor names, valid ranges (a frame outside them is rejected), poses.
    profile_file: config/glove_profiles/cyberglove_22.yaml
    # Calibration YAML written by `dlr-hand calibrate-glove --out FILE` ('' = none). Entries in
    # calibration.<profile>.<sensor> below override the file, sensor by sensor.
    calibration_file: ''
    # Nominal glove rate [Hz]. time_from_start of every reference = 1/rate, so the controllers'
    # quintic interpolation arrives when the next glove frame does. (runtime)
    expected_rate_hz: 100.0
    # No valid glove frame for this long [s] -> hold the last reference at rest, WARN. (runtime)
    glove_timeout_s: 0.2
    # Low-pass on the mapped joint targets: order 1 or 2 (2 = Butterworth with damping 0.7071),
    # cutoff [Hz] below expected_rate_hz / 2. Human hand motion is mostly below 5 Hz; 10 Hz
    # keeps it and removes sensor noise and tremor. (runtime)
    filter_order: 2
    filter_cutoff_hz: 10.0
    filter_damping: 0.7071
    # Velocity and acceleration = backward differences smoothed by a first-order low-pass at
    # this cutoff [Hz]. (runtime)
    velocity_cutoff_hz: 20.0
    # Limits of every reference (rate limiter after the low-pass): speed [rad/s] and
    # acceleration [rad/s^2]. Chosen: ~170 deg/s and 40 rad/s^2 keep the tendon-driven joints
    # within what the controllers track; human grasps stay below them. (runtime)
    max_joint_speed_rad_s: 3.0
    max_joint_accel_rad_s2: 40.0
    # Backlash deadband half-width on the mapped targets [rad]: the target moves only when the
    # glove leaves this band, so sensor noise at rest does not reach the motors. (runtime)
    deadband_rad: 0.002
    # A frame stamped more than this ahead of the bridge's clock is rejected (future_stamp):
    # it would make every later frame look stale. Needs synchronised clocks across hosts. [s]
    # (runtime)
    max_stamp_ahead_s: 0.5
    # Desired grasp torque, passed as JointTrajectory effort [N·m]: none, parameter
    # (grasp_torque_nm) or sensor (the profile's 'grasp_torque' sensor). (runtime)
    effort_source: none
    grasp_torque_nm: 0.0
    grasp_torque_joints: [thumb_mcp, thumb_pip, index_mcp, index_pip, middle_mcp, middle_pip,
                          ring_mcp, ring_pip]
    # Start the first reference from the measured hand position (/hand/joint_states) so the
    # hand ramps to the glove instead of jumping; without a hand state it starts at the glove.
    start_from_hand_state: true
    # Republish period of the hold reference while the glove is lost [s].
    hold_republish_s: 0.1
    # Throttle of the 'rejected glove frame' warning [s].
    log_throttle_s: 1.0
    diagnostics_rate_hz: 2.0
    # The hand's joint range by joint kind [deg] (as the plant, config/hand_sim.yaml), shrunk by
    # margin_deg on each side; every reference is clamped into it.
    joint_limits:
      abd_deg: [-30.0, 30.0]
      mcp_deg: [-10.0, 90.0]
      pip_deg: [-5.0, 110.0]
      margin_deg: 1.0
    # Mapping glove sensors -> hand joints, per glove profile name (a profile file may carry its
    # own default 'mapping:'; rows here override it joint by joint). Per hand joint:
    #   q = sum(weights[i] * calibrated[sensors[i]]) + offset_rad
    # A joint without a glove counterpart: {offset_rad: <hold angle>} (no sensors).
    # Sensors in no row (pinky, palm arch, wrist here) are ignored.
    mapping:
      cyberglove_22:
        # Thumb coupling: the hand's thumb abduction mixes the glove's thumb-index abduction
        # and thumb roll; its MCP adds part of the roll (opposition bends the thumb's base).
        thumb_abd: {sensors: [thumb_abduction, thumb_rotation], weights: [0.4, 0.2],
                    offset_rad: -0.12}
        thumb_mcp: {sensors: [thumb_mcp, thumb_rotation], weights: [0.8, 0.3], offset_rad: 0.0}
        thumb_pip: {sensors: [thumb_ip], weights: [1.0], offset_rad: 0.0}
        # Finger abductions from the inter-finger spreads (zero at the flat hand's 0.05 rad).
        index_abd: {sensors: [index_middle_abduction], weights: [0.8], offset_rad: -0.04}
        middle_abd: {sensors: [index_middle_abduction, middle_ring_abduction],
                     weights: [0.2, -0.2], offset_rad: 0.0}
        ring_abd: {sensors: [middle_ring_abduction, ring_pinky_abduction],
                   weights: [-0.7, -0.2], offset_rad: 0.045}
        # The hand's PIP drives its DIP through the tendons: the glove's DIP informs the PIP.
        index_mcp: {sensors: [index_mcp], weights: [1.0], offset_rad: 0.0}
        index_pip: {sensors: [index_pip, index_dip], weights: [0.7, 0.3], offset_rad: 0.0}
        middle_mcp: {sensors: [middle_mcp], weights: [1.0], offset_rad: 0.0}
        middle_pip: {sensors: [middle_pip, middle_dip], weights: [0.7, 0.3], offset_rad: 0.0}
        ring_mcp: {sensors: [ring_mcp], weights: [1.0], offset_rad: 0.0}
        ring_pip: {sensors: [ring_pip, ring_dip], weights: [0.7, 0.3], offset_rad: 0.0}
    # Per-sensor calibration overrides, per glove profile name: {gain: g, offset: o} or a
    # piecewise-linear {table_raw: [...], table: [...]} (strictly increasing raw, linear
    # extrapolation past the ends). The example is the identity written as a table.
    calibration:
      cyberglove_22:
        palm_arch: {table_raw: [-0.3, 0.0, 1.2], table: [-0.3, 0.0, 1.2]}
