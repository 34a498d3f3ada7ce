# glove_publisher: a simulated dataglove on /glove/joint_states (sensor_msgs/JointState, one
# value per sensor of the profile, radians) and its motion phase on /glove/phase
# (std_msgs/String, latched). ROS 2 params-file format. Run:
#   glove_publisher --ros-args --params-file config/glove_publisher.yaml
glove_publisher:
  ros__parameters:
    profile_file: config/glove_profiles/cyberglove_22.yaml
    # Frame rate [Hz] (a CyberGlove streams at 90-150 Hz).
    rate_hz: 100.0
    # open | power_grasp | pinch | point | wave | tapping | sequence | calibration.
    # calibration plays flat, fist, spread, thumb_opposition and follows the prompts of
    # `dlr-hand calibrate-glove` on /glove/calibration_pose.
    motion: sequence
    # Motions played one after the other by motion: sequence.
    sequence: [open, power_grasp, pinch, point, wave, tapping]
    loop: true
    # Multiplies every duration of the motions (2.0 = half as fast).
    time_scale: 1.0
    # Replay a recorded glove CSV instead of a motion ('' = motion). Frames are published at
    # their recorded times (polled at 1 kHz); a malformed file stops the node (exit 2).
    csv_file: ''
    # Gaussian sensor noise [rad] (standard deviation) and its seed; 0 = noise-free.
    noise_std_rad: 0.002
    seed: 0
    # Simulated uncalibrated glove: raw = gain * angle + offset, one value for all sensors or
    # one per sensor (profile order). 1.0 / 0.0 = calibrated.
    distortion_gain: [1.0]
    distortion_offset_rad: [0.0]
    # Start the motion only once this many subscribers listen on /glove/joint_states (plus
    # 0.1 s for their side of the match), so nobody misses the first frame (deterministic
    # starts for tests and recordings); 0 = start at once.
    wait_for_subscribers: 0
    # Exit (code 0) when a non-looping motion or file has played out.
    exit_when_done: false
    frame_id: glove
