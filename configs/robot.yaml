# Default parameters of the simulated earthworm-like robot (docs/model.md, "Parameters").
# Every physical number used by earthworm_gym comes from this file, through
# earthworm_gym.RobotParams, which validates it. Override with RobotParams.replace(...)
# or RobotParams.from_yaml(your_file). SI units throughout.

# --- Body ---------------------------------------------------------------------------
n_segments: 6            # segments; plates = n + 1. Literature: the paper's six-segment prototype.
plate_radius: 0.055      # m, half-width r of a plate (actuator offset). Assumed: a 110 mm plate was measured on a prototype of this family.
plate_mass: 0.15         # kg, mass m of each plate with its share of servos. Assumed.
plate_inertia: null      # kg m^2, J about the plate centre; null means m r^2 / 3. Literature: the paper (thin bar, l = r).

# --- Actuators ----------------------------------------------------------------------
length_relaxed: 0.100    # m, l_max, actuator length when relaxed. Assumed: about 101 mm plate spacing reported for a prototype.
length_contracted: 0.070 # m, l_min, actuator length fully contracted. Assumed: 30 mm stroke.
actuator_speed: 0.08     # m/s, v_max, servo-driven cord speed limit. Assumed.
actuator_accel: 2.0      # m/s^2, a_max, servo acceleration limit. Assumed.

# --- Friction (anisotropic Coulomb, from the tilted bristles) -------------------------
xi_tp: 0.15              # forward (tangential +) coefficient. Assumed; the ordering (forward lowest) is the bristles'.
xi_tn: 0.60              # backward (tangential -) coefficient. Assumed.
xi_n: 0.50               # lateral (normal) coefficient. Assumed.
gravity: 9.81            # m/s^2, g. Physical constant.

# --- Gaits --------------------------------------------------------------------------
gait_state_duration: 0.5 # s, dwell per discrete gait step. Assumed (used by a public re-implementation).

# --- Numerics (not physics; chosen for accuracy, docs/model.md "Time integration") --
physics_dt: 0.0025       # s, largest physics step h; a control interval is cut into ceil(dt / h) equal steps.
                         # 2.5 ms: the scheme is first order in h (stick-slip events are resolved to one step);
                         # halving 2.5 ms changes every preset's per-period displacement by < 0.5 %
                         # (tests/test_physics.py); benchmarks/validate_integrators.py measures the error.
friction_smoothing: 1.0e-7  # m/s, Huber smoothing speed of the semismooth-Newton stage; the active-set polish removes it.
solver_max_iter: 50      # semismooth Newton iterations per step (it converges in a few).
contact_tolerance: 1.0e-9   # relative tolerance of the active-set KKT check.
kinematic_contracted_fraction: 0.10  # kinematic model: "contracted" = both actuators within this fraction of the stroke above l_min.
kinematic_weight_anchor: 1.0         # kinematic model: weight of a plate next to a holding anchor.
kinematic_weight_forming: 1.0e-3     # kinematic model: next to a segment commanded contracted but not yet contracted.
kinematic_weight_free: 1.0e-6        # kinematic model: otherwise.
