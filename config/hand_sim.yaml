# Parameters of the simulated hand (node `hand_sim`), ROS 2 params-file format.
# Units are SI (REP-103); every value states its unit and where it comes from: "Table 1" is the
# paper's parameter table, "chosen" marks a gap the paper leaves (reason given, see docs/model.md).
# Per-joint overrides: plant.joints.<joint>.<group>.<key>, e.g.
#   plant: {joints: {index_pip: {environment: {upper_obstacle_rad: 0.2618}}}}
# and plant.joints.<joint>.limits.{lower_rad,upper_rad} for joint limits (defaults per kind:
# abd -30..30 deg, mcp -10..90 deg, pip -5..110 deg).
hand_sim:
  ros__parameters:
    # The node (docs/interfaces.md, section hand_sim). Read-only at runtime unless marked.
    joints: [thumb_abd, thumb_mcp, thumb_pip, index_abd, index_mcp, index_pip, middle_abd, middle_mcp, middle_pip, ring_abd, ring_mcp, ring_pip]  # [names] actuated joints, in array order
    publish_rate: 1000.0  # [Hz] plant step and /hand/*_states rate; one period = 1/publish_rate
    sim_mode: realtime  # [realtime|lockstep] wall-clock timer, or one period per complete command set with /clock
    command_timeout: 0.02  # [s] realtime watchdog: 0 A for a joint without a command for this long (runtime)
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # [rad] initial state and ~/reset pose, per joint (runtime)
    lockstep_joints: [thumb_abd, thumb_mcp, thumb_pip, index_abd, index_mcp, index_pip, middle_abd, middle_mcp, middle_pip, ring_abd, ring_mcp, ring_pip]  # [names] lockstep starts when all of these answered the initial state
    lockstep_timeout: 1.0  # [s wall] lockstep watchdog: a silent joint leaves the command set, 0 A (runtime)
    lockstep_clock_subscribers: 0  # [readers] lockstep: the first step also waits for this many /clock readers (sim-time nodes); 0: no wait
    lockstep_republish_period: 0.5  # [s wall] lockstep: re-publish the latest state when no step happened for this long
    diagnostics_rate: 2.0  # [Hz] /diagnostics (wall time)
    engine: reference  # [reference|compiled|auto] plant code: numpy, or the numba kernels (same results, ~10x cheaper per period; opt-in, docs/benchmarks.md)
    plant:
      substeps: 2  # [1] chosen: 0.5 ms substeps at 1 kHz, see docs/model.md
      motor:
        torque_constant_nm_per_a: 0.009  # [N·m/A] Table 1 (K_I)
        rotor_inertia_kg_m2: 1.62e-07  # [kg·m²] Table 1 (J_m)
        viscous_damping_nm_s_per_rad: 0.000111  # [N·m·s/rad] Table 1 (B_m)
        back_emf_v_s_per_rad: 0.02  # [V·s/rad] Table 1 (K_b)
        inductance_h: 0.001  # [H] Table 1 (L_m = 1000 µH)
        resistance_ohm: 7.0  # [Ω] Table 1 (R_m)
        coulomb_friction_nm: 1.0e-05  # [N·m] chosen: roller-screw friction at the motor shaft (T_f), 1.1 mA of current
        current_limit_a: 5.0  # [A] chosen: peak current of the amplifier; 50°/s needs about 3.6 A against B_m
        supply_voltage_v: 48.0  # [V] chosen: amplifier supply, clips R·i + K_b·ω
        screw_ratio: 0.0030959752321981426  # [1] Table 1 (n = 1/323)
        travel_margin_rad: 0.1  # [rad] chosen: roller-screw end stops, this far beyond the joint limits (joint angle units)
        stop_stiffness_nm_per_rad: 2000.0  # [N·m/rad] chosen: end stops at the joint-equivalent motor angle
        stop_damping_nm_s_per_rad: 5.0  # [N·m·s/rad] chosen
      transmission:
        pulley_ratio: 1.05  # [1] Table 1 (K_r)
        tendon_stiffness_n_per_m: 28600.0  # [N/m] Table 1 (K_t)
        tendon_damping_nm_s_per_rad: 0.00056  # [N·m·s/rad] Table 1 (B_t)
        pulley_radius_m: 0.005  # [m] chosen: joint pulley radius r_0 (not in the paper); gives 1.43 N·m/rad
        pretension_n: 20.0  # [N] chosen: T10 = T20; a tendon goes slack beyond 2·T0·r0 = 0.2 N·m
        sensing_joint_stiffness_nm_per_rad: 27.3  # [N·m/rad] Table 1 (K_s)
        backlash_rad: 0.03490658503988659  # [rad] paper section 6: "about 2° backlash" between motor and joint sensor
      link:
        inertia_kg_m2: 2.0e-05  # [kg·m²] chosen: two phalanges of about 20 g at 30 mm
        viscous_damping_nm_s_per_rad: 0.0001  # [N·m·s/rad] chosen: bearing damping
        coulomb_friction_nm: 0.0003  # [N·m] chosen: joint bearing friction (0.3 N·mm)
        gravity_torque_nm: 0.0  # [N·m] chosen: amplitude of T_g = A·cos(q + phase); 0 = hand in a horizontal plane
        gravity_phase_rad: 0.0  # [rad] chosen
        limit_stiffness_nm_per_rad: 50.0  # [N·m/rad] chosen: mechanical joint stops
        limit_damping_nm_s_per_rad: 0.05  # [N·m·s/rad] chosen
        dip_coupling_ratio: 1.0  # [1] chosen: DIP follows PIP 1:1 through the tendons (paper section 1)
      sensors:
        hall_counts_per_rev: 4096  # [1] chosen: tracking converter resolution at the motor shaft (0 = ideal)
        psd_noise_std_rad: 0.0  # [rad] chosen: off by default
        psd_offset_rad: 0.0  # [rad] chosen: off by default
        torque_noise_std_nm: 0.0  # [N·m] chosen: off by default
        torque_offset_nm: 0.0  # [N·m] chosen: off by default
        hall_noise_std_rad: 0.0  # [rad] chosen: joint-equivalent, off by default
        noise_seed: 0  # [1] chosen
      environment:
        lower_obstacle_rad: -.inf  # [rad] chosen: contact when the joint angle is below it (-.inf = none)
        upper_obstacle_rad: .inf  # [rad] chosen: contact when the joint angle is above it (.inf = none)
        stiffness_nm_per_rad: 150.0  # [N·m/rad] chosen: K_e of a stiff object; fig7c needs K_e ≳ 90 for a 150 ms rise
        damping_nm_s_per_rad: 0.02  # [N·m·s/rad] chosen
