"""The ROS 2 node layer: ``sim_node``, ``controller``, ``evolver_node``; only it imports rclpy.

The topic contract the nodes share with the bags and the analysis lives below this layer, in
:mod:`snakebot_ros.topics`. The nodes wrap the two halves of the offline trial's period loop,
:class:`snakebot_ros.sim.world.SimWorld` and :class:`snakebot_ros.sim.controller.GenomeController`;
``messages``, ``spinning`` and the node modules hold everything rclpy touches.
"""
