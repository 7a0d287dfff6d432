"""Co-evolution of the LRF chromosome and the two gait trees (SPEC section 6), and CMA-ES over a
parametric gait family, as two methods of one evolver.

``config`` holds the experiment settings and presets, ``operators`` the seeded genetic
operators, ``families`` the parametric gait families, ``cmaes`` the CMA-ES method,
``executors`` the parallel trial runners, ``run`` the generational loop with its checkpoints
and the run folders of both methods, ``stats`` the files a run writes, and ``progress`` what
the user sees meanwhile.
"""
from snakebot_ros.evolution.config import PRESETS, ConfigError, EvolutionConfig, OperatorConfig
from snakebot_ros.evolution.executors import (
                                              Executor,
                                              ExecutorError,
                                              ProcessExecutor,
                                              RayExecutor,
                                              TrialOutcome,
                                              make_executor,
)
from snakebot_ros.evolution.run import plan_experiment, run_evolution, run_experiment

__all__ = [
    'PRESETS', 'ConfigError', 'EvolutionConfig', 'Executor', 'ExecutorError', 'OperatorConfig',
    'ProcessExecutor', 'RayExecutor', 'TrialOutcome', 'make_executor', 'plan_experiment',
    'run_evolution', 'run_experiment',
]
