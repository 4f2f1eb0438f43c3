"""
When controller_node steps (its ``control_trigger``), for the node and for the clock-time loop.

``timer`` steps every ``sample_time``; ``measurement`` steps on each frame as it arrives, on
the supervisor's frame-aligned grid (``TrackingSupervisor(aligned=True)``), with a watchdog
that steps on the prediction when frames stop coming.
"""

#: controller_node's ``control_trigger`` values: every sample, or on each frame.
CONTROL_TRIGGERS = ('timer', 'measurement')
#: Stepping on each frame, the watchdog steps on the prediction after this many sample times
#: without a frame (then coasting and the safety stops take over).
WATCHDOG_SAMPLES = 1.5
