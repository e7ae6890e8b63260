# System-wide parameters shared by every node (ROS 2 parameter file format).
/**:
  ros__parameters:
    # Loop rate of the whole graph: trajectory, limb controllers and bridge tick at this rate.
    rate_hz: 1000.0
