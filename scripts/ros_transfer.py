"""A genome through ROS in real time, with latency, lost messages and a perturbed world, against
the same world in lockstep (the realistic ROS loop).

Runs ``sim_node`` + ``controller`` twice in their own processes on a private ROS domain: once in
lockstep on sim time (which is the offline trial in that world, bit for bit), once in real time
on the wall clock with ``--latency-ms`` on every state and scan and ``--drop-rate`` of them
lost. Prints both fitnesses and their ratio, and writes them as JSON with ``--out``.

    .venv/bin/python scripts/ros_transfer.py --genome G.json [--engine mujoco] [--world 1000]
        [--latency-ms 20] [--drop-rate 0.02] [--seconds 20] [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from snakebot_ros.ros.launching import (NodePair, PairLaunch, isolated_env,  # noqa: E402
                                        private_domain_id)


def main() -> int:
    """Run both loops and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--genome', type=Path, required=True)
    parser.add_argument('--engine', default='mujoco')
    parser.add_argument('--scene', default='corridor')
    parser.add_argument('--world', type=int, default=1000)
    parser.add_argument('--latency-ms', type=float, default=20.0)
    parser.add_argument('--drop-rate', type=float, default=0.02)
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--out', type=Path, default=None)
    args = parser.parse_args()
    if not args.genome.is_file():
        print(f'ros_transfer: error: {args.genome}: no such genome file', file=sys.stderr)
        return 2
    # This process's probe joins the nodes' private graph.
    os.environ.update(isolated_env(private_domain_id()))
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from snakebot_ros.ros.messages import TOPIC_QOS
    from snakebot_ros.topics import COMMANDS_TOPIC, RESET_SERVICE

    results: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_LOG_DIR=tmp)
        rclpy.init()
        node = Node('ros_transfer_probe')
        commands: list[float] = []
        node.create_subscription(Float64MultiArray, COMMANDS_TOPIC,
                                 lambda _: commands.append(time.monotonic()), TOPIC_QOS)
        try:
            for mode in ('lockstep', 'realtime'):
                summary = Path(tmp) / f'{mode}.json'
                extra = ([] if mode == 'lockstep' else
                         ['--latency-ms', str(args.latency_ms), '--drop-rate',
                          str(args.drop_rate)])
                launch = PairLaunch(genome=str(args.genome), engine=args.engine,
                                    scene=args.scene, mode=mode, world=str(args.world),
                                    sim_arguments=('--duration', str(args.seconds), '--summary',
                                                   str(summary), '--markers-hz', '0', *extra))
                with NodePair(launch, env=env):
                    commands.clear()
                    deadline = time.monotonic() + 120
                    while len(commands) < 10 and time.monotonic() < deadline:
                        rclpy.spin_once(node, timeout_sec=0.05)
                    if len(commands) < 10:
                        raise SystemExit(f'{mode}: no commands came within 120 s')
                    # The trial that counts starts now that both nodes talk: a fresh one.
                    client = node.create_client(Trigger, RESET_SERVICE)
                    client.wait_for_service(timeout_sec=30)
                    future = client.call_async(Trigger.Request())
                    rclpy.spin_until_future_complete(node, future, timeout_sec=30)
                    summary.unlink(missing_ok=True)
                    deadline = time.monotonic() + 10 * args.seconds + 60
                    while not summary.exists() and time.monotonic() < deadline:
                        rclpy.spin_once(node, timeout_sec=0.1)
                    if not summary.exists():
                        raise SystemExit(f'{mode}: the trial did not end')
                    time.sleep(0.2)
                    results[mode] = json.loads(summary.read_text())
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    lock, real = (float(results[m]['fitness']) for m in ('lockstep', 'realtime'))  # type: ignore[arg-type]
    ratio = real / lock if lock else float('nan')
    report = {'genome': str(args.genome), 'engine': args.engine, 'scene': args.scene,
              'world': args.world, 'latency_ms': args.latency_ms, 'drop_rate': args.drop_rate,
              'lockstep_fitness': lock, 'realtime_fitness': real, 'ratio': ratio,
              'lockstep': results['lockstep'], 'realtime': results['realtime']}
    print(f'{args.genome} on {args.engine}, world {args.world}: lockstep {lock:.2f}, real time '
          f'with {args.latency_ms:g} ms latency and {100 * args.drop_rate:g} % lost '
          f'{real:.2f} (ratio {ratio:.3f})')
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
