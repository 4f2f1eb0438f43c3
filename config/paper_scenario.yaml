# The paper's simulation scenario (section 5): a 5th-order C2 Bernstein-Bezier spline designed
# in the image, segments of 5 s, Ts = 0.1 s, white noise of 2 px^2 on u and v, a delay of two
# samples, the weights of eqs 62-63, and a robot displaced from the start of the reference.
# The paper gives neither its camera nor its trajectory; these are ours (a 640x480 camera
# 2.2 m above the floor looking down at about 45 degrees, a loop through the image).
# Units: m and rad on the floor, px and px/s in the image, s for time.

sample_time: 0.1            # s, Ts
duration: 25.0              # s; default: the trajectory's length

camera:                     # the TRUE camera, floor (m) -> image (px)
  intrinsics: {fx: 600.0, fy: 600.0, cx: 320.0, cy: 240.0, skew: 0.0}   # px
  pose:                     # a level camera: image rows parallel to the floor
    position: [0.0, -1.2, 2.2]   # m, camera centre above the floor (z up)
    look_at: [0.0, 1.0, 0.0]     # m, floor point on the optical axis
    # roll: 0.0                  # degrees about the optical axis; positive lowers the image's
    #   right side (the scene turns counter-clockwise on screen). Looking straight down,
    #   roll 0 puts floor +x along image u (right) and floor +y up the image.
  # alternatively: homography: [[h11, h12, h13], [h21, h22, h23], [h31, h32, h33]]
  noise_variance: 2.0       # px^2, white Gaussian on u and v
  # heading_noise_variance: 0.01   # rad^2, optional: the camera also measures the marker
  #   heading (two-colour or ArUco marker) with this noise; absent: position only
  delay_steps: 2            # samples between capture and use

# controller_homography: [[...], [...], [...]]   # optional: what the controller believes

robot:
  initial_pose: [-1.0, 0.12, 0.5]    # m, m, rad; the reference starts at (-0.90, 0.07, 0.24)
  # optional actuator limits of the simulated robot (m/s, rad/s, m/s^2, rad/s^2):
  # max_linear_velocity: 1.0
  # max_angular_velocity: 6.0
  # max_linear_acceleration: 3.0
  # max_angular_acceleration: 30.0

trajectory:
  frame: image              # image: positions in px; world: in m, mapped by eq 61
  order: 5                  # BB curve order per segment (>= 5 to set both ends)
  # Each waypoint fixes the curve's position, heading (rad, image axes: u right, v down),
  # speed (px/s), angular speed (rad/s) and tangential acceleration (px/s^2), eqs 52-54;
  # shared waypoints make the spline C2 (eqs 55-60).
  waypoints:
    - {position: [100.0, 400.0], heading: -0.20, speed: 40.0, angular_speed: -0.02}
    - {position: [320.0, 340.0], heading: -0.35, speed: 45.0, angular_speed: -0.10}
    - {position: [520.0, 260.0], heading: -1.30, speed: 40.0, angular_speed: -0.22}
    - {position: [470.0, 110.0], heading: -2.60, speed: 42.0, angular_speed: -0.20}
    - {position: [260.0, 90.0], heading: -3.30, speed: 42.0, angular_speed: -0.16}
    - {position: [120.0, 200.0], heading: -4.20, speed: 40.0, angular_speed: -0.10}
  segment_durations: [5.0, 5.0, 5.0, 5.0, 5.0]   # s, Lambda_j
  # alternatively: control_points: one list of order+1 [u, v] points per segment, with an
  # optional continuity: 0|1|2 under which later segments may list only their free points.

controller:                 # error MPC (eq 62) and Kalman filter (eq 63); the same names as
                            # controller_node's parameters. Every key is optional.
  horizon: 5                          # h, samples
  state_weight: [1.0, 0.1]            # Q diagonal: position (1/px^2), velocity (s^2/px^2)
  input_weight: 0.001                 # R, on u_B (s^4/px^2)
  reference_model: [0.65, 0.65]       # A_r diagonal (eq 31)
  measurement_variance: 3.0           # N, px^2: the noise the filter assumes
  process_covariance: [0.05, 0.5]     # V per sample: px^2, px^2/s^2
  initial_covariance: [0.05, 0.5]     # P0: px^2, px^2/s^2
  # max_delay_steps: 20               # oldest measurement used (samples)
  # heading_speed: 0.03               # m/s: below it the heading is not taken from eq 12
  # forward_only: true                # zeta >= 0
  # heading_variance_scale: 3.333     # a measured heading is weighed at its variance, in N's
  #   units (times N over noise_variance), times this

# rejoin:                   # transitions back to the reference (core/rejoin.py); only for a
#                           # robot with limits (robot.max_*). Defaults:
#   distance: 30.0          # px: an error above this plans a transition
#   interval: 1.0           # s between two plans
#   policy: transition      # transition | pause
#   limit_fraction: 0.8     # of each limit a transition may use
#   longest_join: 15.0      # s
#   order: 9                # of the transition curve

repeats: 20                 # runs, with seeds seed, seed+1, ...
seed: 0
