# Unsteady lifting-line (ULLT) loads answering one WingKinematics sample.
# REP 103: SI units, angles in radians, z up. Chord fractions are measured from the leading edge.
# Per-section arrays (span_stations, cl, cm, lesp, lev_flags) share one length; lesp_amplitude
# has that length too, or is empty.

# status bits (0 = valid)
uint16 STATUS_WARMING_UP=1          # estimator window not yet full
uint16 STATUS_FREQUENCY_OUT_OF_RANGE=2  # reduced frequency outside the model's table
uint16 STATUS_SPEED_TOO_LOW=4       # freestream speed below the minimum
uint16 STATUS_UNLOCKED=8            # harmonic mode: frequency not locked
uint16 STATUS_MODEL_REBUILDING=16   # geometry / model change being applied
std_msgs/Header header              # stamp of the kinematics sample answered; frame_id = wing frame
float64 lift_coefficient            # C_L, whole wing
float64 moment_coefficient          # C_M about moment_reference, positive nose-up
float64 lift                        # [N], positive up
float64 pitching_moment             # [N m], positive nose-up, about moment_reference
float64 moment_reference            # x_m, chord fraction aft of the leading edge
float64 freestream_speed            # U used [m/s]
float64 reduced_frequency           # k = omega*cbar/(2U) in use (NaN in state_space mode if not tracked)
float64[] span_stations             # y/s in [-1, 1]
float64[] cl                        # sectional lift coefficient C_l(y)
float64[] cm                        # sectional moment coefficient C_m(y) about x_m
float64[] lesp                      # leading-edge suction parameter L(y) at this instant
float64[] lesp_amplitude            # cycle peak of |L(y, t)|, the paper's LEV indicator (harmonic mode; empty otherwise)
float64 lesp_critical               # L_crit used for the flags
bool[] lev_flags                    # |L(y)| > lesp_critical per section
bool lev_warning                    # any section flagged
string estimator_mode               # "harmonic" or "state_space"
uint16 status                       # bitwise OR of STATUS_* above
bool valid                          # status == 0
