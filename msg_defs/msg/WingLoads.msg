# Unsteady lifting-line (ULLT) loads answering one WingKinematics sample.
# REP 103: SI units, angles in radians, body frame x forward, y left, z up. Chord fractions are
# measured from the leading edge. Per-model constants (span stations, moment reference, pitch
# pivot, LESP_crit, planform) are on the latched ~/model topic (ullt_msgs/WingModel).
# Per-section arrays (cl, cm, lesp, chordwise_force, suction, lev_flags) have one entry per
# WingModel span station (NaN, and lev_flags false, when not valid); lesp_amplitude has that
# length too, or is empty. An answer without values (STATUS_MODEL_REBUILDING: no model is
# ready, or the estimator failed on the sample) carries empty arrays.

# status bits (0 = valid)
uint16 STATUS_WARMING_UP=1          # estimator window not yet full / start-up transient
uint16 STATUS_FREQUENCY_OUT_OF_RANGE=2  # reduced frequency outside the model's table
uint16 STATUS_SPEED_TOO_LOW=4       # freestream speed below the minimum
uint16 STATUS_UNLOCKED=8            # harmonic mode: frequency not locked
uint16 STATUS_MODEL_REBUILDING=16   # geometry / model change being applied
uint16 STATUS_RESYNC=32             # re-synchronising after a stamp jump, reset or implausible state
uint16 STATUS_IMPLAUSIBLE=64        # an output outside its plausibility bounds
# estimator modes
uint8 MODE_HARMONIC=0
uint8 MODE_STATE_SPACE=1

std_msgs/Header header              # stamp of the kinematics sample answered; frame_id = wing frame
uint8 estimator_mode                # MODE_*
float64 lift_coefficient            # C_L, whole wing, normal to the freestream
float64 moment_coefficient          # C_M about moment_reference, positive nose-up
float64 thrust_coefficient          # C_T on 1/2 rho U^2 S, positive forward (negative = drag)
float64 suction_coefficient         # C_S: leading-edge suction on 1/2 rho U^2 S (attached flow)
float64 thrust_loss_coefficient     # C_T lost to LESP-limited suction (0 unless the option is on)
float64 power_coefficient           # C_P on 1/2 rho U^3 S, power the motion supplies to the fluid
float64 lift                        # [N], positive up
float64 pitching_moment             # [N m], positive nose-up, about moment_reference
float64 thrust                      # [N], positive forward (after the LESP limit when it is on)
float64 power                       # [W]
float64 freestream_speed            # U used [m/s]
float64 reduced_frequency           # k = omega*cbar/(2U) in use (NaN in state_space mode)
float64[] cl                        # sectional lift (normal-force) coefficient C_l(y)
float64[] cm                        # sectional moment coefficient C_m(y) about moment_reference
float64[] lesp                      # leading-edge suction parameter L(y) at this instant
float64[] chordwise_force           # sectional thrust coefficient c_t(y), positive forward
float64[] suction                   # sectional suction coefficient c_s(y) = 2 pi L(y)^2
float64[] lesp_amplitude            # cycle peak of |L(y, t)|, the paper's LEV indicator (harmonic mode; empty otherwise)
bool[] lev_flags                    # |L(y)| > lesp_critical per section
bool lev_warning                    # any section flagged
uint16 status                       # bitwise OR of STATUS_* above
bool valid                          # status == 0 and every number finite and plausible
