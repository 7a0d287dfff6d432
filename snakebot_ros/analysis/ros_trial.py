"""One trial through the ROS nodes in real time, run as processes: ``sim_node`` and
``controller`` on a private ROS domain, the sim starting when the controller first answers.

The analysis layer never imports rclpy; it starts the node executables and reads the summary the
sim writes, as a user would.
"""
from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class RosConditions:
    """What the real-time ROS loop adds to a world."""

    latency_ms: float = 20.0
    """Delay of every published state and scan. Milliseconds."""
    drop_rate: float = 0.02
    """Share of published states and scans lost."""


def realtime_trial(genome_path: Path, *, engine: str, scene: str, duration_s: float,
                   world_seed: int | None, perturbation_set: str,
                   conditions: RosConditions, timeout_s: float = 180.0) -> dict[str, Any]:
    """The sim's summary of one real-time trial of the genome file through the two nodes."""
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / 'summary.json'
        env = dict(os.environ, ROS_LOG_DIR=tmp, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(random.SystemRandom().randint(120, 220)))
        sim_args = ['--genome', str(genome_path), '--engine', engine, '--scene', scene,
                    '--duration', str(duration_s), '--mode', 'realtime', '--start-on-command',
                    '--exit-when-done', '--summary', str(summary),
                    '--latency-ms', str(conditions.latency_ms),
                    '--drop-rate', str(conditions.drop_rate), '--perturb-set', perturbation_set]
        if world_seed is not None:
            sim_args += ['--world', str(world_seed)]
        quiet = {'env': env, 'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL}
        sim = subprocess.Popen([sys.executable, '-m', 'snakebot_ros.ros.sim_node', *sim_args],
                               **quiet)  # type: ignore[call-overload]
        controller = subprocess.Popen([sys.executable, '-m',
                                       'snakebot_ros.ros.controller_node', '--genome',
                                       str(genome_path)], **quiet)  # type: ignore[call-overload]
        try:
            sim.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            sim.kill()
        finally:
            controller.terminate()
            try:
                controller.wait(timeout=30)
            except subprocess.TimeoutExpired:
                controller.kill()
        if not summary.exists():
            raise RuntimeError(f'the real-time ROS trial of {genome_path} did not finish '
                               f'within {timeout_s:g} s')
        result: dict[str, Any] = json.loads(summary.read_text(encoding='utf-8'))
        return result
