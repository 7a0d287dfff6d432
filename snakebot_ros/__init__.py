"""snakebot_ros: co-evolved active sensing and sidewinding gaits of a simulated Snakebot on ROS 2.

Only ``snakebot_ros.ros`` imports rclpy; everything else runs without a ROS installation.
"""

__version__ = '0.1.0'
