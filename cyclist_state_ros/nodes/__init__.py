"""Thin rclpy nodes wiring topics and parameters to cyclist_state_ros.core."""
