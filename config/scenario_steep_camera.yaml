# The paper scenario's image-frame reference seen by a low camera looking far across the floor
# (1.3 m high, 2.6 m behind the origin): strong perspective, the floor speed for 1 px/s varies
# several-fold over the image. The robot starts 15 px off the reference's start, heading
# 0.4 rad off. See config/paper_scenario.yaml for every key.

sample_time: 0.1            # s, Ts
duration: 25.0              # s

camera:
  intrinsics: {fx: 600.0, fy: 600.0, cx: 320.0, cy: 240.0, skew: 0.0}   # px
  pose:
    position: [0.0, -2.6, 1.3]   # m
    look_at: [0.0, 1.0, 0.0]     # m
  noise_variance: 2.0       # px^2
  # heading_noise_variance: 0.01   # rad^2: a two-colour marker (vt-simulate --set ...)
  delay_steps: 2            # samples

robot:
  initial_pose: [-0.801, -0.81, 0.771]   # m, m, rad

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

repeats: 20
seed: 0
