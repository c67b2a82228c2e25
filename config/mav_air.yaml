# A small flapping micro air vehicle in air: tapered wing, 0.15 m span, 0.04 m mean chord,
# flapping at ~20 Hz in a 4 m/s stream (k ~ 0.6); causal state-space estimator for
# software-in-the-loop at kHz kinematics rates. JointState from a simulator is mapped below.
#   ros2 launch ullt_ros ullt.launch.py params_file:=<share>/config/mav_air.yaml
#   ros2 run ullt_ros loads_node --ros-args --params-file config/mav_air.yaml
# "/**/loads_node" applies under any namespace.
/**/loads_node:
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
    joint_states_topic: joint_states   # relative: /joint_states, or /<ns>/joint_states
    heave_joint: ''        # no heave joint on a flapping MAV ('' = none, taken as 0)
    pitch_joint: wing_pitch
    flap_joint: wing_flap
    # The JointState velocities are used as the rates. A simulator whose velocities are not the
    # derivative of its positions (a step's end velocity beside its position, half a step
    # away) shows as rates_drifting in /diagnostics, every estimate IMPLAUSIBLE; then set:
    # use_input_rates: false     # rates estimated from the positions
    # QoS of the JointState input, keyed by its fully qualified name after remapping:
    # /joint_states when run without a namespace, or launched with the launch file's default
    # remapping joint_states:=/joint_states (Gazebo / ros2_control joint_state_broadcaster).
    # Under a namespace without that remapping the topic is /<ns>/joint_states: change the
    # key below to it (e.g. /mav1/joint_states), or the override is silently not applied.
    # best_effort also matches a reliable publisher (joint_state_broadcaster's default).
    qos_overrides:
      /joint_states:
        subscription:
          reliability: best_effort
          depth: 50
