"""One rule for a genome's recorded context (issue 32, SPEC 9): every reader of a genome file
replays it on the engine, in the scene and damaged world, and by the reading it records unless
an option says otherwise, says so in one line, and names them in its report."""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from snakebot_ros.cli import evolver
from snakebot_ros.cli.analyze import main as analyze_main
from snakebot_ros.config import TrialConfig, WorldVariation
from snakebot_ros.genome import load_genome, save_genome
from tests.conftest import GENOMES, REPO

PAPER_BEST = REPO / 'results' / 'evolution' / 'paper' / 'run_00' / 'best.json'
SIDEWINDER = load_genome(GENOMES / 'sidewinder.json')


def _evaluate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evaluate', *args],
                          capture_output=True, text=True, timeout=300)


def _recording(tmp_path: Path, **provenance: object) -> Path:
    path = tmp_path / 'recorded.json'
    save_genome(dataclasses.replace(SIDEWINDER, provenance={'run': 0, **provenance}), path)
    return path


def test_analyze_replays_the_evolver_s_best_where_it_was_made(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The evolver's closing hint: `analyze --genome .../best.json`. The genome records MuJoCo
    # and 86.14; a replay on PyBullet gave 1.60.
    genome = load_genome(PAPER_BEST)
    assert (genome.provenance or {})['engine'] == 'mujoco'
    out = tmp_path / 'best'
    code = analyze_main(['--genome', str(PAPER_BEST), '--no-render', '--no-ablation',
                         '--out', str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert 'analyze: engine mujoco, as the genome records (--engine to change)' in captured.err
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['fitness'] == pytest.approx(genome.fitness, abs=1e-6)
    assert (summary['engine'], summary['scene'], summary['world']) == (
        'mujoco', 'corridor', 'nominal')
    assert 'scene corridor on engine mujoco' in (out / 'report.md').read_text()


def test_evaluate_takes_the_recorded_scene_and_says_so_in_one_line(tmp_path: Path) -> None:
    genome = _recording(tmp_path, engine='mujoco', scene='open')
    done = _evaluate('--genome', str(genome), '--duration', '0.4')
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        'evaluate: engine mujoco, scene open, as the genome records (--engine, --scene to '
        'change)']
    assert 'open (mujoco)' in done.stdout
    chosen = _evaluate('--genome', str(genome), '--duration', '0.4', '--scene', 'corridor',
                       '--json')
    assert chosen.returncode == 0, chosen.stderr
    assert json.loads(chosen.stdout)['scene'] == 'corridor'


def test_a_bad_record_is_named_as_a_field_of_the_genome_file(tmp_path: Path) -> None:
    genome = _recording(tmp_path, engine='bullet3')
    done = _evaluate('--genome', str(genome), '--duration', '0.2')
    assert done.returncode == 2 and done.stdout == ''
    assert done.stderr.splitlines() == [done.stderr.strip()], done.stderr
    assert f'{genome}: provenance.engine: unknown engine' in done.stderr
    assert '--engine:' not in done.stderr  # the user gave no --engine
    scene = _recording(tmp_path, scene='moon')
    done = _evaluate('--genome', str(scene), '--duration', '0.2')
    assert done.returncode == 2 and 'provenance.scene' in done.stderr and 'moon' in done.stderr
    damaged = _recording(tmp_path, limp=[3, 99])
    done = _evaluate('--genome', str(damaged), '--duration', '0.2')
    assert done.returncode == 2 and 'provenance.limp' in done.stderr


def test_the_rule_takes_options_over_the_record_and_names_the_genome_s_readings() -> None:
    from snakebot_ros.cli.common import genome_trial

    genome = dataclasses.replace(SIDEWINDER, time_unit='step', max_rate_deg_s=60.0,
                                 fitness_reading='path',
                                 provenance={'engine': 'mujoco', 'scene': 'open',
                                             'limp': [3], 'stuck': [20]})
    config, told = genome_trial('evaluate', genome, TrialConfig(), source='g.json')
    assert (config.physics.engine, config.scene, config.fitness_reading) == (
        'mujoco', 'open', 'path')
    assert (config.world.limp_actuators, config.world.stuck_actuators) == ((3,), (20,))
    assert told == ('evaluate: engine mujoco, scene open, limp actuators 3, stuck actuators 20, '
                    'scored by the path reading, time in 40 ms steps, commands rate-limited to '
                    '60 deg/s, as the genome records (--engine, --scene, --fitness to change)')
    config, told = genome_trial('evaluate', genome, TrialConfig(), source='g.json',
                                engine='pybullet', scene='corridor', fitness='displacement')
    assert (config.physics.engine, config.scene, config.fitness_reading) == (
        'pybullet', 'corridor', 'displacement')
    assert told == ('evaluate: limp actuators 3, stuck actuators 20, time in 40 ms steps, '
                    'commands rate-limited to 60 deg/s, as the genome records')
    # A genome that records nothing: the defaults, and not a word.
    blank = dataclasses.replace(SIDEWINDER, provenance=None)
    assert genome_trial('evaluate', blank, TrialConfig(), source='s.json') == (TrialConfig(), '')


def test_the_evolver_records_the_scene_and_damage_of_the_trial() -> None:
    from snakebot_ros.evolution.run import trial_provenance

    assert trial_provenance(TrialConfig()) == {'engine': 'pybullet'}  # as files always were
    damaged = TrialConfig(scene='open', world=WorldVariation(limp_actuators=(3, 17),
                                                             stuck_actuators=(20,)))
    assert trial_provenance(damaged) == {'engine': 'pybullet', 'scene': 'open',
                                         'limp': [3, 17], 'stuck': [20]}


def _evolver_args(*argv: str) -> argparse.Namespace:
    return evolver.build_parser().parse_args([*argv, '--out', 'unused'])


def test_an_adaptation_starts_from_what_the_source_s_best_records(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / 'run_00'
    source.mkdir()
    save_genome(dataclasses.replace(SIDEWINDER, fitness_reading='path', provenance={
        'run': 0, 'engine': 'pybullet', 'scene': 'open', 'limp': [3]}), source / 'best.json')
    args = _evolver_args('--resume-from', str(source))
    options, told = evolver._as_the_source_records(args, evolver.experiment_options(args))
    assert (options['engine'], options['scene'], options['limp'], options['stuck'],
            options['fitness_reading']) == ('pybullet', 'open', [3], None, 'path')
    # The line is printed once the options are checked (evolver's _plan).
    assert told.startswith(
        f'evolver: engine pybullet, scene open, limp actuators 3, scored by the path reading, '
        f'as the best genome of {source} records')
    # Options say otherwise: they hold; damage is one option.
    args = _evolver_args('--resume-from', str(source), '--engine', 'mujoco', '--stuck', '5',
                         '--fitness', 'displacement', '--scene', 'corridor')
    options, _ = evolver._as_the_source_records(args, evolver.experiment_options(args))
    assert (options['engine'], options['scene'], options['limp'], options['stuck'],
            options['fitness_reading']) == ('mujoco', 'corridor', None, [5], 'displacement')


def test_transfer_and_paths_score_the_genome_in_its_recorded_scene(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = _recording(tmp_path, engine='mujoco', scene='open')
    out = tmp_path / 'transfer'
    code = analyze_main(['--transfer', str(genome), '--worlds', '1', '--duration', '0.2',
                         '--workers', '1', '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    assert 'analyze: engine mujoco, scene open, as the genome records (--scene to change)' in err
    transfer = json.loads((out / 'transfer.json').read_text())
    assert (transfer['scene'], transfer['evolved_engine']) == ('open', 'mujoco')
    png = tmp_path / 'paths.png'
    code = analyze_main(['--paths', str(genome), '--worlds', '0', '--duration', '0.2',
                         '--engines', 'mujoco', '--workers', '1', '--out', str(png)])
    assert code == 0, capsys.readouterr().err
    assert json.loads(png.with_suffix('.json').read_text())['scene'] == 'open'
    # --engine would be ignored by modes that run every engine: refused.
    with pytest.raises(SystemExit) as stop:
        analyze_main(['--transfer', str(genome), '--engine', 'ode', '--out',
                      str(tmp_path / 'no')])
    assert stop.value.code == 2 and not (tmp_path / 'no').exists()


def test_every_perturbed_world_of_a_damaged_trial_keeps_its_damage() -> None:
    from snakebot_ros.perturb import load_perturbation_set
    from snakebot_ros.sim.robust import perturbed_trials

    damaged = TrialConfig(world=WorldVariation(limp_actuators=(3, 17), stuck_actuators=(20,)))
    worlds = perturbed_trials(damaged, load_perturbation_set('default'), [0, 1, 2])
    assert [(w.world.limp_actuators, w.world.stuck_actuators) for w in worlds] == [
        ((3, 17), (20,))] * 3
    assert all(w.world.segment_mass_scale for w in worlds)  # and perturbed all the same


def test_evaluate_perturb_replays_a_damaged_genome_damaged_in_every_world(
        tmp_path: Path) -> None:
    # Every actuator stuck at 0 rad: the body cannot move in any world. The perturbed worlds
    # used to replace the recorded damage, and there the genome sidewound again.
    genome = _recording(tmp_path, scene='open', engine='mujoco', stuck=list(range(28)))
    done = _evaluate('--genome', str(genome), '--duration', '2', '--perturb', '2',
                     '--workers', '1', '--json')
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert abs(summary['nominal_fitness']) < 1.0
    assert max(abs(f) for f in summary['fitness']) < 1.0, summary['fitness']
    assert summary['stuck_actuators'] == list(range(28)) and 'limp_actuators' not in summary


def test_the_summaries_name_the_world_and_the_damage_of_the_trial(tmp_path: Path) -> None:
    genome = _recording(tmp_path, scene='open', limp=[3], stuck=[20])
    done = _evaluate('--genome', str(genome), '--duration', '0.4', '--world', '3')
    assert done.returncode == 0, done.stderr
    assert ("world         perturbed world 3 of set 'default', limp actuators 3, stuck "
            "actuators 20") in done.stdout.splitlines()
    done = _evaluate('--genome', str(genome), '--duration', '0.4', '--perturb', '1',
                     '--workers', '1')
    assert done.returncode == 0, done.stderr
    assert ('damage        limp actuators 3, stuck actuators 20, in every world'
            in done.stdout.splitlines())
    nominal = _evaluate('--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                        '--duration', '0.4')
    assert nominal.returncode == 0 and 'world ' not in nominal.stdout, nominal.stdout
