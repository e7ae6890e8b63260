# Trajectory node: setpoint acceptance (ROS 2 parameter file format). The motion limits and
# the profile are in platform.yaml (trajectory.*).
/**:
  ros__parameters:
    setpoints:
      # A setpoint whose header stamp (its start time) lies further ahead of the graph's clock
      # than this is refused: typically a wall-clock stamp sent to a lockstep graph (s).
      max_schedule_ahead_s: 3600.0
      # Points along a planned move checked for reachability before it is accepted.
      path_check_points: 65
      # Setpoints that may wait in the schedule at once.
      max_queue: 256
    diagnostics_period_s: 1.0         # /diagnostics publishing period (s, wall clock)
