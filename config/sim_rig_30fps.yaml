# ROS parameters of the simulated rig at the camera rate: config/sim_rig.yaml's rig with a
# 30 fps camera 50 ms late, and the controller stepping on each frame (control_trigger:
# measurement) at Ts = 1/30 s with the tuning for that Ts (derivation in the controller
# section). Load with `--ros-args --params-file config/sim_rig_30fps.yaml`; compare with
# `vt-bench-camera-rate`. sim_rig.yaml stays the paper's loop (timer, Ts = 0.1 s).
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
    camera_rate: 30.0                     # Hz: the controller's sample time is its period
    camera_latency: 0.05                  # s: capture to delivery (transport, no queue)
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
    control_trigger: measurement          # step on each marker_pose; watchdog after 1.5 Ts
    sample_time: 0.0333333333             # s, Ts = the camera's frame period
    # The paper's tuning (sim_rig.yaml) is per sample of 0.1 s: at Ts = 1/30 s the same numbers
    # mean a slower decay per second, a prediction of a third of the time and three times the
    # process noise per second. Mapped to the same behaviour in continuous time:
    #   A_r(Ts) = exp(-Ts / tau), tau = -0.1 / ln(0.65) = 0.232 s (0.65 per 0.1 s), that is
    #             0.65^(Ts / 0.1) = 0.866 at Ts = 1/30 s;
    #   horizon:  the same 0.5 s of prediction, 5 * 0.1 / Ts = 15 samples;
    #   V:        the process noise of a sample grows with the time it spans: V * Ts / 0.1;
    #   coast_samples, max_delay_steps: the same times in samples.
    # With Q and R kept, that MPC has the paper's closed-loop poles (-3.6 +- 1.8j 1/s against
    # -3.5 +- 1.5j), yet it starts slower (SAE over the first 5 s 211 px against 170): the
    # acceleration limits now act per 1/30 s, where the 0.1 s loop reaches the reference's
    # speed in its first sample. Two changes make up for it (vt-bench-camera-rate):
    #   R * (Ts / 0.1)^2: one sample's input weighs against the velocity error it makes,
    #             Q_v (Ts u)^2, as in the paper's tuning (poles -4.6, -8.1 1/s);
    #   P0 of the velocity 50 px^2/s^2, not 0.5: the filter starts at the reference's
    #             velocity while the robot rests, some 40 px/s apart.
    horizon: 15                           # eq 62, samples (0.5 s)
    state_weight: [1.0, 0.1]
    input_weight: 0.000111111             # 0.001 * (Ts / 0.1)^2
    reference_model: [0.866239, 0.866239] # 0.65^(Ts / 0.1)
    measurement_variance: 3.0             # eq 63, px^2 per frame, as at 0.1 s
    process_covariance: [0.0166667, 0.166667]   # [0.05, 0.5] * Ts / 0.1
    initial_covariance: [0.05, 50.0]
    max_delay_steps: 60                   # 2 s, as 20 samples at 0.1 s
    measurement_timeout: 0.5              # s
    coast_samples: 15                     # 0.5 s of frames, as 5 samples at 0.1 s (with 5,
                                          # frames 6 or more late never let tracking start)
    max_linear_velocity: 0.5              # m/s
    max_angular_velocity: 4.0             # rad/s
    max_linear_acceleration: 3.0          # m/s^2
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
