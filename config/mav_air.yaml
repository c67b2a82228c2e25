# A small flapping micro air vehicle in air: tapered wing, 0.15 m span, 0.04 m mean chord,
# flapping at ~20 Hz in a 4 m/s stream (k ~ 0.6); causal state-space estimator for
# software-in-the-loop at kHz kinematics rates. JointState from a simulator is mapped below.
loads_node:
  ros__parameters:
    planform: tapered
    span: 0.15             # [m]
    chord: 0.04            # [m] mean chord
    taper: 0.6
    density: 1.225         # [kg/m^3]
    default_speed: 4.0     # [m/s]
    lesp_critical: 0.16
    pitch_pivot: 0.25
    moment_reference: 0.25
    n_stations: 16
    estimator_mode: state_space
    k_max: 6.0
    joint_states_topic: joint_states
    heave_joint: heave
    pitch_joint: wing_pitch
    flap_joint: wing_flap
    qos_overrides:
      /loads_node/kinematics:
        subscription:
          reliability: best_effort
          depth: 50
