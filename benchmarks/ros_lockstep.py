"""Wall time of one 20 s trial through ``sim_node`` + ``controller`` in lockstep against the
offline trial of the same genome (goal: at most 1.5 times), and what the 3-D views cost the
lockstep loop when on (goal: at most 10 %), measured in one run.

Ratios are printed from repeats that alternate the paths (so that other load on the machine
weighs on all alike):
- loop: the sim's own figure from its first step to its last (``wall_time_s`` of its summary),
  the controller started once the sim is up, against ``run_trial`` timed in-process: what each
  control period costs through ROS;
- process: from starting both nodes to the sim's exit, against an ``evaluate`` process from
  start to exit: what a user waits for, start-up and discovery included;
- views: the loop with the views off (``--markers-hz 0``) against the loop with the markers
  at 5 Hz (the default) and at 25 Hz, each with a subscriber taking them, with the Foxglove
  stream at 5 Hz with a WebSocket client subscribed to both channels (and no ROS subscriber),
  and with the Foxglove server up and no client (what ``--foxglove`` costs while nobody
  watches). Beside each wall-time ratio, the sim's CPU time in the loop (from the controller's
  start to the sim's exit) against the same with the views off, which the machine's other
  load moves much less, and the CPU time the taker (subscriber or client) spent meanwhile:
  on a machine of few cores the taker and the sim compete for them.

Usage: python benchmarks/ros_lockstep.py [--genome G.json] [--engine pybullet|mujoco]
       [--repeats N]

The figures go to stdout; a line per trial, with the time left, to stderr.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from snakebot_ros.config import ENGINES, PhysicsConfig, TrialConfig  # noqa: E402
from snakebot_ros.evolution.progress import Countdown  # noqa: E402
from snakebot_ros.genome import load_genome  # noqa: E402
from snakebot_ros.ros.launching import (NodePair, NodeProcess, PairLaunch,  # noqa: E402
                                        isolated_env, pair_lines, private_domain_id)
from snakebot_ros.sim.trial import run_trial  # noqa: E402

MARKER_COUNTER = """
import signal, sys, rclpy
# Ctrl-C ends it even when started in the background, where it would be ignored.
signal.signal(signal.SIGINT, signal.default_int_handler)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from visualization_msgs.msg import MarkerArray
from snakebot_ros.ros.messages import TOPIC_QOS
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node, count, seen = Node('marker_counter'), [0], []
# Raw: the bytes are not deserialised, so that the taker costs the machine little.
node.create_subscription(MarkerArray, '/snakebot/markers',
                         lambda msg: count.__setitem__(0, count[0] + 1), TOPIC_QOS, raw=True)
def look():
    if not seen and node.count_publishers('/snakebot/markers'):
        seen.append(True)
        open(sys.argv[1] + '.ready', 'w').close()  # the sim is there, and sees us
# The timer also wakes the executor, so that Ctrl-C (not rclpy's here) gets through.
node.create_timer(0.1, look)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
open(sys.argv[1], 'w').write(str(count[0]))
"""
"""A process that takes every MarkerArray, says when it sees the sim, and at Ctrl-C writes how
many it got (spinning, not polling, and writing once, so that it costs the machine little)."""
FOXGLOVE_COUNTER = """
import asyncio, json, signal, sys, websockets
count, stop = [0], asyncio.Event()
async def main():
    asyncio.get_running_loop().add_signal_handler(signal.SIGINT, stop.set)
    while not stop.is_set():
        try:
            async with websockets.connect(sys.argv[2], subprotocols=['foxglove.sdk.v1'],
                                          open_timeout=1) as ws:
                while not stop.is_set():
                    try:
                        message = await asyncio.wait_for(ws.recv(), 0.2)
                    except TimeoutError:
                        continue
                    if isinstance(message, bytes):
                        count[0] += 1
                    elif json.loads(message)['op'] == 'advertise':
                        channels = [c['id'] for c in json.loads(message)['channels']]
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': i, 'channelId': c} for i, c in enumerate(channels)]}))
                        open(sys.argv[1] + '.ready', 'w').close()
        except (OSError, websockets.exceptions.WebSocketException):
            await asyncio.sleep(0.1)
asyncio.run(main())
open(sys.argv[1], 'w').write(str(count[0]))
"""
"""A Foxglove WebSocket client that subscribes to every channel, counting messages, and says
when it has subscribed."""
VIEWS = {
    'as started': ('--markers-hz', '0'),
    'off': ('--markers-hz', '0'),
    'markers 5 Hz': ('--markers-hz', '5'),
    'markers 25 Hz': ('--markers-hz', '25'),
    'Foxglove 5 Hz': ('--markers-hz', '5'),
    'Foxglove, no client': ('--markers-hz', '5'),
}
"""Each run's views; with ``markers``, a ROS subscriber takes them; with ``Foxglove``, a
Foxglove server streams them, to a WebSocket client but with ``no client``."""
ROS_COST = 2.5
"""A trial through the nodes against the offline one (``run_trial`` and an ``evaluate``
process), start-up and discovery included: the weight of the time-left estimate."""


@dataclass(frozen=True)
class RosTrial:
    """What one lockstep trial through the nodes took."""

    loop_s: float
    """The sim's loop, first step to last (its summary's ``wall_time_s``). Seconds."""
    process_s: float
    """From starting the nodes to the sim's exit. Seconds."""
    summary: dict[str, object]
    received: int
    """Messages the taker got."""
    sim_cpu_s: float
    """The sim's CPU time from the controller's start to its exit. Seconds."""
    taker_cpu_s: float
    """The taker's CPU time over the same time (NaN without one). Seconds."""


def _cpu_s(pid: int) -> float:
    """A running process's CPU time so far (user and system, from ``/proc``). Seconds."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def ros_trial(genome: Path, engine: str, work: Path, domain_id: int, views: str) -> RosTrial:
    """One lockstep trial through the nodes, with the views of ``views`` and their taker
    (the CPU times of an ``as started`` trial are NaN). ``as started``: both nodes at once,
    as a user starts them (the process time is what the user waits for); otherwise the sim
    first, the controller once the sim (and the taker) are ready, and the process time
    includes that wait."""
    summary = work / f'summary_{time.monotonic_ns()}.json'
    counted = work / f'count_{time.monotonic_ns()}.txt'
    env = isolated_env(domain_id, work)
    extra = list(VIEWS[views])
    taker: NodeProcess | None = None
    if views.startswith('markers'):
        taker = NodeProcess('', [], env, command=[sys.executable, '-c', MARKER_COUNTER,
                                                  str(counted)])
    elif views.startswith('Foxglove'):
        port = _free_port()
        extra += ['--foxglove', str(port)]
        if not views.endswith('no client'):
            taker = NodeProcess('', [], env, command=[sys.executable, '-c', FOXGLOVE_COUNTER,
                                                      str(counted), f'ws://127.0.0.1:{port}'])
    sim_line, controller_line = pair_lines(PairLaunch(
        genome=str(genome), engine=engine, mode='lockstep',
        sim_arguments=('--duration', '20', '--summary', str(summary), '--exit-when-done',
                       *extra)))
    started = time.perf_counter()
    if views == 'as started':
        with NodePair(PairLaunch(genome=str(genome), engine=engine, mode='lockstep',
                                 sim_arguments=sim_line.arguments), env=env) as pair:
            if pair.wait_sim(300) != 0:
                raise SystemExit('sim_node failed')
            process_s = time.perf_counter() - started
        result = json.loads(summary.read_text())
        return RosTrial(float(result['wall_time_s']), process_s, result, 0, math.nan, math.nan)
    sim_log = work / f'sim_{time.monotonic_ns()}.log'
    nodes = [NodeProcess(sim_line.module, [], env, sim_log, command=sim_line.command())]
    try:
        # Every trial starts the same way: the controller (and with it the trial) only once
        # the sim is up and, with a taker, the two know of each other, so that every view is
        # drawn and no start-up work of the sim overlaps the loop.
        ready = [sim_log] + ([Path(f'{counted}.ready')] if taker is not None else [])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
                ' trial of ' in nodes[0].log() and all(path.exists() for path in ready)):
            time.sleep(0.05)
        time.sleep(0.5)
        sim_before = _cpu_s(nodes[0].process.pid)
        taker_before = _cpu_s(taker.process.pid) if taker is not None else math.nan
        children_before = _children_cpu_s()
        nodes.append(NodeProcess(controller_line.module, [], env,
                                 command=controller_line.command()))
        if nodes[0].wait(300) != 0:
            raise SystemExit('sim_node failed')
        process_s = time.perf_counter() - started
        # The sim is the only child reaped meanwhile: its CPU time over its whole life.
        sim_cpu_s = _children_cpu_s() - children_before - sim_before
        taker_cpu_s = (_cpu_s(taker.process.pid) - taker_before if taker is not None
                       else math.nan)
    finally:
        for node in reversed(nodes):
            node.stop()
        if taker is not None:
            taker.stop()
    received = int(counted.read_text()) if counted.exists() else 0
    result = json.loads(summary.read_text())
    return RosTrial(float(result['wall_time_s']), process_s, result, received, sim_cpu_s,
                    taker_cpu_s)


def offline_trial(genome: Path, engine: str) -> tuple[float, float, dict[str, object]]:
    """(run_trial seconds, evaluate process seconds, summary) of the same trial offline."""
    loaded = load_genome(genome)
    config = TrialConfig(physics=PhysicsConfig(engine=engine))
    started = time.perf_counter()
    result = run_trial(loaded, config)
    loop_s = time.perf_counter() - started
    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome',
                           str(genome), '--engine', engine, '--json'], capture_output=True,
                          text=True, check=True,
                          env=isolated_env(0, Path(tempfile.gettempdir())))
    process_s = time.perf_counter() - started
    assert json.loads(done.stdout)['fitness'] == result.summary()['fitness']
    return loop_s, process_s, result.summary()


def main() -> None:
    """Measure and print the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--genome', type=Path, default=REPO / 'genomes' / 'sidewinder.json')
    parser.add_argument('--engine', choices=ENGINES, default='pybullet')
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    domain_id = private_domain_id()
    offline: list[tuple[float, float, dict[str, object]]] = []
    ros: dict[str, list[RosTrial]] = {v: [] for v in VIEWS}
    order = list(VIEWS)
    print(f'ros_lockstep: {args.repeats} repeats of an offline trial and {len(VIEWS)} trials '
          f'through the nodes ({args.engine}, 20 s each); the time left follows each one',
          file=sys.stderr, flush=True)
    # A trial through the nodes also starts two processes and lets them discover each other.
    countdown = Countdown('ros_lockstep', [1.0, *[ROS_COST] * len(VIEWS)] * args.repeats)
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            offline.append(offline_trial(args.genome, args.engine))
            countdown.step(f'repeat {repeat + 1}: offline')
            # Each repeat starts with another view, so that none always follows the offline
            # trial.
            for views in order[repeat % len(order):] + order[:repeat % len(order)]:
                ros[views].append(ros_trial(args.genome, args.engine, Path(tmp), domain_id,
                                            views))
                countdown.step(f'repeat {repeat + 1}: through ROS, views {views}')
    fitness = offline[0][2]['fitness']
    same = all(r.summary['fitness'] == fitness for runs in ros.values() for r in runs)
    loop_off = statistics.median(o[0] for o in offline)
    proc_off = statistics.median(o[1] for o in offline)
    loop = {views: statistics.median(r.loop_s for r in runs) for views, runs in ros.items()}
    cpu = {views: statistics.median(r.sim_cpu_s for r in runs) for views, runs in ros.items()}
    proc_ros = statistics.median(r.process_s for r in ros['as started'])
    print(f'genome {args.genome.name}, engine {args.engine}, 500 periods (20 s), median of '
          f'{args.repeats}; fitness {fitness} offline, identical through ROS with every view: '
          f'{same}')
    print('views drawn (taken) per trial: ' + '; '.join(
        f'{views} ' + ', '.join(f'{r.summary["views_drawn"]} ({r.received})' for r in runs)
        for views, runs in ros.items() if views not in ('off', 'as started')))
    print(f'loop:    ROS lockstep {loop["off"]:.3f} s  offline run_trial {loop_off:.3f} s  '
          f'ratio {loop["off"] / loop_off:.2f}  ({1000 * (loop["off"] - loop_off) / 500:.2f} ms '
          'of ROS per period)')
    print(f'process: ROS lockstep {proc_ros:.3f} s  evaluate {proc_off:.3f} s  '
          f'ratio {proc_ros / proc_off:.2f}')
    for views in list(VIEWS)[2:]:
        taker = statistics.median(r.taker_cpu_s for r in ros[views])
        print(f'views:   {views:<19} {loop[views]:.3f} s against off {loop["off"]:.3f} s  '
              f'ratio {loop[views] / loop["off"]:.3f};  sim CPU {cpu[views]:.3f} s against '
              f'{cpu["off"]:.3f} s  ratio {cpu[views] / cpu["off"]:.3f}'
              + ('' if math.isnan(taker) else f';  taker CPU {taker:.3f} s'))


if __name__ == '__main__':
    main()
