"""The controller seam (SPEC 10): one loop runs either kind of controller file, a steered
gait's file is checked as a genome's is, and its controller is its gait moved by the feedback
on the wall estimate, reading only what a robot has."""
from __future__ import annotations

import copy
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution.families import gait_family
from snakebot_ros.genome import Genome, GenomeError, load_genome
from snakebot_ros.gp.tree import parse
from snakebot_ros.sim.controllers import (Observation, controller_kind, load_controller,
                                          read_controller)
from snakebot_ros.sim.controllers.steered import (SteeredController, SteeredGait,
                                                  load_steered, save_steered,
                                                  steered_from_dict)
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, REPO

GAIT = {'amp_h_head': 0.182915, 'amp_h_tail': 0.503556, 'amp_v_head': 0.89715,
        'amp_v_tail': 0.744298, 'omega': 4.722566, 'k': 0.504801, 'phi': 3.138359,
        'offset_h': -0.067095, 'offset_v': -0.091489}
"""The steering study's plateau gait (tag ``steering-study``), searched with the estimator."""
STEERED: dict[str, Any] = {
    'format': 'snakebot-steered/1',
    'gait': {'family': 'open', **GAIT},
    'lrf': {'orientation_deg': 0.0, 'range_cm': 69.0, 'threshold_deg': 0.0,
            'sampling': 'every_period'},
    'imu': {'segment': 7},
    'estimator': {'memory_periods': 5, 'width_l': 0.9, 'speed_m_s': 0.2},
    'feedback': {'k_e': -2.249789, 'k_psi': -0.712707},
    'levers': {'taper': -0.003019, 'arc': 0.094874, 'lift_taper': 0.204783,
               'phase': 0.004564},
}
SHORT = TrialConfig(periods=60, physics=PhysicsConfig(engine='mujoco'))


def _steered(**changes: Any) -> SteeredGait:
    data = copy.deepcopy(STEERED)
    data.update(changes)
    return steered_from_dict(data)


def test_a_file_names_its_kind_and_each_reader_reads_it(tmp_path: Path) -> None:
    genome = read_controller(GENOMES / 'sidewinder.json')
    assert isinstance(genome, Genome)
    path = tmp_path / 'steered.json'
    save_steered(_steered(fitness=12.5, provenance={'origin': 'test'}), path)
    steered = read_controller(path)
    assert isinstance(steered, SteeredGait) and steered == load_steered(path)
    assert steered.fitness == 12.5 and steered.lever('arc') == pytest.approx(0.094874)
    assert read_controller(json.loads(path.read_text())) == steered
    assert load_controller(path, SHORT).kind == 'steered'
    assert load_controller(GENOMES / 'sidewinder.json', SHORT).kind == 'genome'
    with pytest.raises(GenomeError, match="format: unknown controller kind 'snakebot-x/1'"):
        controller_kind({'format': 'snakebot-x/1'}, 'mine.json')


@pytest.mark.parametrize('change, field', [
    ({'gait': {**STEERED['gait'], 'omega': 9.0}}, 'gait.omega: must be in'),
    ({'gait': {**STEERED['gait'], 'family': 'sensing'}}, 'gait.family'),
    ({'gait': {**STEERED['gait'], 'wobble': 1.0}}, 'gait.wobble: unknown field'),
    ({'gait': {'family': 'open'}}, 'gait.amp_h_head: missing'),
    ({'lrf': {**STEERED['lrf'], 'sampling': 'sometimes'}}, 'lrf.sampling'),
    ({'lrf': {**STEERED['lrf'], 'range_cm': 500.0}}, 'lrf.range_cm: must be in'),
    ({'estimator': {'memory_periods': 2.5}}, 'estimator.memory_periods: must be a whole'),
    ({'estimator': {'memory': 5}}, 'estimator.memory: unknown field'),
    ({'feedback': {'k_e': 1.0}}, 'feedback.k_psi: missing'),
    ({'feedback': {'k_e': True, 'k_psi': 0.0}}, 'feedback.k_e: must be a number'),
    ({'levers': {'bend': 0.1}}, 'levers.bend: unknown field'),
    ({'levers': {'phase': 2.0}}, 'levers.phase: must be in'),
    ({'imu': {'segment': 15}}, 'imu.segment: must be in'),
    ({'controller': {'max_rate_deg_s': 0.0}}, 'controller.max_rate_deg_s'),
    ({'horizontal': '(* 1 time)'}, 'horizontal: unknown field'),
    ({'fitness_reading': 'speed'}, 'fitness_reading'),
])
def test_a_bad_steered_file_is_refused_with_one_line_naming_the_field(
        change: dict[str, Any], field: str) -> None:
    data = copy.deepcopy(STEERED)
    data.update(change)
    with pytest.raises(GenomeError) as caught:
        read_controller(data)
    assert field in str(caught.value) and '\n' not in str(caught.value)


def test_without_feedback_a_steered_gait_runs_its_familys_genome_bit_for_bit() -> None:
    # Gains 0: the feedback is 0, the levers do nothing, and the commands are the open
    # family's genome's, operation for operation; so is the trial.
    steered = _steered(feedback={'k_e': 0.0, 'k_psi': 0.0})
    genome = gait_family('open').genome_of(GAIT)
    ours, theirs = run_trial(steered, SHORT), run_trial(genome, SHORT)
    assert ours.trace is not None and theirs.trace is not None
    assert np.array_equal(ours.trace.commands, theirs.trace.commands)
    assert ours.fitness == theirs.fitness and ours.fitness > 0


def test_the_feedback_moves_the_levers_by_the_wall_estimate() -> None:
    seen: list[tuple[float, float]] = []

    def observe(obs: Observation, controller: Any, world: Any) -> None:
        assert obs.imu is not None and np.all(np.isfinite(obs.raw_lrf) | np.isinf(obs.raw_lrf))
        seen.append((controller.estimate.offset_m, controller.u))

    steered = _steered()
    result = run_trial(steered, SHORT, observe=observe)
    assert len(seen) == SHORT.periods
    offsets, pushes = np.array(seen).T
    assert np.count_nonzero(offsets) > SHORT.periods // 2
    assert np.abs(pushes).max() > 0.05
    quiet = run_trial(_steered(feedback={'k_e': 0.0, 'k_psi': 0.0}), SHORT)
    assert result.trace is not None and quiet.trace is not None
    assert not np.array_equal(result.trace.commands, quiet.trace.commands)


@pytest.mark.parametrize('sampling', ['held', 'every_period'])
def test_the_fast_loop_senses_only_what_the_steered_gait_uses_and_moves_alike(
        sampling: str) -> None:
    steered = _steered(lrf={**STEERED['lrf'], 'sampling': sampling})
    full, fast = run_trial(steered, SHORT), run_trial(steered, SHORT, full_trace=False)
    assert full.trace is not None and fast.trace is not None
    assert np.array_equal(full.trace.commands, fast.trace.commands)
    assert full.fitness == fast.fitness
    read = np.isfinite(fast.trace.raw_lrf) | np.isinf(fast.trace.raw_lrf)
    if sampling == 'held':
        # Only the sensors that fired were read, and they did fire.
        assert np.array_equal(read, fast.trace.fired) and read.any()
    else:
        assert read.all() and fast.trace.fired.all()


def test_a_blinded_steered_gait_casts_no_ray_and_sees_no_wall() -> None:
    steered = _steered()
    controller = SteeredController(steered, SHORT, ablate_lrf=True)
    assert controller.reads == frozenset({'imu'})
    seen: list[int] = []
    result = run_trial(steered, SHORT, ablate_lrf=True, full_trace=False,
                       observe=lambda obs, c, w: seen.append(c.estimate.walls_seen))
    assert result.trace is not None and np.isnan(result.trace.raw_lrf).all()
    assert seen == [0] * SHORT.periods


def test_a_genome_still_reads_only_the_sensors_that_fire() -> None:
    genome = load_genome(GENOMES / 'sidewinder.json')
    blind = run_trial(genome, replace(SHORT, periods=20), full_trace=False)
    assert blind.trace is not None and np.isnan(blind.trace.raw_lrf).all()
    sensing = replace(genome, horizontal=parse(
        '(* (+ 0.2 (* 0.3 lrf)) (cos (+ (* 3.5 time) (* 0.6 segment_id))))',
        field='horizontal', allow_adf=False))
    fast, full = (run_trial(sensing, SHORT, full_trace=trace) for trace in (False, True))
    assert fast.trace is not None and full.trace is not None
    read = ~np.isnan(fast.trace.raw_lrf)
    assert read.any() and np.array_equal(read, fast.trace.fired)
    assert np.array_equal(fast.trace.raw_lrf[read], full.trace.raw_lrf[read])
    assert np.array_equal(fast.trace.commands, full.trace.commands)


def test_the_committed_steered_gait_replays_its_recorded_nominal_trial() -> None:
    # results/wall_estimator/: the nominal world's fitness as accuracy.json records it.
    folder = REPO / 'results' / 'wall_estimator'
    record = json.loads((folder / 'accuracy.json').read_text(encoding='utf-8'))
    nominal = next(row for row in record['worlds'] if row['world'] == 'nominal')
    result = run_trial(load_steered(folder / 'steered.json'),
                       TrialConfig(physics=PhysicsConfig(engine=record['engine'])),
                       full_trace=False)
    assert round(result.fitness, 3) == nominal['fitness']
