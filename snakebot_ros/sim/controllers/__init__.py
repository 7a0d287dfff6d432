"""Controller kinds behind one seam (SPEC 10): ``base`` (what a controller sees and returns, and
reading a controller file of any kind), ``genome`` (a GP genome, SPEC 3) and ``steered`` (a
sidewinding gait steered by the wall estimator)."""
from snakebot_ros.sim.controllers.base import (KINDS, READS, Controller, Observation,
                                               controller_from_dict, controller_kind,
                                               load_controller, make_controller,
                                               read_controller)

__all__ = ['KINDS', 'READS', 'Controller', 'Observation', 'controller_from_dict',
           'controller_kind', 'load_controller', 'make_controller', 'read_controller']
