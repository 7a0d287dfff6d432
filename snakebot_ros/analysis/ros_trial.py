"""One trial through the ROS nodes, run as processes: ``sim_node`` and ``controller`` on a
private ROS domain, in real time (the sim starting when the controller first answers) or in
lockstep on sim time.

The analysis layer never imports rclpy; it starts the node executables and reads the summary the
sim writes, as a user would.
"""
from __future__ import annotations

import json
import subprocess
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
    """The sim's summary of one real-time trial of the controller file (a GP genome or a
    steered gait) through the two nodes, with ``conditions``' latency and losses."""
    return ros_trial(genome_path, engine=engine, scene=scene, duration_s=duration_s,
                     world_seed=world_seed, perturbation_set=perturbation_set,
                     conditions=conditions, timeout_s=timeout_s)


def lockstep_trial(genome_path: Path, *, engine: str, scene: str, duration_s: float,
                   world_seed: int | None, perturbation_set: str,
                   timeout_s: float = 180.0) -> dict[str, Any]:
    """The sim's summary of one lockstep trial of the controller file through the two nodes,
    on sim time: the offline trial's fitness, to the last digit."""
    return ros_trial(genome_path, engine=engine, scene=scene, duration_s=duration_s,
                     world_seed=world_seed, perturbation_set=perturbation_set,
                     conditions=None, timeout_s=timeout_s)


def ros_trial(genome_path: Path, *, engine: str, scene: str, duration_s: float,
              world_seed: int | None, perturbation_set: str,
              conditions: RosConditions | None, timeout_s: float = 180.0) -> dict[str, Any]:
    """The sim's summary of one trial of the controller file through the two nodes: in real
    time with ``conditions`` (the sim starting when the controller first answers), or in
    lockstep on sim time when ``conditions`` is None."""
    # The node layer's launcher: plain Python, imported here so that the analysis layer loads
    # nothing of the node layer until a ROS trial is asked for.
    from snakebot_ros.ros.launching import (NodePair, PairLaunch, isolated_env,
                                            private_domain_id)

    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / 'summary.json'
        arguments = ['--duration', str(duration_s), '--exit-when-done', '--summary',
                     str(summary), '--perturb-set', perturbation_set, '--markers-hz', '0']
        if conditions is not None:
            arguments += ['--start-on-command', '--latency-ms', str(conditions.latency_ms),
                          '--drop-rate', str(conditions.drop_rate)]
        launch = PairLaunch(
            genome=str(genome_path), engine=engine, scene=scene,
            mode='lockstep' if conditions is None else 'realtime',
            world='' if world_seed is None else str(world_seed),
            sim_arguments=tuple(arguments))
        with NodePair(launch, env=isolated_env(private_domain_id(), Path(tmp))) as pair:
            try:
                pair.wait_sim(timeout_s)
            except subprocess.TimeoutExpired:
                pass
        if not summary.exists():
            raise RuntimeError(f'the {launch.mode} ROS trial of {genome_path} did not finish '
                               f'within {timeout_s:g} s')
        result: dict[str, Any] = json.loads(summary.read_text(encoding='utf-8'))
        return result
