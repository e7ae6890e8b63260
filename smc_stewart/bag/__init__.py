"""rosbag2-compatible MCAP recording, reading, replay and plots."""
