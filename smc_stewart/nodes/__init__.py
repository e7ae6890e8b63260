"""Thin rclpy shells around core objects: parameters, topics and timing."""
