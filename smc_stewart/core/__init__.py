"""Pure numpy core: geometry, kinematics, trajectories, plants and control laws (no rclpy)."""
