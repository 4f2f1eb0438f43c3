# Reference of robot r1 (red disc) on the soccer rig (config/soccer_rig_3.yaml): one
# counter-clockwise lap of the floor circle of radius 0.75 m about (0.0, 0.9) m, starting at
# -90 deg on it (nearest the camera). r2 and r3 run the same lap 120 and 240 deg further on, so at
# every instant the three robots form an equilateral triangle of side sqrt(3) * 0.75 m = 1.30 m:
# the references never come closer than that (test/test_soccer_rig_config.py checks it).
# Units: m, rad, s on the floor (x right in the image, y away from the camera); speed m/s,
# angular_speed rad/s. A waypoint every quarter lap (5 s): speed = 0.75 m * pi/10 rad/s.

trajectory:
  frame: world              # metres on the floor, seen through the rig's homography (eq 61)
  order: 5
  waypoints:
    - {position: [0.000000, 0.150000], heading: 0.000000, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [0.750000, 0.900000], heading: 1.570796, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [0.000000, 1.650000], heading: 3.141593, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [-0.750000, 0.900000], heading: 4.712389, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [0.000000, 0.150000], heading: 6.283185, speed: 0.235619,
       angular_speed: 0.314159}
  segment_durations: [5.0, 5.0, 5.0, 5.0]   # s: 20 s, the same for every robot
