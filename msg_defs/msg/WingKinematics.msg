# Kinematics of a heaving / pitching / flapping wing at one instant (input of the ULLT node).
# REP 103: SI units, angles in radians, z up. Chord fractions are measured from the leading edge.
std_msgs/Header header    # stamp = sample time; frame_id = wing frame
float64 freestream_speed  # U [m/s] > 0; NaN = use the node's default speed
float64 heave             # h [m], displacement of the sections' pitch axis, positive up (+z)
float64 pitch             # alpha [rad], positive nose-up, about pitch_pivot
float64 flap              # beta [rad], rigid rotation of each half-wing about the root chord, tips up positive: h(y) = beta*|y|
float64 heave_rate        # [m/s]; NaN = not given (estimated from samples)
float64 pitch_rate        # [rad/s]; NaN = not given
float64 flap_rate         # [rad/s]; NaN = not given
float64 heave_accel       # [m/s^2]; NaN = not given
float64 pitch_accel       # [rad/s^2]; NaN = not given
float64 flap_accel        # [rad/s^2]; NaN = not given
float64 pitch_pivot       # x_p, chord fraction aft of the leading edge in [0, 1]; NaN = node default
