# Parameters of the joint controller (node `joint_controller`), ROS 2 params-file format.
# Units are SI (REP-103): angles in rad, torques in N·m (the paper's N·mm only in reports).
# Joint-side quantities unless the key says motor; `motor.*` is the Table 1 motor at its shaft.
# Each value: [unit] and source: "Table 1"/"paper ..." from the paper, "chosen" (reason given)
# or "gap fill" where the paper leaves something open (see docs/control.md).
# Interval keys (`bounds.*`) are [lower, upper] pairs.
# Per-joint overrides: overrides.<joint>.<group>.<key>, e.g.
#   overrides: {index_pip: {impedance: {k_d_nm_per_rad: 0.8}}}
# Node parameters: `joints` (list, default all 12; e.g. -p joints:=[index_abd,index_mcp,index_pip]),
# `state_timeout` [s], `stop_ramp_time` [s], `nominal_period` [s], `engine` (reference|compiled|auto:
# numpy, or the control law as a numba kernel with the same results; opt-in) (docs/interfaces.md).
# `dlr-hand design-smc` prints the sliding mode gains and the margins of (17) and (18).
joint_controller:
  ros__parameters:
    current_limit_a: 5.0  # [A] chosen: the amplifier limit of hand_sim (motor.current_limit_a); 50°/s needs 3.6 A
    motor:
      inertia_kg_m2: 1.62e-07  # [kg·m²] Table 1 (J_m)
      damping_nm_s_per_rad: 0.000111  # [N·m·s/rad] Table 1 (B_m)
      torque_constant_nm_per_a: 0.009  # [N·m/A] Table 1 (K_I)
      resistance_ohm: 7.0  # [Ω] Table 1 (R_m)
      inductance_h: 0.001  # [H] Table 1 (L_m)
      coulomb_friction_nm: 1.0e-05  # [N·m] chosen: roller-screw friction T_f at the motor shaft, as hand_sim
      screw_ratio: 0.0030959752321981426  # [1] Table 1 (n = 1/323)
      pulley_ratio: 1.05  # [1] Table 1 (K_r); gear g = K_r/n = 339.15
    bounds:
      inertia_kg_m2: [1.458e-07, 1.782e-07]  # [kg·m²] chosen: J_m ±10 % (rotor plus screw, estimated)
      damping_nm_s_per_rad: [0.00010878, 0.00011322]  # [N·m·s/rad] chosen: B_m ±2 %: B_m/K_I is identified on the bench from the no-load current at speed
      torque_constant_nm_per_a: [0.00891, 0.00909]  # [N·m/A] chosen: K_I ±1 % (with B_m: B_m/K_I within ±3 %, which sets the dither d at speed)
      resistance_ohm: [6.3, 7.7]  # [Ω] chosen: R_m ±10 % (winding temperature)
      inductance_h: [0.0009, 0.0011]  # [H] chosen: L_m ±10 %
      friction_nm: [-2.0e-05, 2.0e-05]  # [N·m] chosen: T_f at the motor shaft, twice the nominal either way
      gravity_nm: [-0.005, 0.005]  # [N·m] chosen: T_g at the joint (20 g at 25 mm), reflected through g
      load_torque_nm: [-0.02, 0.02]  # [N·m] chosen: τ_L at the joint in free motion (backlash impacts, contact before the switch)
    reference_bounds:
      velocity_rad_s: 1.0  # [rad/s] chosen: 57°/s, above the 50°/s of Fig. 7(d)
      acceleration_rad_s2: 80.0  # [rad/s²] chosen: glove points retargeted every 10 ms need ~50 rad/s²; the hand can do ~800
      jerk_rad_s3: 800.0  # [rad/s³] chosen: a 20° quintic in 0.3 s starts with 780 rad/s³
    smc:
      c1: 22500.0  # [1/s²] chosen: surface s = c1·e1 + c2·e2 + e3 with a double pole at 150 rad/s
      c2: 300.0  # [1/s] chosen: c2 = 2·sqrt(c1), the limit of (17)
      boundary_layer_rad_s2: 0.0  # [rad/s²] chosen: width φ of sat(s/φ) in motor-shaft units; 0 = sgn(s) as in (11)
      d_margin_a: 0.0  # [A] chosen: extra dither on top of (13)
      equivalent_control: true  # [1] gap fill: nominal u_eq so that d only covers the spread of the bounds (docs/control.md)
      switching_gain: scheduled  # [1] gap fill: d of (13) at the present reference (scheduled) or at its bounds
      acceleration_filter_time_constant_s: 0.001  # [s] chosen: low pass on the differenced motor speed (x3 estimate)
    dynamic_reference:
      enabled: true  # [1] paper section 6 (off: --no-backlash-compensation)
      gain_per_s: 15.0  # [1/s] chosen: gain of c towards the motor-joint offset, k·((q_m - θ) - c); 67 ms
      max_rate_rad_s: 0.35  # [rad/s] chosen: 20°/s, crosses the 2° backlash in 0.1 s
      max_correction_rad: 0.05235987755982989  # [rad] chosen: backlash 2° + tendon stretch at the 0.02 N·m load bound (0.85°), rounded up
    impedance:
      k_d_nm_per_rad: 0.57  # [N·m/rad] paper Fig. 7(c): 570 N·mm/rad
      b_d_nm_s_per_rad: 6.0  # [N·m·s/rad] paper Fig. 7(c): 6000 N·mm·s/rad
      j_d_kg_m2: 0.0  # [kg·m²] paper Fig. 7(c): J_d = 0
      desired_velocity_weight: 0.0  # [1] gap fill: weight of dθ_d/dt in the damping of (21); 1 = (21) literally
      kp_a_per_nm: 300.0  # [A/(N·m)] chosen: torque loop gain g·K_I·kp = 915, about 100 rad/s
      ki_a_per_nm_s: 6000.0  # [A/(N·m·s)] chosen: integral corner ki/kp = 20 rad/s
      integrator_limit_a: 0.05  # [A] chosen: anti-windup clamp, 0.15 N·m at the joint
      antiwindup_gain_per_s: 200.0  # [1/s] chosen: back-calculation of the saturation excess into the integrator
      inertia_feedforward: 1.0  # [1] chosen: fraction of g²·J_m·θ̈_d fed forward (Fig. 4 finger dynamics, as (20))
      damping_feedforward: 0.8  # [1] chosen: fraction of g²·B_m·q̇_m fed forward; < 1 keeps damping for the impact
      friction_feedforward: 0.0  # [1] chosen: fraction of g·T_f·tanh(q̇_m/v) fed forward; the integrator handles friction
      friction_velocity_rad_s: 0.01  # [rad/s] chosen: width v of the tanh friction model
      velocity_filter_time_constant_s: 0.003  # [s] chosen: low pass on the joint speed the damping B_d acts on (the link rings on a stiff obstacle above the loop Nyquist frequency); 13 times faster than B_d/(K_d + K_e)
      acceleration_filter_time_constant_s: 0.002  # [s] chosen: low pass on the differenced (filtered) joint speed (for J_d)
    observer:
      enabled: true  # [1] paper section 5 (off: --no-observer, position control only)
      torque_threshold_nm: 0.0025  # [N·m] paper Fig. 7(d): τ_th = 2.5 N·mm
      release_hysteresis_nm: 0.0005  # [N·m] chosen: leave contact only below τ_th - 0.5 N·mm
      min_dwell_s: 0.05  # [s] chosen: minimum time in a mode before the next switch (no chattering)
      blend_time_constant_s: 0.03  # [s] chosen: first-order low pass on the command after a switch; any jump within the ±5 A limit moves at most 0.33 A per 1 ms cycle
      blend_duration_time_constants: 5.0  # [1] chosen: the low pass is active for this many time constants after a switch
      release_margin_rad: 0.0  # [rad] chosen: how far θ_d must be on the free side of the contact angle to release
      lost_contact_margin_rad: 0.03490658503988659  # [rad] chosen: release also when the joint moved this far into the obstacle without torque
      link_inertia_kg_m2: 2.0e-05  # [kg·m²] chosen: link inertia subtracted from the torque (J·θ̈) so backlash impacts in free motion do not look like contact; as hand_sim link.inertia_kg_m2
      acceleration_filter_time_constant_s: 0.0  # [s] chosen: low pass on the differenced joint speed for J·θ̈ (0 = raw difference)
