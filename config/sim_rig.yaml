# ROS parameters of the simulated rig: the paper's scenario (config/paper_scenario.yaml) run by
# the four nodes. Load with `--ros-args --params-file config/sim_rig.yaml`.
# Units: m, rad and s on the floor; px in the image. Homographies map floor (m) -> image (px),
# row-major; this one is the scenario's camera (640x480, 2.2 m up, looking down ~45 deg).
# Every node that declares `homography` must be given one (there is no default): here once,
# for all of them, so the controller believes the simulated camera's TRUE homography (a
# perfect calibration). A node's own section, being later in the file, would override it.

/**:
  ros__parameters:
    use_sim_time: true
    homography: [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
                 0.0, 0.2941176471, 1.0]

sim_robot_node:
  ros__parameters:
    initial_pose: [-1.0, 0.12, 0.5]       # m, m, rad: displaced from the reference start
    image_width: 640
    image_height: 480
    marker_radius: 0.04                   # m
    marker_colour_bgr: [40, 40, 210]      # red disc
    render_noise: 2.0                     # grey levels
    render_blur: 0.7                      # px
    camera_rate: 20.0                     # Hz
    camera_latency: 0.2                   # s: two control samples, as in the paper
    drop_probability: 0.0
    publish_image: true
    publish_marker_pose: false            # true: bypass vision (noisy true image point)
    marker_noise_variance: 2.0            # px^2, for publish_marker_pose
    publish_clock: true                   # this node owns simulated time
    # real_time_factor: simulated s per wall s (default 1.0; vt-demo --real-time-factor)
    tick: 0.01                            # s: simulated clock period
    cmd_timeout: 0.5                      # s
    use_sim_time: false

camera_node:
  ros__parameters:
    source: topic                         # subscribe image_raw
    marker_type: colour_patch
    hsv_min: [170, 120, 60]               # hue wraps through red (170..179, 0..8)
    hsv_max: [8, 255, 255]
    min_area_px: 20.0
    max_area_px: 20000.0
    publish_debug_image: false

trajectory_node:
  ros__parameters:
    trajectory_file: paper_scenario.yaml  # its `trajectory` section; shipped in config/
    knot_spacing: 0.05                    # s
    # autostart (default true) starts the reference when loaded; vt-demo turns it off and
    # calls ~/start once every node is connected.
    start_delay: 2.0                      # s of simulated time before t = 0

controller_node:
  ros__parameters:
    sample_time: 0.1                      # s, Ts
    horizon: 5                            # eq 62
    state_weight: [1.0, 0.1]
    input_weight: 0.001
    reference_model: [0.65, 0.65]
    measurement_variance: 3.0                         # eq 63
    process_covariance: [0.05, 0.5]
    initial_covariance: [0.05, 0.5]
    measurement_timeout: 0.5              # s
    coast_samples: 5
    max_linear_velocity: 0.5              # m/s
    max_angular_velocity: 4.0             # rad/s
    max_linear_acceleration: 3.0          # m/s^2: a stop from 0.5 m/s takes two 0.1 s samples
    max_angular_acceleration: 40.0        # rad/s^2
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
