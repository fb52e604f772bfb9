"""ROS-free algorithms. Nothing in this package imports rclpy or message modules."""
