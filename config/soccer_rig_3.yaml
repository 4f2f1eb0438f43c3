# ROS parameters of a simulated soccer rig: three robots, r1 (red), r2 (green) and r3 (blue),
# under the one overhead camera of config/sim_rig.yaml. Launch it with
#   ros2 launch visual_tracking soccer_rig.launch.py
# or start camera_node and sim_robot_node with `--ros-args --params-file
# config/soccer_rig_3.yaml`, and per robot N a controller_node and a trajectory_node with
# `--ros-args -r __ns:=/N --params-file config/soccer_rig_3.yaml`.
# Topics: the camera publishes /N/marker_pose, the simulator subscribes /N/cmd_vel and
# publishes /N/ground_truth; controller and trajectory nodes talk inside /N as for one robot.
# Units: m, rad and s on the floor; px in the image. The references (config/soccer_rN.yaml)
# run one lap of one floor circle 120 deg apart: they stay 1.30 m from each other.

/**:
  ros__parameters:
    use_sim_time: true
    # The TRUE homography of the simulated camera, believed by every node (as in sim_rig.yaml).
    homography: [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
                 0.0, 0.2941176471, 1.0]

sim_robot_node:
  ros__parameters:
    robots: [r1, r2, r3]
    r1.initial_pose: [0.02, 0.12, 0.3]       # m, m, rad: ~3 cm from its reference start
    r1.marker_colour_bgr: [40, 40, 210]      # red disc
    r1.marker_radius: 0.04                   # m
    r2.initial_pose: [0.68, 1.285, 2.4]
    r2.marker_colour_bgr: [40, 200, 40]      # green disc
    r2.marker_radius: 0.04
    r3.initial_pose: [-0.66, 1.305, -1.8]
    r3.marker_colour_bgr: [210, 80, 40]      # blue disc
    r3.marker_radius: 0.04
    image_width: 640
    image_height: 480
    render_noise: 2.0                        # grey levels
    render_blur: 0.7                         # px
    camera_rate: 20.0                        # Hz
    camera_latency: 0.2                      # s
    drop_probability: 0.0
    publish_image: true
    publish_clock: true                      # this node owns simulated time
    tick: 0.01                               # s: simulated clock period
    cmd_timeout: 0.5                         # s
    use_sim_time: false

camera_node:
  ros__parameters:
    source: topic                            # subscribe image_raw
    robots: [r1, r2, r3]
    r1.marker_type: colour_patch
    r1.hsv_min: [170, 120, 60]               # hue wraps through red (170..179, 0..8)
    r1.hsv_max: [8, 255, 255]
    r2.marker_type: colour_patch
    r2.hsv_min: [45, 120, 60]                # green
    r2.hsv_max: [80, 255, 255]
    r3.marker_type: colour_patch
    r3.hsv_min: [100, 120, 60]               # blue
    r3.hsv_max: [130, 255, 255]
    min_area_px: 20.0
    max_area_px: 20000.0
    publish_debug_image: false

# Per robot: the reference it follows, started start_delay after the node came up (or at the
# stamp `vt-start` publishes on /team/start_at: the launch files, vt-rig and vt-demo remap every
# robot's start_at there; a parameter file cannot hold a remap). With
# use_sim_time a node's clock reads 0 until /clock arrives, so all three references start at
# t = 2 s of simulated time; on wall time they start up to the launch jitter apart, which the
# formation tolerates (the test allows 2 s of skew).
/r1/trajectory_node:
  ros__parameters:
    trajectory_file: soccer_r1.yaml          # shipped in config/
    keep_clear_of: [/r2/reference, /r3/reference]   # goals keep min_separation from these
    knot_spacing: 0.05                       # s
    start_delay: 2.0                         # s

/r2/trajectory_node:
  ros__parameters:
    trajectory_file: soccer_r2.yaml
    keep_clear_of: [/r1/reference, /r3/reference]
    knot_spacing: 0.05
    start_delay: 2.0

/r3/trajectory_node:
  ros__parameters:
    trajectory_file: soccer_r3.yaml
    keep_clear_of: [/r1/reference, /r2/reference]
    knot_spacing: 0.05
    start_delay: 2.0

# Per robot: sim_rig.yaml's controller tuning, the same for all three (rcl refuses YAML
# anchors, so it is written out; test/test_soccer_rig_config.py keeps the copies equal).
/r1/controller_node:
  ros__parameters:
    sample_time: 0.1                         # s, Ts
    horizon: 5                               # eq 62
    state_weight: [1.0, 0.1]
    input_weight: 0.001
    reference_model: [0.65, 0.65]
    measurement_variance: 3.0                # px^2, eq 63
    process_covariance: [0.05, 0.5]
    initial_covariance: [0.05, 0.5]
    measurement_timeout: 0.5                 # s
    coast_samples: 5
    max_linear_velocity: 0.5                 # m/s
    max_angular_velocity: 4.0                # rad/s
    max_linear_acceleration: 3.0             # m/s^2
    max_angular_acceleration: 40.0           # rad/s^2
    rejoin.distance: 30.0                    # px
    rejoin.interval: 1.0                     # s
    rejoin.policy: transition
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0                   # px
    max_heading_variance: 0.1                # rad^2

/r2/controller_node:
  ros__parameters:
    sample_time: 0.1
    horizon: 5
    state_weight: [1.0, 0.1]
    input_weight: 0.001
    reference_model: [0.65, 0.65]
    measurement_variance: 3.0
    process_covariance: [0.05, 0.5]
    initial_covariance: [0.05, 0.5]
    measurement_timeout: 0.5
    coast_samples: 5
    max_linear_velocity: 0.5
    max_angular_velocity: 4.0
    max_linear_acceleration: 3.0
    max_angular_acceleration: 40.0
    rejoin.distance: 30.0
    rejoin.interval: 1.0
    rejoin.policy: transition
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0
    max_heading_variance: 0.1

/r3/controller_node:
  ros__parameters:
    sample_time: 0.1
    horizon: 5
    state_weight: [1.0, 0.1]
    input_weight: 0.001
    reference_model: [0.65, 0.65]
    measurement_variance: 3.0
    process_covariance: [0.05, 0.5]
    initial_covariance: [0.05, 0.5]
    measurement_timeout: 0.5
    coast_samples: 5
    max_linear_velocity: 0.5
    max_angular_velocity: 4.0
    max_linear_acceleration: 3.0
    max_angular_acceleration: 40.0
    rejoin.distance: 30.0
    rejoin.interval: 1.0
    rejoin.policy: transition
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0
    max_heading_variance: 0.1
