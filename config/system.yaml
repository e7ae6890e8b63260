# System-wide parameters shared by every node (ROS 2 parameter file format).
/**:
  ros__parameters:
    # Loop rate of the whole graph: trajectory, limb controllers and bridge tick at this rate.
    rate_hz: 1000.0
    core:
      # Per-tick computation (plants, kinematics, control laws): compiled (numba kernels,
      # smc_stewart/core/compiled, tested equal to the reference to a relative 1e-12) or
      # reference (the readable numpy classes of smc_stewart/core).
      implementation: compiled
