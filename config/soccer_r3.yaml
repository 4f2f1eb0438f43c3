# Reference of robot r3 (blue disc) on the soccer rig (config/soccer_rig_3.yaml): one
# counter-clockwise lap of the floor circle of radius 0.75 m about (0.0, 0.9) m, starting at
# 150 deg on it (left, far side). r1 and r2 run the same lap 120 and 240 deg further on, so at
# every instant the three robots form an equilateral triangle of side sqrt(3) * 0.75 m = 1.30 m:
# the references never come closer than that (test/test_soccer_rig_config.py checks it).
# Units: m, rad, s on the floor (x right in the image, y away from the camera); speed m/s,
# angular_speed rad/s. A waypoint every quarter lap (5 s): speed = 0.75 m * pi/10 rad/s.

trajectory:
  frame: world              # metres on the floor, seen through the rig's homography (eq 61)
  order: 5
  waypoints:
    - {position: [-0.649519, 1.275000], heading: 4.188790, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [-0.375000, 0.250481], heading: 5.759587, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [0.649519, 0.525000], heading: 7.330383, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [0.375000, 1.549519], heading: 8.901179, speed: 0.235619,
       angular_speed: 0.314159}
    - {position: [-0.649519, 1.275000], heading: 10.471976, speed: 0.235619,
       angular_speed: 0.314159}
  segment_durations: [5.0, 5.0, 5.0, 5.0]   # s: 20 s, the same for every robot
