# ROS parameters for a real rig: copy, then fill in YOUR camera. Every value marked CHANGE
# depends on the rig. Run `vt-calibrate` for the homography and `vt-colour` for the HSV
# bounds. Units: m, rad, s on the floor; px in the image.
# The homographies are REQUIRED and have no default: the zeros below are placeholders that
# a node refuses where it needs a homography. `vt-calibrate ... --ros-params YOUR_COPY.yaml`
# replaces all of them.

camera_node:
  ros__parameters:
    source: "0"                           # CHANGE: OpenCV device index, video file or URL;
                                          # "topic" to subscribe image_raw from a driver
    image_transport: raw                  # with "topic": compressed subscribes
                                          # image_raw/compressed (jpeg/png from the driver)
    capture_rate: 30.0                    # Hz
    frame_id: camera
    marker_type: colour_patch             # colour_patch | two_colour | aruco
    hsv_min: [170, 120, 60]               # CHANGE (vt-colour): [hue 0-179, sat, val]
    hsv_max: [8, 255, 255]                # hue min > max wraps through red
    rear_hsv_min: [100, 120, 60]          # two_colour only: the rear patch
    rear_hsv_max: [130, 255, 255]
    max_separation_px: 60.0               # two_colour: largest patch distance (px)
    position_fraction: 0.5                # CHANGE (two_colour): robot point between the rear
                                          # (0) and front (1) patch; 0.5 the midpoint
    min_area_px: 20.0                     # CHANGE: about a third of the marker's area (px)
    max_area_px: 20000.0
    min_fill_ratio: 0.5
    max_elongation: 3.0
    coarse_factor: 4                      # keep below the marker diameter in px
    aruco_dictionary: DICT_4X4_50         # aruco only
    aruco_id: -1                          # -1: any id
    tracking: true
    undistort: false                      # CHANGE if the lens distorts: then set both below
    camera_matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    marker_height: 0.0                    # CHANGE: marker height above the floor (m)
    # REQUIRED if marker_height > 0 (vt-calibrate); with it camera_node also publishes
    # floor_pose (m, frame floor_frame_id). Delete the line to run without one.
    homography: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    floor_frame_id: floor
    camera_centre: [0.0, 0.0, 1.0]        # CHANGE if marker_height > 0: camera x, y, z (m)

trajectory_node:
  ros__parameters:
    trajectory_file: /path/to/your_trajectory.yaml   # CHANGE: a file with a `trajectory:`
                                                     # section (see paper_scenario.yaml)
    homography: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # REQUIRED (vt-calibrate)
    autostart: false                      # start with: ros2 service call
                                          #   /trajectory_node/start std_srvs/srv/Trigger
    start_delay: 1.0

controller_node:
  ros__parameters:
    # The camera captures at 30 fps: step on each marker_pose as it arrives, with Ts its frame
    # period (/diagnostics warns when the measured frame interval is off Ts by more than 20 %).
    # A timer loop at Ts = 0.1 s takes the paper's tuning instead (config/sim_rig.yaml).
    control_trigger: measurement          # a watchdog steps after 1.5 Ts without a frame
    sample_time: 0.0333333333             # s: CHANGE to 1 / your capture_rate
    homography: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # REQUIRED (vt-calibrate)
    # The paper's tuning is per sample of 0.1 s; at another Ts map it to the same behaviour
    # in time (derivation in config/sim_rig_30fps.yaml; compare with vt-bench-camera-rate):
    #   reference_model  A_r(Ts) = exp(-Ts / tau), tau = -0.1 / ln(0.65) = 0.232 s, i.e.
    #                    0.65^(Ts / 0.1): the error decays by 0.65 per 0.1 s at any Ts;
    #   horizon          5 * 0.1 / Ts samples: the same 0.5 s of prediction;
    #   input_weight     0.001 * (Ts / 0.1)^2; state_weight unchanged;
    #   process_covariance  [0.05, 0.5] * Ts / 0.1: noise per sample spans Ts;
    #   coast_samples, max_delay_steps  the same times (0.5 s, 2 s) in samples.
    horizon: 15
    state_weight: [1.0, 0.1]
    input_weight: 0.000111111
    reference_model: [0.866239, 0.866239]
    measurement_variance: 3.0                         # px^2: your detector's noise, measure it
    process_covariance: [0.0166667, 0.166667]
    initial_covariance: [0.05, 50.0]      # velocity: the robot may rest when the reference runs
    max_delay_steps: 60
    measurement_timeout: 0.5              # s
    coast_samples: 15
    max_linear_velocity: 0.3              # CHANGE: your robot's limits
    max_angular_velocity: 3.0
    max_linear_acceleration: 0.8
    max_angular_acceleration: 10.0
    # Recovery (issue: recovery): a start, resume or drift farther than rejoin.distance px
    # from the reference plans a Bezier transition back onto it; pause instead stops the
    # reference clock while the robot is not tracking.
    rejoin.distance: 30.0                 # px
    rejoin.interval: 1.0                  # s between two plans
    rejoin.policy: transition             # transition | pause
    rejoin.limit_fraction: 0.8            # of each command limit a transition may use
    max_consecutive_outliers: 3           # a consistent run of this many re-anchors the estimate
    reanchor_residual: 8.0                # px: how straight that run must be
    max_heading_variance: 0.1             # rad^2: marker headings up to this are used
    # cmd_vel is TwistStamped, as diff_drive_controller takes it; for a base that takes
    # Twist, start with -p cmd_vel_stamped:=false (this section leaves it unset for that)
