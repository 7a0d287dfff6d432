"""The GP genome's controller, under the name it has always been imported by.

It lives in :mod:`snakebot_ros.sim.controllers.genome`, beside the other controller kinds.
"""
from snakebot_ros.sim.controllers.genome import GenomeController

__all__ = ['GenomeController']
