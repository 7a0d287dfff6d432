"""Do an evolved bot's range finders ever fire? A sensor that never fires holds "nothing"
(``analyze --sensor-firing``).

SPEC 2 fires segment i's sensor when the actual angle of joint max(i, 1)'s horizontal (lifting)
actuator rises through the genome's ``threshold_deg``. A gait whose lifting joints never reach
that angle never fires its sensors: its ``lrf`` terminal reads 0 all trial, however its trees
use it, and holding ``lrf`` at 0 changes nothing. For each genome this replays its trial in the
nominal world (full trace) and reports whether its trees use ``lrf``, its firing angle, the
range its trigger joints' lifting angles span, how many of the 15 sensors fired at least once,
and the share of segment-periods with a reading held (``lrf`` > 0; rays are cast only as far
as the genome's range). The result is ``sensor_firing.md`` and ``sensor_firing.json``.
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from snakebot_ros.config import TrialConfig
from snakebot_ros.files import write_report
from snakebot_ros.genome import Genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.sensing.lrf import trigger_joint_index
from snakebot_ros.sim.trial import run_trial, scored_by

TABLE_FILE = 'sensor_firing.md'
JSON_FILE = 'sensor_firing.json'


def firing(path: str, genome: Genome, trial: TrialConfig) -> dict[str, Any]:
    """The sensor activity of one genome's trial (``path``: where the genome was read)."""
    result = run_trial(genome, trial)
    trace = result.trace
    assert trace is not None
    n = trace.held_lrf.shape[1]
    lifting = trace.joint_angles[:, :trial.robot.n_joints][:, trigger_joint_index(n)]
    held = trace.held_lrf
    return {
        'genome': path, 'fitness': result.fitness,
        **({} if trial.fitness_reading == 'displacement'
           else {'fitness_reading': trial.fitness_reading}),
        'uses_lrf': bool(uses(genome.horizontal, 'lrf') or uses(genome.vertical, 'lrf')),
        'threshold_deg': genome.lrf.threshold_deg, 'range_cm': genome.lrf.range_cm,
        'lifting_deg': [math.degrees(float(lifting.min())), math.degrees(float(lifting.max()))],
        'sensors_fired': int(trace.fired.any(axis=0).sum()), 'sensors': n,
        'held_share': float(np.isfinite(held).mean()),
    }


def sensor_firing(genomes: Sequence[tuple[str, Genome]], trial: TrialConfig, *,
                  duration_s: float, workers: int | None, out: Path,
                  command: str, fitness_reading: str | None = None) -> list[str]:
    """Each genome's sensor activity in ``trial`` (``genomes``: where each was read, and the
    genome), on ``workers`` processes, its fitness by ``fitness_reading`` or else by its own
    recorded reading; the table and its data written into ``out``. Returns the table's
    lines."""
    with ProcessPoolExecutor(workers or os.cpu_count() or 1) as pool:
        rows = list(pool.map(firing, [path for path, _ in genomes],
                             [genome for _, genome in genomes],
                             [scored_by(trial, genome, fitness_reading)
                              for _, genome in genomes]))
    engine = trial.physics.engine
    silent = [r for r in rows if r['sensors_fired'] == 0]
    lines = [f'Sensor activity in the nominal {trial.scene} ({engine}, {duration_s:g} s): '
             f'{len(silent)} of {len(rows)} genomes never fire a sensor.', '',
             '| genome | fitness | trees use `lrf` | firing angle (deg) | lifting angles of the '
             'trigger joints (deg) | sensors fired | share held |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    lines += [f'| `{r["genome"]}` | {r["fitness"]:.1f} | {"yes" if r["uses_lrf"] else "no"} | '
              f'{r["threshold_deg"]:.1f} | {r["lifting_deg"][0]:.1f} to {r["lifting_deg"][1]:.1f}'
              f' | {r["sensors_fired"]} of {r["sensors"]} | {r["held_share"]:.2f} |'
              for r in rows]
    out.mkdir(parents=True, exist_ok=True)
    write_report(out, TABLE_FILE, lines, JSON_FILE, {
        'command': command, 'engine': engine, 'scene': trial.scene, 'duration_s': duration_s,
        'genomes': rows})
    return lines
