"""Rate-limited commands: the limiter, the trial and the controller send the same floats, and
the limit is what makes the two engines agree on a wave that asks more than the servos give."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution.config import resolve
from snakebot_ros.evolution.operators import genome_key, initial_population
from snakebot_ros.genome import Genome, LrfGenes, load_genome
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.sim.controllers import Observation
from snakebot_ros.sim.rate_limit import RateLimiter
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES

PERIOD_S = 0.04


def test_the_limiter_moves_at_most_the_rate_and_then_reaches_the_target() -> None:
    limiter = RateLimiter(2, 50.0)
    step = math.radians(50.0) * PERIOD_S
    target = np.array([0.5, -0.01])
    sent = [limiter.limit(target, PERIOD_S) for _ in range(20)]
    assert sent[0] == pytest.approx([step, -0.01])
    assert np.all(np.abs(np.diff(sent, axis=0)) <= step + 1e-15)
    assert sent[-1] == pytest.approx(target)
    limiter.reset()
    assert limiter.limit(target, PERIOD_S) == pytest.approx(sent[0])
    with pytest.raises(ValueError, match='max_rate_deg_s'):
        RateLimiter(2, 0.0)


def _rated(genome: Genome, rate: float) -> Genome:
    return dataclasses.replace(genome, max_rate_deg_s=rate)


def test_a_rated_trial_sends_rate_limited_commands_and_the_controller_sends_the_same() -> None:
    sidewinder = load_genome(GENOMES / 'sidewinder.json')
    config = TrialConfig(scene='open', periods=60)
    free = run_trial(sidewinder, config)
    rated = run_trial(_rated(sidewinder, 30.0), config)
    assert free.trace is not None and rated.trace is not None
    step = math.radians(30.0) * PERIOD_S
    moves = np.abs(np.diff(np.vstack([np.zeros(28), rated.trace.commands]), axis=0))
    assert moves.max() <= step + 1e-12
    assert moves.max() == pytest.approx(step)  # the limit binds on this gait
    assert np.abs(free.trace.commands - rated.trace.commands).max() > 0.05
    # The ROS controller's core, fed the trial's readings and angles, sends those commands.
    core = GenomeController(_rated(sidewinder, 30.0), config)
    for k in range(config.periods):
        command = core.command(k, rated.trace.raw_lrf[k], rated.trace.joint_angles[k])
        np.testing.assert_array_equal(command, rated.trace.commands[k])
    # In real time, the limit applies over the time that passed since the last command.
    core.reset()
    first = core.command_at(0.0, rated.trace.raw_lrf[0], rated.trace.joint_angles[0])
    np.testing.assert_array_equal(first, rated.trace.commands[0])
    later = core.command_at(0.2, rated.trace.raw_lrf[1], rated.trace.joint_angles[1])
    assert np.abs(later - first).max() <= 5 * step + 1e-12
    assert np.abs(later - first).max() > 1.5 * step
    # The controller seam, as the ROS node steps it in real time, sends the same floats.
    seam = GenomeController(_rated(sidewinder, 30.0), config)
    for k, time_s in ((0, 0.0), (5, 0.2)):
        obs = Observation(k=k, time_s=time_s, joint_angles=rated.trace.joint_angles[min(k, 1)],
                          raw_lrf=rated.trace.raw_lrf[min(k, 1)])
        np.testing.assert_array_equal(seam.step(obs), first if k == 0 else later)


def _fast_wave(rate: float | None) -> Genome:
    """A sidewinder asking 275 deg/s, 2.75 times the servos' top speed."""
    phase = '(+ (* 6.0 time) (* 0.6 segment_id))'
    return Genome(LrfGenes(0.0, 30.0, 0.0),
                  parse(f'(* -0.8 (cos {phase}))', field='horizontal', allow_adf=False),
                  parse(f'(* 0.8 (sin {phase}))', field='vertical', allow_adf=True),
                  max_rate_deg_s=rate)


def test_rate_limited_below_the_top_speed_the_two_engines_agree() -> None:
    # Measured over a sweep in studies/engine_speed_sweep.py --max-rate 60: within 0.87 to
    # 1.10 for every wave, where without the limit this one differs by a factor of four.
    def distances(rate: float | None) -> tuple[float, float]:
        return tuple(run_trial(_fast_wave(rate), TrialConfig(
            scene='open', physics=PhysicsConfig(engine=engine)), full_trace=False).distance_cm
            for engine in ('pybullet', 'mujoco'))  # type: ignore[return-value]

    pybullet, mujoco = distances(None)
    assert mujoco / pybullet < 0.5
    pybullet, mujoco = distances(60.0)
    assert pybullet > 200.0
    assert 0.85 < mujoco / pybullet < 1.15


def test_evolution_stamps_the_rate_on_generation_zero() -> None:
    config = resolve('quick', population=12, max_rate=60.0)
    population = initial_population(np.random.default_rng(1), config)
    assert {genome.max_rate_deg_s for genome in population} == {60.0}
    free = initial_population(np.random.default_rng(1), resolve('quick', population=12))
    assert {genome.max_rate_deg_s for genome in free} == {None}
    # The same trees with and without a limit are different genomes to the trial cache.
    assert genome_key(population[0]) != genome_key(free[0])
    assert genome_key(dataclasses.replace(population[0], max_rate_deg_s=None)) == \
        genome_key(free[0])


def test_experiments_recorded_before_the_limit_resume_without_it(tmp_path: Path) -> None:
    # A committed experiment of the improved preset from before the preset had the limit, the
    # model set and wave seeds: resuming it keeps what it was made with.
    from snakebot_ros.evolution.run import OPTION_NAMES, RunState, plan_experiment
    old = Path(__file__).resolve().parents[1] / 'results' / 'evolution' / 'improved_small'
    record = (old / 'experiment.json').read_text(encoding='utf-8')
    assert 'max_rate' not in record and '"improved"' in record
    # Its record, with a checkpoint to resume from (checkpoints of finished small experiments
    # are not kept in git).
    copy = tmp_path / 'improved_small'
    (copy / 'run_00').mkdir(parents=True)
    (copy / 'experiment.json').write_text(record, encoding='utf-8')
    seed = json.loads(record)['config']['seed']
    sidewinder = dataclasses.replace(load_genome(GENOMES / 'sidewinder.json'), fitness=1.0)
    state = RunState(run=0, seed=seed, generation=0, population=(sidewinder,),
                     best=sidewinder, best_generation=0, improved=0, rows=())
    (copy / 'run_00' / 'checkpoint.json').write_text(json.dumps(state.to_dict()),
                                                     encoding='utf-8')
    experiment = plan_experiment(copy, dict.fromkeys(OPTION_NAMES), resume=True)
    assert experiment.config.max_rate_deg_s == 0.0
    assert experiment.config.perturbation_set == 'default'
    assert experiment.config.operators.wave_seeds == 0.0
    # Today's preset has all three.
    new = resolve('improved')
    assert new.max_rate_deg_s == 60.0 and new.perturbation_set == 'model'
    assert new.operators.wave_seeds == 0.25
