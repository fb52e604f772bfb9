"""cyclist_state_ros: cyclist wheel detection, ellipse fitting and collision prediction for ROS 2."""

__version__ = '0.1.0'
