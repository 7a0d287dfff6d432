"""The fitness reading, a recorded option (SPEC 10): ``displacement`` (SPEC 5, the default) or
``path``, the planar length of the centre of mass's path sampled once a control period."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snakebot_ros.config import PhysicsConfig, RobotConfig, TrialConfig
from snakebot_ros.evolution.config import PAPER, PRESETS, ConfigError, resolve
from snakebot_ros.evolution.run import OPTION_NAMES, plan_experiment
from snakebot_ros.genome import Genome, GenomeError, genome_from_dict, load_genome, save_genome
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.controller import GenomeController
from snakebot_ros.sim.fitness import path_fitness, path_length_m
from snakebot_ros.sim.trial import run_trial, scored_by
from snakebot_ros.sim.world import SimWorld
from tests.conftest import GENOMES, REPO, assert_drawn, wall_scene
from tests.test_trial import ScriptedEngine

L = RobotConfig().length_m
MUJOCO = TrialConfig(periods=40, physics=PhysicsConfig(engine='mujoco'))


@pytest.fixture
def sidewinder() -> Genome:
    return load_genome(GENOMES / 'sidewinder.json')


class ZigzagEngine(ScriptedEngine):
    """Slides the body by (vx, +vy) and (vx, -vy) in turn, a period each."""

    def step_period(self) -> None:
        sign = 1.0 if self.k % 2 == 0 else -1.0
        self.k += 1
        self.positions = self.positions + self.velocity * (1.0, sign, 1.0) * self.period_s


def test_the_path_of_a_square_is_its_perimeter() -> None:
    # Heights are not part of the planar path.
    square = np.array([[0, 0, 0.0], [1, 0, 0.5], [1, 1, 0.0], [0, 1, 0.2], [0, 0, 0.0]])
    assert path_length_m(square) == 4.0
    assert path_fitness(square, goal_distance_m=2.0) == 300.0
    assert path_length_m(square[:1]) == 0.0 and path_length_m(square[:2]) == 1.0
    # Back and forth covers a path but no displacement.
    assert path_length_m(np.array([[0, 0, 0], [0.3, 0.4, 0], [0, 0, 0]])) == 1.0


def test_a_zigzag_trial_scores_its_path_and_its_displacement(sidewinder: Genome) -> None:
    periods, vx, vy = 500, 0.2, 0.3
    result = run_trial(sidewinder, TrialConfig(periods=periods, fitness_reading='path'),
                       scene=wall_scene(), engine=ZigzagEngine((vx, vy, 0.0)))
    goal = 7 * L
    path_m = periods * 0.04 * np.hypot(vx, vy)
    assert result.fitness_reading == 'path' and result.fitness == result.fitness_path
    assert result.fitness_path == pytest.approx(150 * path_m / goal, rel=1e-9)
    assert result.path_cm == pytest.approx(100 * path_m, rel=1e-9)
    assert result.fitness_displacement == pytest.approx(150 * periods * 0.04 * vx / goal,
                                                        rel=1e-9)
    # Whatever the reading, reaching the end is the displacement's.
    assert not result.reached_end and result.fitness > 150
    summary = result.summary()
    assert summary['fitness_reading'] == 'path' and summary['fitness'] == summary['fitness_path']
    assert {'fitness_displacement', 'path_cm'} <= set(summary)


@pytest.mark.parametrize('velocity,scene', [((0.1, 0.0, 0.0), 'test'), ((-0.05, 0.02, 0), 'test'),
                                            ((0.03, 0.04, 0.0), 'open')])
def test_the_path_is_never_shorter_than_the_displacement(
        sidewinder: Genome, velocity: tuple[float, float, float], scene: str) -> None:
    config = TrialConfig(periods=30, scene=scene)
    result = run_trial(sidewinder, config, engine=ScriptedEngine(velocity),
                       **({'scene': wall_scene()} if scene == 'test' else {}))
    assert result.fitness == result.fitness_displacement  # the default reading
    assert result.fitness_path >= abs(result.fitness_displacement) * (1 - 1e-12)
    assert result.path_cm >= abs(result.distance_cm) * (1 - 1e-12)


@pytest.mark.parametrize('scene', ['corridor', 'open'])
def test_the_path_is_never_shorter_than_the_displacement_in_real_physics(
        sidewinder: Genome, scene: str) -> None:
    result = run_trial(sidewinder, dataclasses.replace(MUJOCO, scene=scene), full_trace=False)
    assert not result.blew_up and result.fitness_path >= abs(result.fitness_displacement)
    assert result.fitness_path > 0


def test_a_blow_up_scores_zero_by_both_readings(sidewinder: Genome) -> None:
    result = run_trial(sidewinder, TrialConfig(scene='open', fitness_reading='path'),
                       engine=ScriptedEngine((1.0, 0, 0), blow_up_at=10))
    assert result.blew_up
    assert (result.fitness, result.fitness_displacement, result.fitness_path,
            result.path_cm) == (0.0, 0.0, 0.0, 0.0)


def test_the_live_world_scores_bit_for_bit_as_the_recording_one(sidewinder: Genome) -> None:
    for reading in ('displacement', 'path'):
        config = dataclasses.replace(MUJOCO, fitness_reading=reading)
        recorded = run_trial(sidewinder, config)
        scene = load_scene(config.scene, length_m=L)
        # The loop of the ROS simulation node: a live world, the controller in between.
        controller = GenomeController(sidewinder, config)
        world = SimWorld(config, controller.mounting, scene)
        try:
            while not world.done:
                controller.update(world.readings(), world.state.joint_angles)
                world.step(controller.commands(world.k))
            live = world.result()
        finally:
            world.close()
        assert live.fitness == recorded.fitness
        assert live.fitness_path == recorded.fitness_path
        assert live.fitness_displacement == recorded.fitness_displacement
        assert live.path_cm == recorded.path_cm and live.fitness_reading == reading


def test_the_reading_is_a_checked_trial_setting() -> None:
    with pytest.raises(ValueError, match='fitness_reading'):
        TrialConfig(fitness_reading='speed')
    genome = load_genome(GENOMES / 'sidewinder.json')
    assert scored_by(TrialConfig(), genome).fitness_reading == 'displacement'
    assert scored_by(TrialConfig(), dataclasses.replace(
        genome, fitness_reading='path')).fitness_reading == 'path'
    assert scored_by(TrialConfig(), genome, 'path').fitness_reading == 'path'
    with pytest.raises(ValueError, match='--fitness'):
        scored_by(TrialConfig(), genome, 'speed')


def test_the_genome_file_carries_a_reading_only_when_it_is_not_the_default(
        tmp_path: Path) -> None:
    # Committed genomes of finished runs (one with its time in steps), written by save_genome.
    for source in (REPO / 'results/evolution/paper/run_00/best.json',
                   REPO / 'results/evolution/paper_steps/run_02/best.json'):
        genome = load_genome(source)
        assert genome.fitness_reading == 'displacement'
        save_genome(genome, tmp_path / 'same.json')
        # The default reading writes no field: a displacement genome's file is as it was.
        text = (tmp_path / 'same.json').read_text()
        assert 'fitness_reading' not in text
        assert json.loads(text) == json.loads(source.read_text())
        assert list(json.loads(text)) == list(json.loads(source.read_text()))
    path = dataclasses.replace(genome, fitness_reading='path')
    save_genome(path, tmp_path / 'path.json')
    data = json.loads((tmp_path / 'path.json').read_text())
    # A top-level field: a scoring choice, not a property of the controller.
    assert data['fitness_reading'] == 'path' and data['controller'] == {'time_unit': 'step'}
    assert load_genome(tmp_path / 'path.json') == path
    for bad in ('speed', 3, None):
        with pytest.raises(GenomeError, match='fitness_reading') as error:
            genome_from_dict({**data, 'fitness_reading': bad}, source='g.json')
        assert '\n' not in str(error.value) and 'g.json' in str(error.value)


def test_the_paper_path_preset_is_paper_scored_by_its_path() -> None:
    preset = PRESETS['paper_path']
    assert preset.fitness_reading == 'path' and PAPER.fitness_reading == 'displacement'
    assert dataclasses.replace(preset, trial=PAPER.trial) == PAPER
    assert resolve('paper', fitness_reading='path') == resolve('paper_path')
    with pytest.raises(ConfigError, match='--fitness'):
        resolve('paper', fitness_reading='speed')
    help_text = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evolver', '--help'],
                               capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert 'paper_path' in help_text and '--fitness' in help_text


def test_the_reading_is_recorded_and_a_resume_keeps_it(tmp_path: Path) -> None:
    options = dict.fromkeys(OPTION_NAMES)
    options.update(preset='quick', fitness_reading='path')
    experiment = plan_experiment(tmp_path / 'new', options, resume=False)
    record = experiment.record()
    assert record['options']['fitness_reading'] == 'path'
    assert record['config']['trial']['fitness_reading'] == 'path'
    default = plan_experiment(tmp_path / 'other', dict.fromkeys(OPTION_NAMES), resume=False)
    assert default.record()['options']['fitness_reading'] == 'displacement'


def evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def test_evaluate_scores_by_the_genome_s_reading_or_by_fitness(tmp_path: Path) -> None:
    genome = str(GENOMES / 'sidewinder.json')
    plain = json.loads(evaluate('--genome', genome, '--duration', '0.4', '--json').stdout)
    assert plain['fitness_reading'] == 'displacement'
    assert plain['fitness'] == plain['fitness_displacement'] < plain['fitness_path']
    asked = json.loads(evaluate('--genome', genome, '--duration', '0.4', '--json',
                                '--fitness', 'path').stdout)
    assert asked['fitness_reading'] == 'path' and asked['fitness'] == plain['fitness_path']
    assert asked['fitness_displacement'] == plain['fitness_displacement']
    # A genome scored by its path replays by its path, unless told otherwise.
    data = {**json.loads(Path(genome).read_text()), 'fitness_reading': 'path'}
    (tmp_path / 'g.json').write_text(json.dumps(data))
    recorded = json.loads(evaluate('--genome', str(tmp_path / 'g.json'), '--duration', '0.4',
                                   '--json').stdout)
    assert recorded['fitness'] == plain['fitness_path']
    text = evaluate('--genome', str(tmp_path / 'g.json'), '--duration', '0.4',
                    '--fitness', 'displacement').stdout
    assert f'{plain["fitness_displacement"]:.2f} (displacement; path ' in text
    refused = evaluate('--genome', genome, '--duration', '0.4', '--fitness', 'speed')
    assert refused.returncode == 2 and len(refused.stderr.splitlines()) == 1
    assert '--fitness' in refused.stderr and 'displacement, path' in refused.stderr


def test_a_paper_path_run_replays_with_plain_evaluate(tmp_path: Path) -> None:
    out = tmp_path / 'experiment'
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--preset', 'paper_path', '--runs',
         '1', '--population', '6', '--generations', '2', '--trial-periods', '20',
         '--workers', '1', '--out', str(out)],
        capture_output=True, text=True, timeout=300, cwd=REPO, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    run = out / 'run_00'
    assert json.loads((run / 'config.json').read_text())['config']['trial'][
        'fitness_reading'] == 'path'
    best = load_genome(run / 'best.json')
    assert best.fitness_reading == 'path' and best.fitness is not None
    assert json.loads((run / 'best.json').read_text())['fitness_reading'] == 'path'
    # Re-scored on the other engines by the same reading, with both readings kept.
    other = json.loads((run / 'other_engine.json').read_text())
    assert other['fitness_reading'] == 'path'
    assert all(score['fitness'] == score['fitness_path'] for score in other['engines'].values())
    assert json.loads((run / 'robust.json').read_text())['fitness_reading'] == 'path'
    # Plain evaluate, on the engine the provenance records: the recorded fitness.
    replay = evaluate('--genome', str(run / 'best.json'), '--duration', '0.8', '--json')
    assert replay.returncode == 0, replay.stderr
    summary = json.loads(replay.stdout)
    assert summary['engine'] == 'mujoco' and summary['fitness_reading'] == 'path'
    assert summary['fitness'] == round(best.fitness, 6) == summary['fitness_path']
    # ... and exactly, through evaluate's own settings.
    config = scored_by(dataclasses.replace(MUJOCO, periods=20), best)
    assert run_trial(best, config).fitness == best.fitness
    # A resume asking for another reading is refused, as other changed options are.
    again = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--fitness', 'displacement',
         '--out', str(out), '--resume'],
        capture_output=True, text=True, timeout=120, cwd=REPO, stdin=subprocess.DEVNULL)
    assert again.returncode == 2 and '--fitness displacement differs' in again.stderr


@pytest.mark.parametrize('reading', ['displacement', 'path'])
def test_a_bag_reads_back_with_both_readings(sidewinder: Genome, tmp_path: Path,
                                             reading: str) -> None:
    from snakebot_ros import bags
    genome = dataclasses.replace(sidewinder, fitness_reading=reading)
    config = scored_by(dataclasses.replace(MUJOCO, periods=10), genome)
    result = run_trial(genome, config)
    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=genome, config=config)
    back = bags.read_trial_bag(bag).result
    assert back.fitness_reading == reading and back.fitness == result.fitness
    assert back.path_cm == result.path_cm  # the recorded centre of mass, sample for sample
    for name in ('fitness_displacement', 'fitness_path'):
        assert getattr(back, name) == pytest.approx(getattr(result, name), rel=1e-12)


def test_analyze_scores_a_genome_by_its_reading_and_shows_both(tmp_path: Path) -> None:
    data = {**json.loads((GENOMES / 'sidewinder.json').read_text()), 'fitness_reading': 'path'}
    (tmp_path / 'g.json').write_text(json.dumps(data))
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--genome', str(tmp_path / 'g.json'),
         '--duration', '0.4', '--no-render', '--no-ablation', '--out', str(tmp_path / 'a')],
        capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert '(path; displacement ' in done.stdout
    summary = json.loads((tmp_path / 'a' / 'summary.json').read_text())
    assert summary['fitness_reading'] == 'path' and summary['fitness'] == summary['fitness_path']
    assert 'a path of 7 L' in (tmp_path / 'a' / 'report.md').read_text()


def test_analyze_readings_replays_a_path_run_by_both_readings(tmp_path: Path) -> None:
    # A finished paper_path experiment: its best replays to its recorded fitness by the path,
    # its perturbed median by the path is robust.json's, and both readings are in the table.
    out = tmp_path / 'experiment'
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evolver', '--preset', 'paper_path', '--runs',
         '2', '--population', '6', '--generations', '2', '--trial-periods', '20',
         '--workers', '1', '--out', str(out)],
        capture_output=True, text=True, timeout=300, cwd=REPO, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    made = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--readings', str(out),
         '--workers', '1'], capture_output=True, text=True, timeout=300, cwd=REPO,
        stdin=subprocess.DEVNULL)
    assert made.returncode == 0, made.stderr
    record = json.loads((out / 'readings.json').read_text())
    assert len(record['runs']) == 2
    for row in record['runs']:
        run = Path(row['run'])
        best = load_genome(run / 'best.json')
        assert row['selected_by'] == 'path' and row['fitness']['path'] == best.fitness
        assert row['fitness']['path'] >= row['fitness']['displacement']
        robust = json.loads((run / 'robust.json').read_text())
        assert row['perturbed_median']['path'] == pytest.approx(robust['median'], abs=1e-6)
        assert set(row['other_engines']) == {'pybullet', 'ode'}
        assert not row['reached_end'] and row['end_time_s'] is None  # 0.8 s trials
    table = (out / 'readings.md').read_text()
    assert '| path |' in table and '- by path:' in table and '- by displacement:' in table
    assert_drawn(out / 'readings_paths.png')
    # Run folders alone need --out; nothing is written without it.
    refused = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--readings', str(out / 'run_00')],
        capture_output=True, text=True, timeout=120, cwd=REPO, stdin=subprocess.DEVNULL)
    assert refused.returncode == 2 and '--out' in refused.stderr


def _row(population: int, path: float) -> dict:
    """A readings row as ``analysis.readings.run_row`` makes it, with what the counts read."""
    return {'population': population, 'generations': 40, 'scene': 'corridor',
            'fitness': {'displacement': 40.0, 'path': path}, 'reached_end': False,
            'contacts': 'bumps either wall', 'sensors': {'relies_on_sensors': False},
            'perturbed_median': {'displacement': 10.0, 'path': path},
            'other_engines': {'mujoco': {'displacement': 5.0, 'path': path}}}


def test_the_readings_counts_test_a_paper_scale_experiment_against_14_of_20() -> None:
    from snakebot_ros.analysis.readings import summary_lines
    none = summary_lines([_row(200, 100.0)] * 20)
    assert "0 of 20 reach 150; against the paper's 14 of 20 (Fisher's exact test, " \
           'two-sided): p = 3.3e-06;' in none[1]
    half = summary_lines([_row(200, 160.0)] * 14 + [_row(200, 100.0)] * 6)
    assert '14 of 20 reach 150; against' in half[1] and 'p = 1;' in half[1]
    # A screen's runs (100 x 20) are not the paper's measure: counted, not tested.
    assert 'Fisher' not in ' '.join(summary_lines([_row(100, 160.0)] * 10))
