"""The ROS 2 node layer: ``sim_node``, ``controller``, ``evolver_node``; only it imports rclpy.

The topic contract the nodes share with the bags and the analysis lives below this layer, in
:mod:`snakebot_ros.topics`. ``core`` (the sim's and the controller's per-period work) is plain
Python, testable without a ROS graph; ``messages``, ``spinning`` and the node modules hold
everything rclpy touches.
"""
