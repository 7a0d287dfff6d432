"""The ROS 2 node layer: ``sim_node`` and ``controller``, the only modules that import rclpy.

``interface`` (topic and joint names, message checks) and ``core`` (the sim's and the
controller's per-period work) are plain Python, so the bag code and the tests use them without a
ROS graph; ``messages``, ``sim_node`` and ``controller_node`` hold everything rclpy touches.
"""
