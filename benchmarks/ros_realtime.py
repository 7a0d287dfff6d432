"""The controller's command period at 25 Hz on the wall clock, over 10 s (goal: median within
2 ms of 40 ms).

Starts ``sim_node`` (real time) and ``controller`` in their own processes and listens to
``/snakebot/joint_commands`` from this one; the period is the time between two arrivals here, so
it includes the delivery jitter a robot driver would see.

Usage: python benchmarks/ros_realtime.py [--seconds S]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from snakebot_ros.ros.launching import (NodePair, PairLaunch, isolated_env,  # noqa: E402
                                        private_domain_id)


def main() -> None:
    """Measure and print the command period's statistics."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--genome', type=Path, default=REPO / 'genomes' / 'sidewinder.json')
    args = parser.parse_args()
    # This process's probe joins the nodes' private graph.
    os.environ.update(isolated_env(private_domain_id()))
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from snakebot_ros.topics import COMMANDS_TOPIC
    from snakebot_ros.ros.messages import TOPIC_QOS

    launch = PairLaunch(genome=str(args.genome), mode='realtime',
                        sim_arguments=('--duration', '0'))
    with tempfile.TemporaryDirectory() as tmp, NodePair(
            launch, env=dict(os.environ, ROS_LOG_DIR=tmp)):
        rclpy.init()
        node = Node('period_probe')
        arrivals: list[float] = []
        node.create_subscription(Float64MultiArray, COMMANDS_TOPIC,
                                 lambda _: arrivals.append(time.monotonic()), TOPIC_QOS)
        try:
            deadline = time.monotonic() + 60
            while len(arrivals) < 25 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            start = len(arrivals)
            end = time.monotonic() + args.seconds
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    periods_ms = 1000 * np.diff(arrivals[start:])
    if periods_ms.size < 2:
        raise SystemExit('no commands arrived')
    print(f'{periods_ms.size} command periods over {args.seconds:g} s: median '
          f'{np.median(periods_ms):.2f} ms, mean {periods_ms.mean():.2f} ms, 5-95 % '
          f'{np.percentile(periods_ms, 5):.2f}-{np.percentile(periods_ms, 95):.2f} ms, max '
          f'{periods_ms.max():.2f} ms (goal: median within 2 ms of 40 ms)')


if __name__ == '__main__':
    main()
