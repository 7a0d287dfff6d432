"""Analysis of recorded trials and evolutionary runs: figures, strategies, renders, reports.

A pipeline in the manner of a trace analysis: loading (a bag, a run folder, or a genome that is
simulated) turns into a :class:`~snakebot_ros.sim.trial.Trace`; :mod:`.metrics` computes the
numbers from it; :mod:`.figures` and :mod:`.render` draw it; :mod:`.strategies` classifies
best-of-run genomes; :mod:`.report` writes one Markdown page. The command layer is
:mod:`snakebot_ros.cli.analyze`. :mod:`.validation` is the trial worker of the model-validation
studies (``studies/``). Nothing here imports ``rclpy``.
"""
