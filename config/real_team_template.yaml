# ROS parameters for a real team: three robots r1, r2 and r3 under one overhead camera, each
# driven by ros2_control's diff_drive_controller (geometry_msgs/TwistStamped, the controllers'
# default), the camera by usb_cam. Copy it, fill in every value marked CHANGE, then
#   ros2 launch visual_tracking real_team.launch.py params_file:=/path/to/my_team.yaml
# README, "From the simulator to your rig", goes through it step by step.
# Units: m, rad, s on the floor; px in the image.
# Each controller publishes its cmd_vel as TwistStamped in frame rN/base_link; nothing here
# pins the type, so for bases that take Twist add -p cmd_vel_stamped:=false.

/**:
  ros__parameters:
    # REQUIRED, no default: the zeros are a placeholder that every node refuses. CHANGE:
    # `vt-calibrate ... --ros-params my_team.yaml` writes the floor (m) -> image (px)
    # homography here, for the camera and every robot's nodes.
    homography: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

camera_node:
  ros__parameters:
    source: topic                         # usb_cam's image_raw (the launch file's image_topic);
                                          # its image_transport argument chooses raw or
                                          # compressed, so it is not set here
    frame_id: camera                      # CHANGE: usb_cam's frame_id
    robots: [r1, r2, r3]                  # CHANGE: your robots, one namespace each (as ROBOTS
                                          # in launch/real_team.launch.py)
    r1.marker_type: colour_patch          # colour_patch | two_colour | aruco
    r1.hsv_min: [170, 120, 60]            # CHANGE (vt-colour --robot r1): red
    r1.hsv_max: [8, 255, 255]
    r2.marker_type: colour_patch          # colour_patch | two_colour | aruco
    r2.hsv_min: [45, 120, 60]             # CHANGE (vt-colour --robot r2): green
    r2.hsv_max: [80, 255, 255]
    r3.marker_type: colour_patch          # colour_patch | two_colour | aruco
    r3.hsv_min: [100, 120, 60]            # CHANGE (vt-colour --robot r3): blue
    r3.hsv_max: [130, 255, 255]
    min_area_px: 20.0                     # CHANGE: about a third of a marker's area (px)
    max_area_px: 20000.0
    undistort: false                      # CHANGE if the lens distorts: then set both below
    camera_matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    publish_debug_image: false            # true to see the detections on debug_image

# Per robot: the reference it follows. Start them with
#   ros2 service call /rN/trajectory_node/start std_srvs/srv/Trigger
/r1/trajectory_node:
  ros__parameters:
    trajectory_file: /path/to/r1_trajectory.yaml   # CHANGE: a file with a `trajectory:`
                                                   # section (see config/soccer_r1.yaml)
    autostart: false
    start_delay: 1.0                      # s

/r2/trajectory_node:
  ros__parameters:
    trajectory_file: /path/to/r2_trajectory.yaml   # CHANGE: a file with a `trajectory:`
                                                   # section (see config/soccer_r2.yaml)
    autostart: false
    start_delay: 1.0                      # s

/r3/trajectory_node:
  ros__parameters:
    trajectory_file: /path/to/r3_trajectory.yaml   # CHANGE: a file with a `trajectory:`
                                                   # section (see config/soccer_r3.yaml)
    autostart: false
    start_delay: 1.0                      # s

# Per robot: the same controller tuning (rcl refuses YAML anchors, so it is written out;
# test/test_real_team_template.py keeps the copies equal).
/r1/controller_node:
  ros__parameters:
    # The camera captures at 30 fps: step on each marker_pose as it arrives, with Ts its frame
    # period. real_rig_template.yaml explains the tuning at another Ts.
    control_trigger: measurement          # a watchdog steps after 1.5 Ts without a frame
    sample_time: 0.0333333333             # s: CHANGE to 1 / your camera's framerate
    horizon: 15
    state_weight: [1.0, 0.1]
    input_weight: 0.000111111
    reference_model: [0.866239, 0.866239]
    measurement_variance: 3.0             # px^2: your detector's noise, measure it
    process_covariance: [0.0166667, 0.166667]
    initial_covariance: [0.05, 50.0]
    max_delay_steps: 60
    measurement_timeout: 0.5              # s
    coast_samples: 15
    max_linear_velocity: 0.3              # CHANGE: your robots' limits (m/s, rad/s, ...)
    max_angular_velocity: 3.0
    max_linear_acceleration: 0.8
    max_angular_acceleration: 10.0
    rejoin.distance: 30.0                 # px
    rejoin.interval: 1.0                  # s
    rejoin.policy: transition             # transition | pause
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0                # px
    max_heading_variance: 0.1             # rad^2

/r2/controller_node:
  ros__parameters:
    # The camera captures at 30 fps: step on each marker_pose as it arrives, with Ts its frame
    # period. real_rig_template.yaml explains the tuning at another Ts.
    control_trigger: measurement          # a watchdog steps after 1.5 Ts without a frame
    sample_time: 0.0333333333             # s: CHANGE to 1 / your camera's framerate
    horizon: 15
    state_weight: [1.0, 0.1]
    input_weight: 0.000111111
    reference_model: [0.866239, 0.866239]
    measurement_variance: 3.0             # px^2: your detector's noise, measure it
    process_covariance: [0.0166667, 0.166667]
    initial_covariance: [0.05, 50.0]
    max_delay_steps: 60
    measurement_timeout: 0.5              # s
    coast_samples: 15
    max_linear_velocity: 0.3              # CHANGE: your robots' limits (m/s, rad/s, ...)
    max_angular_velocity: 3.0
    max_linear_acceleration: 0.8
    max_angular_acceleration: 10.0
    rejoin.distance: 30.0                 # px
    rejoin.interval: 1.0                  # s
    rejoin.policy: transition             # transition | pause
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0                # px
    max_heading_variance: 0.1             # rad^2

/r3/controller_node:
  ros__parameters:
    # The camera captures at 30 fps: step on each marker_pose as it arrives, with Ts its frame
    # period. real_rig_template.yaml explains the tuning at another Ts.
    control_trigger: measurement          # a watchdog steps after 1.5 Ts without a frame
    sample_time: 0.0333333333             # s: CHANGE to 1 / your camera's framerate
    horizon: 15
    state_weight: [1.0, 0.1]
    input_weight: 0.000111111
    reference_model: [0.866239, 0.866239]
    measurement_variance: 3.0             # px^2: your detector's noise, measure it
    process_covariance: [0.0166667, 0.166667]
    initial_covariance: [0.05, 50.0]
    max_delay_steps: 60
    measurement_timeout: 0.5              # s
    coast_samples: 15
    max_linear_velocity: 0.3              # CHANGE: your robots' limits (m/s, rad/s, ...)
    max_angular_velocity: 3.0
    max_linear_acceleration: 0.8
    max_angular_acceleration: 10.0
    rejoin.distance: 30.0                 # px
    rejoin.interval: 1.0                  # s
    rejoin.policy: transition             # transition | pause
    rejoin.limit_fraction: 0.8
    max_consecutive_outliers: 3
    reanchor_residual: 8.0                # px
    max_heading_variance: 0.1             # rad^2
