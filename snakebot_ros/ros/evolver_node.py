"""The evolver as a ROS node: the evolution of ``evolver``, watched on the ROS graph.

Same options, same experiment directory, same :func:`run_experiment` as the ``evolver`` command.
After every generation it publishes the generation's statistics on
``/snakebot/evolution/stats`` as a ``diagnostic_msgs/DiagnosticArray`` (a standard type that rqt's
runtime monitor and any ROS tool can show: one status per run, its values named like the columns
of ``generations.csv``), and records the generation's best trial as a rosbag2 bag in
``OUT/run_XX/bags/gen_XXX`` (the four live topics, the trial's steps and summary, and the
generation's statistics as ``snakebot_ros/msg/GenerationStats``). With ``--foxglove [PORT]``
it also plays each generation's best trial in 3-D to a Foxglove client, in real time beside the
evolution (:class:`snakebot_ros.foxglove_view.TrialReplays`).

Run it as ``python -m snakebot_ros.ros.evolver_node --out DIR [evolver options]``.
"""
from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from snakebot_ros.bags import GenerationRecord, write_trial_bag
from snakebot_ros.cli.common import UsageError, check_port, run_cli
from snakebot_ros.cli.evolver import build_parser, plan_from_args
from snakebot_ros.evolution.config import EvolutionConfig
from snakebot_ros.evolution.progress import PlainProgress
from snakebot_ros.evolution.run import Progress, run_directory, run_experiment
from snakebot_ros.genome import load_genome
from snakebot_ros.ros import messages
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.trial import run_trial
from snakebot_ros.topics import FOXGLOVE_PORT, NAMESPACE

PROG = 'evolver_node'
STATS_TOPIC = f'{NAMESPACE}/evolution/stats'
"""diagnostic_msgs/DiagnosticArray, one per generation."""
STATS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Latched: a monitor that subscribes late (transient local) still gets every generation of the
experiment so far, up to 1000 (the paper's 20 runs of at most 41 generations fit)."""
STATS_FIELDS = ('generation', 'best', 'mean', 'median', 'best_size', 'evaluations', 'seconds',
                'blew_up', 'failed')


def stats_message(run: int, seed: int, stats: Any, stop: str, time_ns: int) -> DiagnosticArray:
    """A generation's statistics as a DiagnosticArray with one status for the run."""
    status = DiagnosticStatus(
        level=DiagnosticStatus.OK, name=f'snakebot_ros evolution: run {run:02d}',
        hardware_id=f'seed {seed}',
        message=f'generation {stats.generation}: best {stats.best:.2f}'
                + (f' (run ends: {stop})' if stop else ''))
    values = [('run', str(run)), ('seed', str(seed)), ('stop', stop)]
    values += [(name, str(getattr(stats, name))) for name in STATS_FIELDS]
    status.values = [KeyValue(key=key, value=value) for key, value in values]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = messages.time_msg(time_ns)
    return msg


class GenerationReporter:
    """Progress that also publishes each generation and records its best trial in a bag;
    ``announce`` says once a run where its bags go."""

    def __init__(self, node: Node, out: Path, config: EvolutionConfig, inner: Progress, *,
                 bags: bool, replays: Any = None,
                 announce: Callable[[str], None] | None = None) -> None:
        self._node = node
        self._out = out
        self._config = config
        self._inner = inner
        self._bags = bags
        self._announce = announce or (lambda text: print(text, file=sys.stderr, flush=True))
        self._announced: set[int] = set()
        """The runs whose bags' folder was named."""
        self._replays = replays
        """``--foxglove``: a :class:`snakebot_ros.foxglove_view.TrialReplays`, or None."""
        self._pub = node.create_publisher(DiagnosticArray, STATS_TOPIC, STATS_QOS)

    def generation_started(self, run: int, generation: int, trials: int,
                           known: Sequence[float], trials_after: int) -> None:
        """Pass on."""
        self._inner.generation_started(run, generation, trials, known, trials_after)

    def trial_done(self, outcome: Any) -> None:
        """Pass on."""
        self._inner.trial_done(outcome)

    def generation_done(self, run: int, stats: Any, stop: str) -> None:
        """Publish the statistics, then record the generation's best trial."""
        self._inner.generation_done(run, stats, stop)
        seed = self._config.run_seed(run)
        self._pub.publish(stats_message(run, seed, stats, stop, time.time_ns()))
        if self._bags or self._replays is not None:
            self._record(run, seed, stats, stop)
        if self._bags and run not in self._announced:
            self._announced.add(run)
            bags = run_directory(self._out, run) / 'bags'
            self._announce(f'run {run:02d}: the best trial of each generation is recorded as a '
                           f'bag in {bags}/gen_NNN (`analyze {bags}/gen_000` draws one)')

    def _record(self, run: int, seed: int, stats: Any, stop: str) -> None:
        directory = run_directory(self._out, run)
        bag = directory / 'bags' / f'gen_{stats.generation:03d}'
        # A resumed run redoes a generation a kill interrupted: trials are deterministic, so a
        # bag there already holds this trial.
        to_bag = self._bags and not bag.exists()
        if not to_bag and self._replays is None:
            return
        best = load_genome(directory / f'best_gen_{stats.generation:03d}.json',
                           max_range_cm=self._config.max_range_cm)
        # The best trial again (one more trial per generation), this time with its trace.
        result = run_trial(best, self._config.trial)
        if self._replays is not None and result.trace is not None:
            self._replays.submit(result.trace, best)
        if not to_bag:
            return
        if best.fitness is not None and result.fitness != best.fitness:
            self._node.get_logger().warning(
                f'run {run} generation {stats.generation}: the recorded trial scored '
                f'{result.fitness} where evolution had {best.fitness}')
        record = GenerationRecord.from_stats(stats, run=run, seed=seed, stop=stop,
                                             best_genome=best)
        write_trial_bag(bag, result, genome=best, config=self._config.trial,
                        generation=record)


def build_node_parser() -> argparse.ArgumentParser:
    """The ``evolver`` options plus the node's own."""
    parser = build_parser()
    parser.prog = PROG
    parser.add_argument('--no-bags', action='store_true',
                        help="do not record each generation's best trial as a bag")
    parser.add_argument('--foxglove', type=int, nargs='?', const=FOXGLOVE_PORT, default=None,
                        metavar='PORT', help="play each generation's best trial in 3-D, in "
                        'real time, to a Foxglove client of 127.0.0.1:PORT (default '
                        f'{FOXGLOVE_PORT}; 0: any free port); the newest waits while one plays')
    return parser


def _replays(port: int, config: EvolutionConfig) -> Any:
    """``--foxglove``: the replays' server, announced on stderr, or a :class:`UsageError`."""
    try:
        # Imported here: foxglove-sdk is needed only by those who watch.
        from snakebot_ros.foxglove_view import TrialReplays
    except ImportError as error:
        raise UsageError(f'--foxglove needs the foxglove-sdk package ({error})') from None
    trial = config.trial
    try:
        replays = TrialReplays(port, load_scene(trial.scene, length_m=trial.robot.length_m),
                               trial)
    except OSError as error:
        raise UsageError(f'--foxglove: {error}') from None
    print(f'{PROG}: Foxglove: open ws://127.0.0.1:{replays.stream.port}; the best trial of '
          'each generation plays there', file=sys.stderr, flush=True)
    return replays


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the experiment with the node publishing as it goes."""
    args_all = list(sys.argv if argv is None else [PROG, *argv])
    args = build_node_parser().parse_args(remove_ros_args(args=args_all)[1:])

    def body() -> int:
        if args.foxglove is not None:
            check_port('--foxglove', args.foxglove)  # before anything is planned or written
        experiment, executor = plan_from_args(args)
        logging.basicConfig(level=logging.WARNING, format=f'{PROG}: %(message)s')
        # Ctrl-C interrupts the evolution as it does the command (resumable, status 130).
        rclpy.init(args=args_all, signal_handler_options=SignalHandlerOptions.NO)
        node = Node('evolver')
        # The evolution runs in this thread; parameter and graph requests are served beside it.
        spinner = SingleThreadedExecutor()
        spinner.add_node(node)
        thread = threading.Thread(target=spinner.spin, daemon=True)
        thread.start()
        replays = (None if args.foxglove is None else
                   _replays(args.foxglove, experiment.config))
        lines = PlainProgress()
        reporter = GenerationReporter(node, args.out, experiment.config, lines,
                                      bags=not args.no_bags, replays=replays,
                                      announce=lambda text: lines.note(f'{PROG}: {text}'))
        try:
            summary = run_experiment(experiment, executor, progress=reporter,
                                     holdout_worlds=args.holdout,
                                     holdout_set=args.holdout_set,
                                     announce=lambda text: lines.note(f'{PROG}: {text}'))
        finally:
            if replays is not None:
                # The last best plays to the end, to a client that is there.
                replays.close(timeout_s=experiment.config.trial.duration_s + 10.0)
            executor.close()
            spinner.shutdown()
            thread.join(timeout=10)
            node.destroy_node()
            rclpy.try_shutdown()
        best = summary['best']
        print(f'{PROG}: best fitness {best["fitness"]:.2f} (run {best["run"]}, generation '
              f'{best["generation"]})', flush=True)
        return 0

    return run_cli(PROG, body)


if __name__ == '__main__':
    sys.exit(main())
