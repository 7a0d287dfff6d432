"""The GP genome's wall terminals (``controller.walls``): ``wall_offset`` and ``wall_heading``
are the wall estimator's offset and heading of each period, off by default, recorded in the
genome file and the experiment, drawn by the grammar, blinded by ablation, keyed exactly by the
fitness cache, and replayed by ``evaluate`` to the fitness evolution gave."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution.cache import behaviour_key
from snakebot_ros.evolution.config import PAPER, PRESETS, ConfigError, OperatorConfig, resolve
from snakebot_ros.evolution.operators import genome_key, mutate, random_tree
from snakebot_ros.genome import (Genome, GenomeError, WallTerminals, genome_from_dict,
                                 load_genome, save_genome)
from snakebot_ros.gp.tree import WALL_TERMINALS, parse, uses
from snakebot_ros.sensing.lrf import gate_range
from snakebot_ros.sensing.walls import WallEstimator, WallSettings
from snakebot_ros.sim.controllers.base import Observation
from snakebot_ros.sim.controllers.genome import GenomeController
from snakebot_ros.sim.trial import run_trial, scored_by
from tests.conftest import REPO

MUJOCO = TrialConfig(periods=75, physics=PhysicsConfig(engine='mujoco'))
WAVE_H = '(* -0.3 (cos (+ (* 4.0 time) (* 0.6 segment_id))))'
WAVE_V = '(* 0.5 (sin (+ (* 4.0 time) (* 0.6 segment_id))))'
BASE = {'format': 'snakebot-genome/1',
        'lrf': {'orientation_deg': 0.0, 'range_cm': 69.0, 'threshold_deg': -15.0},
        'horizontal': WAVE_H, 'vertical': WAVE_V}


def walls_genome(sampling: str = 'every_period', *, horizontal: str | None = None) -> Genome:
    """The sidewinding wave steered a little by both wall terminals."""
    return genome_from_dict({
        **BASE, 'controller': {'walls': {'sampling': sampling}},
        'horizontal': horizontal or f'(+ {WAVE_H} (* 0.2 (+ wall_offset wall_heading)))',
        'vertical': f'(+ {WAVE_V} (* 0.1 (* lrf wall_offset)))'})


@pytest.mark.parametrize('sampling', ['every_period', 'held'])
def test_the_terminals_are_the_estimator_s_offset_and_heading(sampling: str) -> None:
    genome = walls_genome(sampling)
    seen: list[tuple[float, float, float, float, int]] = []
    mine = WallEstimator(WallSettings(), GenomeController(genome, MUJOCO).mounting,
                         MUJOCO.robot, 7, MUJOCO.period_s)

    def observe(obs: Observation, controller: object, world: object) -> None:
        assert isinstance(controller, GenomeController) and obs.imu is not None
        raw = gate_range(obs.raw_lrf, controller.mounting.range_m)
        if sampling == 'held':
            raw = np.where(controller.fired, raw, np.nan)
        estimate = mine.update(obs.k, obs.joint_angles, raw, obs.imu.orientation)
        seen.append((*controller.walls, estimate.offset_m / 0.1,
                     estimate.heading_rad / 0.3, estimate.walls_seen))

    result = run_trial(genome, MUJOCO, observe=observe)
    values = np.array(seen)
    assert len(values) == MUJOCO.periods
    np.testing.assert_array_equal(values[:, 0], values[:, 2])
    np.testing.assert_array_equal(values[:, 1], values[:, 3])
    # Not a vacuous match: walls were seen, the offset moved and so did the heading.
    assert values[:, 4].max() >= 1 and np.ptp(values[:, 0]) > 0.05
    assert np.abs(values[:, 1]).max() > 0
    # The compiled program gave the commands the plain interpreter gives with those values.
    controller = GenomeController(genome, MUJOCO)
    trace = result.trace
    assert trace is not None
    for k in (0, 30, 74):
        lrf = np.where(np.isfinite(trace.held_lrf[k]),
                       1 - trace.held_lrf[k] / controller.mounting.range_m, 0.0)[1:]
        h, v = controller.program.commands_at(float(trace.time_s[k]), lrf,
                                              (values[k, 0], values[k, 1]))
        np.testing.assert_array_equal(trace.commands[k], np.concatenate([h, v]))
    # Evolution's fast loop gives the same trial, bit for bit.
    assert run_trial(genome, MUJOCO, full_trace=False).fitness == result.fitness


def test_ablation_blinds_the_estimator() -> None:
    # The wall terminals only, no lrf: ablated, both are 0, which is the wave alone.
    genome = walls_genome(horizontal=f'(+ {WAVE_H} (* 0.3 (- wall_heading wall_offset)))')
    genome = dataclasses.replace(genome, vertical=genome_from_dict(BASE).vertical)
    intact = run_trial(genome, MUJOCO)
    blind = run_trial(genome, MUJOCO, ablate_lrf=True)
    zeroed = genome_from_dict({**BASE, 'horizontal': f'(+ {WAVE_H} (* 0.3 (- 0 0)))'})
    assert blind.fitness == run_trial(zeroed, MUJOCO).fitness
    assert intact.fitness != blind.fitness
    controller = GenomeController(genome, MUJOCO, ablate_lrf=True)
    assert controller.reads == frozenset() and controller.imu_segment is None


def test_off_is_the_paper_grammar_and_the_files_are_unchanged() -> None:
    assert PAPER.walls is None and all(preset.walls is None for name, preset in PRESETS.items()
                                       if name != 'paper_walls')
    assert dataclasses.replace(PRESETS['paper_walls'], walls=None) == PAPER
    plain = genome_from_dict(BASE)
    assert plain.walls is None and 'controller' not in plain.to_dict()
    assert GenomeController(plain, MUJOCO).imu_segment is None
    # Without the option the names are refused, by name, in one line.
    for name in WALL_TERMINALS:
        with pytest.raises(GenomeError, match='controller.walls') as error:
            genome_from_dict({**BASE, 'horizontal': f'(+ 1 {name})'}, source='g.json')
        assert 'horizontal' in str(error.value) and '\n' not in str(error.value)
    # The grammar's draws without the option never hold them; with it, they do.
    ops = OperatorConfig()
    off = [random_tree(np.random.default_rng(seed), 6, full=True, allow_adf=True, ops=ops)
           for seed in range(30)]
    on = [random_tree(np.random.default_rng(seed), 6, full=True, allow_adf=True, ops=ops,
                      walls=True) for seed in range(30)]
    assert not any(uses(tree, name) for tree in off for name in WALL_TERMINALS)
    assert all(any(uses(tree, name) for tree in on) for name in WALL_TERMINALS)


def test_mutation_grows_wall_terminals_only_in_a_genome_with_the_option() -> None:
    ops = OperatorConfig()
    walled, plain = walls_genome(), genome_from_dict(BASE)
    grown = [mutate(walled, np.random.default_rng(seed), ops, 69.0) for seed in range(200)]
    assert any(uses(getattr(g, part), 'wall_heading') and g.horizontal != walled.horizontal
               for g in grown for part in ('horizontal',))
    assert all(g.walls == walled.walls for g in grown)
    for seed in range(200):
        child = mutate(plain, np.random.default_rng(seed), ops, 69.0)
        assert child.walls is None and not child.uses_walls


def test_the_file_records_the_option_and_reads_back(tmp_path: Path) -> None:
    genome = walls_genome('held')
    data = genome.to_dict()
    walls = data['controller']['walls']
    assert walls['sampling'] == 'held' and walls['imu_segment'] == 7
    assert walls['estimator'] == dataclasses.asdict(WallSettings())
    save_genome(genome, tmp_path / 'g.json')
    assert load_genome(tmp_path / 'g.json') == genome


@pytest.mark.parametrize('walls,field', [
    ('yes', 'controller.walls'),
    ({'sampling': 'sometimes'}, 'controller.walls.sampling'),
    ({'imu_segment': 15}, 'controller.walls.imu_segment'),
    ({'imu_segment': True}, 'controller.walls.imu_segment'),
    ({'rays': 'all'}, 'controller.walls.rays'),
    ({'estimator': {'memory_periods': 0}}, 'controller.walls.estimator.memory_periods'),
    ({'estimator': {'width_l': 'wide'}}, 'controller.walls.estimator.width_l'),
    ({'estimator': {'speed': 1}}, 'controller.walls.estimator.speed'),
])
def test_a_bad_option_is_refused_in_one_line_naming_the_field(walls: object,
                                                              field: str) -> None:
    with pytest.raises(GenomeError) as error:
        genome_from_dict({**BASE, 'controller': {'walls': walls}}, source='g.json')
    text = str(error.value)
    assert error.value.field == field and '\n' not in text and 'g.json' in text


def test_the_cache_keys_a_wall_genome_exactly() -> None:
    genome = walls_genome()
    key = behaviour_key(genome, MUJOCO)
    assert isinstance(key, tuple) and key[0] == 'exact'
    other = dataclasses.replace(genome, walls=WallTerminals(estimator=WallSettings(
        memory_periods=6)))
    assert behaviour_key(other, MUJOCO) != key and genome_key(other) != genome_key(genome)
    # The option without the terminals in the trees: a command table, like any blind genome.
    blind = dataclasses.replace(genome_from_dict(BASE), walls=WallTerminals())
    table = behaviour_key(blind, MUJOCO)
    assert isinstance(table, tuple) and table[0] == 'table'


def test_the_option_on_the_evolver_and_cmaes_refusal() -> None:
    assert resolve('paper', wall_terminals=True) == resolve('paper_walls')
    assert resolve('paper_walls', wall_terminals=False) == resolve('paper')
    with pytest.raises(ConfigError, match='--wall-terminals'):
        resolve('paper', wall_terminals=True, method='cmaes')
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--method', 'cmaes',
         '--wall-terminals', '--out', '/nonexistent/x'],
        capture_output=True, text=True, timeout=120, cwd=REPO, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and len(done.stderr.splitlines()) == 1
    assert '--wall-terminals' in done.stderr


def _evolve(out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--preset', 'paper',
         '--wall-terminals', '--runs', '1', '--population', '8', '--generations', '2',
         '--trial-periods', '20', '--workers', '1', '--out', str(out)],
        capture_output=True, text=True, timeout=400, cwd=REPO, stdin=subprocess.DEVNULL)


@pytest.mark.slow
def test_a_tiny_run_is_deterministic_and_its_best_replays(tmp_path: Path) -> None:
    first, second = tmp_path / 'a', tmp_path / 'b'
    for out in (first, second):
        done = _evolve(out)
        assert done.returncode == 0, done.stderr
    run = first / 'run_00'
    for name in ('best.json', 'best_gen_001.json', 'robust.json', 'other_engine.json'):
        assert (run / name).read_bytes() == (second / 'run_00' / name).read_bytes(), name

    def table(out: Path) -> list[list[str]]:
        # Every column but the wall time.
        rows = (out / 'run_00' / 'generations.csv').read_text().splitlines()
        return [[cell for i, cell in enumerate(row.split(',')) if i != 6] for row in rows]

    assert table(first) == table(second) and table(first)[0][6] == 'blew_up'
    population = json.loads((run / 'checkpoint.json').read_text())['population']
    assert population == json.loads((second / 'run_00' / 'checkpoint.json').read_text())[
        'population']
    # Recorded: in the experiment's options, its configuration and every genome.
    record = json.loads((first / 'experiment.json').read_text())
    assert record['options']['wall_terminals'] is True
    assert record['config']['walls'] == dataclasses.asdict(WallTerminals())
    assert all(g['controller']['walls'] == WallTerminals().to_dict() for g in population)
    assert any(name in g['horizontal'] + g['vertical'] for g in population
               for name in WALL_TERMINALS)
    best = load_genome(run / 'best.json')
    assert best.walls == WallTerminals() and best.fitness is not None
    replay = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome', str(run / 'best.json'),
         '--duration', '0.8', '--json'], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert replay.returncode == 0, replay.stderr
    assert json.loads(replay.stdout)['fitness'] == round(best.fitness, 6)
    config = scored_by(dataclasses.replace(MUJOCO, periods=20), best)
    assert run_trial(best, config).fitness == best.fitness
    # So does every genome of the last population whose trees hold a wall terminal.
    sensing = [genome_from_dict(g) for g in population if genome_from_dict(g).uses_walls]
    assert sensing
    for genome in sensing[:3]:
        assert run_trial(genome, config).fitness == genome.fitness
    # analyze --genome replays one of them too, and counts its wall terminals as sensing.
    path = tmp_path / 'sensing.json'
    save_genome(dataclasses.replace(sensing[0], provenance={'engine': 'mujoco'}), path)
    analysed = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--genome', str(path), '--duration',
         '0.8', '--no-render', '--out', str(tmp_path / 'analysis')],
        capture_output=True, text=True, timeout=300, cwd=REPO, stdin=subprocess.DEVNULL)
    assert analysed.returncode == 0, analysed.stderr
    summary = json.loads((tmp_path / 'analysis' / 'summary.json').read_text())
    assert summary['fitness'] == sensing[0].fitness
    assert summary['sensor_use']['uses_lrf_terminal'] is True
    # An adaptation from this run keeps the option, or is refused naming it.
    from snakebot_ros.evolution.run import adapted_population
    for preset in ('paper_walls', 'paper'):
        adaptation = resolve(preset, population=8, generations=2, trial_periods=20,
                             start_from=str(run))
        if adaptation.walls is not None:
            assert all(g.walls == WallTerminals() for g in adapted_population(adaptation))
            continue
        with pytest.raises(ConfigError, match='--wall-terminals'):
            adapted_population(adaptation)


def test_reports_count_a_wall_terminal_as_reading_the_sensors() -> None:
    # The diagnosis and the ablation say "trees use `lrf`"; a genome with the wall terminals
    # option reads its range finders through them too, and the cell says whether it does.
    from snakebot_ros.analysis.strategies import sensing_cell, sensing_fields
    cos_time = parse('(cos time)', field='vertical', allow_adf=True)
    reading = dataclasses.replace(walls_genome(), vertical=cos_time)
    assert reading.uses_walls
    assert sensing_fields(reading) == {'uses_lrf': False, 'uses_walls': True}
    assert sensing_cell(sensing_fields(reading)) == 'no; wall terminals: yes'
    blind = dataclasses.replace(walls_genome(horizontal='(sin time)'), vertical=cos_time)
    assert sensing_cell(sensing_fields(blind)) == 'no; wall terminals: no'
    lrf_time = parse('(* lrf time)', field='horizontal', allow_adf=False)
    paper = dataclasses.replace(blind, walls=None, horizontal=lrf_time)
    assert sensing_fields(paper) == {'uses_lrf': True}
    assert sensing_cell(sensing_fields(paper)) == 'yes'
