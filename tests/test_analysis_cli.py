"""``analyze`` end to end: bags written here (short trials), run and experiment folders, a
genome, a cut-off bag, and every kind of bad input (one line naming the path, exit 2)."""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from snakebot_ros import bags
from snakebot_ros.cli.analyze import main
from snakebot_ros.config import TrialConfig, WorldVariation
from snakebot_ros.genome import load_genome, save_genome
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import TrialResult, run_trial
from tests.conftest import GENOMES, REPO, ROBOT

PERIODS = 60
CONFIG = TrialConfig(periods=PERIODS)
TRIAL_FILES = ('trajectory.png', 'lrf.png', 'angles.png', 'snapshots.png', 'trial.gif',
               'summary.json', 'report.md')


@pytest.fixture(scope='module')
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, TrialResult]:
    genome = load_genome(GENOMES / 'sidewinder.json')
    result = run_trial(genome, CONFIG)
    bag = tmp_path_factory.mktemp('bags') / 'trial'
    bags.write_trial_bag(bag, result, genome=genome, config=CONFIG)
    return bag, result


def _cut_off(source: Path, target: Path, periods: int) -> None:
    """A copy of ``source`` holding its first periods and no summary: a recording stopped."""
    store = bags.typestore()
    end_ns = periods * CONFIG.period_ns
    with Reader(source) as reader, Writer(target, version=bags.BAG_VERSION,
                                          storage_plugin=StoragePlugin.MCAP) as writer:
        made = {}
        for connection in reader.connections:
            if connection.topic != bags.SUMMARY_TOPIC:
                made[connection.id] = writer.add_connection(connection.topic,
                                                            connection.msgtype,
                                                            typestore=store)
        for connection, time_ns, raw in reader.messages():
            if connection.id in made and time_ns < end_ns:
                writer.write(made[connection.id], time_ns, raw)


def _analyze(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as stop:
        code = int(stop.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str], names: str,
           *words: str) -> None:
    code, _, err = _analyze(argv, capsys)
    lines = [line for line in err.splitlines() if line.startswith('analyze:')]
    assert code == 2, err
    assert len(lines) == 1 and names in lines[0], err
    for word in words:
        assert word in lines[0], err


def _image(png: Path) -> None:
    assert png.stat().st_size > 8000
    pixels = mpimg.imread(png)[:, :, :3]
    assert pixels.std() > 0.02


def test_bag_gives_every_figure_and_the_trace_numbers(
        recorded: tuple[Path, TrialResult], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    bag, result = recorded
    out = tmp_path / 'out'
    code, printed, _ = _analyze([str(bag), '--out', str(out), '--gif-every', '10'], capsys)
    assert code == 0 and 'report:' in printed
    for name in TRIAL_FILES:
        assert (out / name).stat().st_size > 500, name
    for name in TRIAL_FILES[:4]:
        _image(out / name)
    summary = json.loads((out / 'summary.json').read_text())
    trace = result.trace
    assert trace is not None
    # The numbers come from the recorded trace and equal the trial's own.
    dx = trace.com[-1, 0] - trace.com[0, 0]
    assert summary['fitness'] == pytest.approx(150 * dx / (7 * ROBOT.length_m), abs=1e-9)
    assert summary['fitness'] == pytest.approx(result.fitness, abs=1e-9)
    assert summary['distance_cm'] == pytest.approx(result.distance_cm, abs=1e-9)
    assert summary['reached_end'] == result.reached_end
    assert summary['wall_contacts_by_side'] == result.wall_contacts
    assert summary['periods'] == PERIODS and summary['complete'] is True
    # Sensor use: the sidewinder never reads lrf, so ablation changes nothing.
    assert summary['sensor_use']['uses_lrf_terminal'] is False
    assert summary['sensor_use']['sensor_effect'] == 0.0
    assert summary['replay_matches'] is True
    assert summary['strategy'] == 'did not reach the end'
    report = (out / 'report.md').read_text()
    for name in TRIAL_FILES[:5]:
        assert f']({name})' in report


def test_a_perturbed_open_plane_bag_is_replayed_in_its_world_and_says_what_150_is(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = load_genome(GENOMES / 'sidewinder.json')
    world = load_perturbation_set().draw(5)
    config = TrialConfig(periods=PERIODS, scene='open', world=world)
    result = run_trial(genome, config)
    nominal = run_trial(genome, dataclasses.replace(config, world=WorldVariation()))
    assert result.fitness != nominal.fitness  # the world matters to this trial
    bag = bags.write_trial_bag(tmp_path / 'trial', result, genome=genome, config=config)
    out = tmp_path / 'out'
    code, printed, _ = _analyze([str(bag), '--out', str(out), '--no-render'], capsys)
    assert code == 0
    summary = json.loads((out / 'summary.json').read_text())
    # Replayed, and ablated, in the world the bag recorded, not the nominal one.
    assert summary['replay_matches'] is True
    assert summary['replayed_fitness'] == pytest.approx(result.fitness, abs=1e-9)
    assert summary['recorded']['world'] == result.summary()['world']
    duration = f'{PERIODS * CONFIG.period_s:g} s'
    assert f'reached 7 L {"yes" if result.reached_end else "no"}' in printed
    assert 'reached end' not in printed
    report = (out / 'report.md').read_text()
    assert f'fitness (150 = 7 L of planar displacement in {duration})' in report
    assert 'end of the corridor' not in report


def test_cut_off_bag_is_analysed_as_far_as_it_goes(
        recorded: tuple[Path, TrialResult], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    bag, result = recorded
    partial = tmp_path / 'partial'
    _cut_off(bag, partial, 40)
    out = tmp_path / 'out'
    code, printed, _ = _analyze([str(partial), '--out', str(out), '--no-render'], capsys)
    assert code == 0
    assert 'partial bag' in printed
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['complete'] is False
    # 40 steps recorded: 39 whole periods, closed by the 40th step's centre of mass.
    assert summary['periods'] == 39
    trace = result.trace
    assert trace is not None
    dx = trace.com[39, 0] - trace.com[0, 0]
    assert summary['fitness'] == pytest.approx(150 * dx / (7 * ROBOT.length_m), abs=1e-9)
    assert summary['sensor_use'] is None  # the genome was in the missing summary
    assert any('partial bag' in note for note in summary['notes'])
    for name in ('trajectory.png', 'lrf.png', 'angles.png'):
        _image(out / name)


def test_genome_is_simulated_and_analysed(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'g'
    genome = GENOMES / 'sidewinder.json'
    code, _, _ = _analyze(['--genome', str(genome), '--duration', '2', '--no-render',
                           '--out', str(out)], capsys)
    assert code == 0
    summary = json.loads((out / 'summary.json').read_text())
    # Replayed where the genome records it was made: the open plane, on PyBullet.
    direct = run_trial(load_genome(genome), TrialConfig(periods=50, scene='open'))
    assert summary['periods'] == 50 and summary['scene'] == 'open'
    assert summary['fitness'] == pytest.approx(direct.fitness, abs=1e-9)
    assert summary['sensor_use']['ablated_fitness'] == pytest.approx(direct.fitness)


def test_a_separate_process_prints_no_pybullet_banner_and_the_report_once(
        tmp_path: Path) -> None:
    # A process of its own: the banner is written by C code, below what capsys captures.
    out = tmp_path / 'g'
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--genome',
         str(GENOMES / 'sidewinder.json'), '--engine', 'pybullet', '--duration', '0.2',
         '--no-ablation', '--gif-every', '5', '--out', str(out)],
        capture_output=True, text=True, timeout=300, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert 'pybullet build time' not in done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert [line for line in lines if line.startswith('report:')] == [lines[-1]]
    assert (out / 'snapshots.png').exists()  # the renderer's PyBullet client did run


def _run_folder(directory: Path, best: list[float], *, periods: int, seed: int,
                genome: bool = True, robust_worlds: int = 0,
                recorded: float | None = None, generation: int | None = None,
                scale: tuple[int, int] | None = None) -> None:
    directory.mkdir(parents=True)
    with open(directory / 'generations.csv', 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['generation', 'best', 'mean', 'median', 'best_size', 'evaluations',
                         'seconds', 'blew_up', 'failed'])
        for g, value in enumerate(best):
            writer.writerow([g, f'{value:.6f}', f'{value / 3:.6f}', f'{value / 4:.6f}', 20, 8,
                             '1.000', 0, 0])
    trial = {'period_s': 0.04, 'periods': periods, 'scene': 'corridor'}
    (directory / 'config.json').write_text(json.dumps(
        {'run': seed, 'seed': seed, 'config': {'success_fitness': 150.0,
                                               'success_generations': 40, 'trial': trial,
                                               'robust_worlds': robust_worlds,
                                               **({'population': scale[0],
                                                   'generations': scale[1]} if scale else {})}}))
    if genome:
        best_genome = load_genome(GENOMES / 'sidewinder.json')
        if recorded is not None:
            best_genome = dataclasses.replace(best_genome, fitness=recorded)
        if generation is not None:
            best_genome = dataclasses.replace(best_genome, provenance={'generation': generation})
        save_genome(best_genome, directory / 'best.json')


def test_experiment_convergence_successes_and_strategies(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'exp'
    _run_folder(experiment / 'run_00', [10.0, 80.0, 151.0], periods=30, seed=0, scale=(40, 20))
    _run_folder(experiment / 'run_01', [5.0, 20.0, 30.0, 40.0], periods=30, seed=1,
                scale=(40, 20))
    (experiment / 'run_02').mkdir()
    (experiment / 'run_02' / 'config.json').write_text('{}')  # started, no statistics yet
    # run_00 has ended (the evolver rescored its best on the other engine); run_01 goes on.
    (experiment / 'run_00' / 'other_engine.json').write_text('{}')
    (experiment / 'run_01' / 'checkpoint.json').write_text('{"stop": ""}')
    out = tmp_path / 'out'
    code, printed, _ = _analyze([str(experiment), '--out', str(out), '--no-render'], capsys)
    assert code == 0, printed
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['runs'] == 2 and summary['successes'] == 1
    assert summary['unfinished'] == ['run_01']
    assert any(note.startswith('run_02') for note in summary['notes'])
    rows = {row['run']: row for row in summary['per_run']}
    assert rows['run_00']['best_fitness'] == 151.0 and rows['run_00']['reached'] is True
    assert rows['run_01']['reached'] is False
    # The best genomes are replayed with the run's 30-period trials.
    direct = run_trial(load_genome(GENOMES / 'sidewinder.json'), TrialConfig(periods=30))
    assert rows['run_00']['replayed_fitness'] == pytest.approx(direct.fitness, abs=1e-9)
    assert rows['run_00']['label'] == 'did not reach the end'
    _image(out / 'convergence.png')
    assert (out / 'strategies.csv').read_text().count('\n') == 3
    assert (out / 'best' / 'report.md').is_file() and (out / 'best' / 'trajectory.png').is_file()
    report = (out / 'report.md').read_text()
    assert '](convergence.png)' in report and '1 of 2 runs' in report
    assert '1 of these runs has not finished (run_01)' in report
    # The report names the trials it replayed: a report of another engine's trial is no trap.
    assert summary['trials'] == ['scene corridor on engine pybullet']
    assert 'Trials replayed as the runs made them: scene corridor on engine pybullet.' in report
    assert '](best/trajectory.png)' in report
    # What to try next: its one finished run reached the end, and so did the best bot, so
    # neither the paper's scale nor the open plane; the best bot off its one world.
    best = rows['run_00']['genome']
    assert best.endswith('run_00/best.json')
    assert summary['next_steps'] == [
        'Whether the best bot holds off its one exact world, on every engine: '
        f'`analyze --transfer {best} --out DIR`.']
    assert '## What to try next' in report and f'- {summary["next_steps"][0]}' in report
    assert [line[len('next: '):] for line in printed.splitlines()
            if line.startswith('next: ')] == summary['next_steps']

    # A single run folder is analysed the same way.
    single = tmp_path / 'single'
    code, _, _ = _analyze([str(experiment / 'run_01'), '--out', str(single), '--no-render'],
                          capsys)
    assert code == 0
    single_summary = json.loads((single / 'summary.json').read_text())
    assert single_summary['successes'] == 0
    # It has not finished: no advice on the scale yet; its best stopped short of the end.
    steps = single_summary['next_steps']
    assert len(steps) == 2 and '`analyze --transfer' in steps[0]
    assert steps[1].endswith('run_01/best.json --scene open`.')


def test_finished_runs_short_of_the_end_at_a_small_scale_are_pointed_to_the_paper_s(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'exp'
    for seed, scale in ((0, (40, 20)), (1, (100, 20))):
        _run_folder(experiment / f'run_{seed:02d}', [5.0, 20.0, 30.0 + seed], periods=30,
                    seed=seed, scale=scale)
        (experiment / f'run_{seed:02d}' / 'other_engine.json').write_text('{}')  # ended
    code, printed, _ = _analyze([str(experiment), '--out', str(tmp_path / 'out'), '--no-render',
                                 '--no-ablation'], capsys)
    assert code == 0, printed
    steps = json.loads((tmp_path / 'out' / 'summary.json').read_text())['next_steps']
    assert len(steps) == 3
    assert steps[0].startswith('2 of 2 finished runs stopped short, evolving 40 bots for up to '
                               '20 generations')  # the smaller budget of the two
    assert '`evolver --preset paper --runs 1 --out DIR`' in steps[0]
    assert '--scene open' in steps[2]


def test_a_run_has_finished_by_the_files_the_evolver_writes_at_its_end(tmp_path: Path) -> None:
    from snakebot_ros.analysis.runs import run_finished
    run = tmp_path / 'exp' / 'run_00'
    run.mkdir(parents=True)
    assert not run_finished(run)
    status = {'format': 'snakebot-run/1', 'run': 0, 'seed': 0, 'generations': 3, 'stop': '',
              'best_fitness': 1.0, 'best_generation': 0, 'evaluations': 10}
    (run / 'run.json').write_text(json.dumps(status))
    assert not run_finished(run)
    (run / 'run.json').write_text(json.dumps({**status, 'stop': 'stagnation'}))
    assert run_finished(run)
    (run / 'run.json').write_text('not json')
    assert not run_finished(run)
    # A folder written before there was a run.json: its checkpoint says the same.
    (run / 'run.json').unlink()
    (run / 'checkpoint.json').write_text(json.dumps({
        'seed': 0, 'generation': 2, 'stop': 'generations', 'best': {'fitness': 1.0}}))
    assert run_finished(run)
    (run / 'checkpoint.json').write_text('not json')
    assert not run_finished(run)
    (run / 'other_engine.json').write_text('{}')
    assert run_finished(run)
    (run / 'other_engine.json').unlink()
    (tmp_path / 'exp' / 'summary.json').write_text('{}')  # the whole experiment has ended
    assert run_finished(run)


def test_a_robust_run_is_replayed_in_its_own_worlds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A run that recorded a mean over perturbed worlds cannot replay to it in the nominal
    # world, but must in the worlds of its best's generation; a run scored in the nominal
    # world must replay there.
    from snakebot_ros.analysis.runs import load_run, replay_as_scored, scored_as
    experiment = tmp_path / 'exp'
    _run_folder(experiment / 'run_00', [10.0, 99.0], periods=30, seed=0, robust_worlds=2,
                recorded=99.0, generation=1)
    run = load_run(experiment / 'run_00')
    how = scored_as(run, 1)
    # (seed * 1000 + generation) * 1000 + i
    assert how.seeds == (1000, 1001) and len(how.trials) == 2
    assert how.trials[0].world != how.trials[1].world
    genome = load_genome(experiment / 'run_00' / 'best.json')
    again = replay_as_scored(run, genome, 1)
    assert again == pytest.approx(np.mean([run_trial(genome, t).fitness for t in how.trials]),
                                  abs=1e-12)
    save_genome(dataclasses.replace(genome, fitness=again), experiment / 'run_00' / 'best.json')
    _run_folder(experiment / 'run_01', [10.0, 99.0], periods=30, seed=1, recorded=99.0)
    _run_folder(experiment / 'run_02', [10.0, 99.0], periods=30, seed=2, robust_worlds=2,
                recorded=99.0, generation=1)
    out = tmp_path / 'out'
    code, printed, _ = _analyze([str(experiment), '--out', str(out), '--no-render'], capsys)
    assert code == 0, printed
    notes = json.loads((out / 'summary.json').read_text())['notes']
    replays = sorted(n for n in notes if 'replaying' in n)
    assert len(replays) == 2
    assert replays[0].startswith('run_01: replaying best.json scored')
    assert replays[1].startswith('run_02: replaying best.json in the worlds of its generation 1')
    assert any('robust mode' in n and n.endswith(': run_00 (2), run_02 (2)') for n in notes)


def _empty_bag(path: Path) -> None:
    with Writer(path, version=bags.BAG_VERSION, storage_plugin=StoragePlugin.MCAP):
        pass


def _foreign_bag(path: Path) -> None:
    store = bags.typestore()
    with Writer(path, version=bags.BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
        chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
        message = store.types['std_msgs/msg/String'](data='hello')
        writer.write(chatter, 0, store.serialize_cdr(message, 'std_msgs/msg/String'))


def test_bad_bags_exit_2_naming_the_path(recorded: tuple[Path, TrialResult], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    bag, _ = recorded
    missing = tmp_path / 'nothing'
    _fails([str(missing)], capsys, str(missing), 'no such')
    empty_dir = tmp_path / 'empty_dir'
    empty_dir.mkdir()
    _fails([str(empty_dir)], capsys, str(empty_dir), 'empty')
    empty_bag = tmp_path / 'empty_bag'
    _empty_bag(empty_bag)
    _fails([str(empty_bag)], capsys, str(empty_bag), 'empty')
    zero = tmp_path / 'zero_bytes'
    shutil.copytree(bag, zero)
    for mcap in zero.glob('*.mcap'):
        mcap.write_bytes(b'')
    _fails([str(zero)], capsys, str(zero))
    truncated = tmp_path / 'truncated'
    shutil.copytree(bag, truncated)
    for mcap in truncated.glob('*.mcap'):
        mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    _fails([str(truncated)], capsys, str(truncated), 'cannot read')
    foreign = tmp_path / 'foreign'
    _foreign_bag(foreign)
    _fails([str(foreign)], capsys, str(foreign), 'not a recorded')
    mcap_file = next(bag.glob('*.mcap'))
    _fails([str(mcap_file)], capsys, str(mcap_file), 'directory')


def test_bad_run_folders_exit_2_naming_the_path(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bare = tmp_path / 'run_bare'
    bare.mkdir()
    (bare / 'config.json').write_text('{}')
    save_genome(load_genome(GENOMES / 'sidewinder.json'), bare / 'best.json')
    _fails([str(bare)], capsys, str(bare), 'without statistics')
    header_only = tmp_path / 'run_header'
    _run_folder(header_only, [], periods=10, seed=0)
    _fails([str(header_only)], capsys, str(header_only / 'generations.csv'), 'no generations')
    garbled = tmp_path / 'run_garbled'
    _run_folder(garbled, [1.0, 2.0], periods=10, seed=0)
    text = (garbled / 'generations.csv').read_text().replace('2.000000', 'two', 1)
    (garbled / 'generations.csv').write_text(text)
    _fails([str(garbled)], capsys, str(garbled / 'generations.csv'), 'line 3')
    experiment = tmp_path / 'exp'
    (experiment / 'run_00').mkdir(parents=True)
    (experiment / 'run_00' / 'config.json').write_text('{}')
    _fails([str(experiment)], capsys, str(experiment), 'no run folder has statistics')
    stranger = tmp_path / 'stranger'
    stranger.mkdir()
    (stranger / 'notes.txt').write_text('hello')
    _fails([str(stranger)], capsys, str(stranger), 'neither')
    _fails([], capsys, 'BAG_DIR')


def test_report_lists_gif_frames(recorded: tuple[Path, TrialResult], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    # The GIF plays the whole recorded trial: one frame every --gif-every periods.
    from PIL import Image

    bag, _ = recorded
    out = tmp_path / 'gif'
    code, _, _ = _analyze([str(bag), '--out', str(out), '--no-ablation', '--gif-every', '12'],
                          capsys)
    assert code == 0
    with Image.open(out / 'trial.gif') as animation:
        assert animation.n_frames == math.ceil(PERIODS / 12)
        assert animation.size == (320, 240)
        assert np.asarray(animation.convert('RGB')).std() > 5
    assert 'sensor_use' not in json.loads((out / 'summary.json').read_text())


def test_out_must_be_new_empty_or_an_earlier_analysis(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    genome = str(GENOMES / 'sidewinder.json')
    quick = ['--genome', genome, '--duration', '0.4', '--no-render', '--no-ablation']
    mine = tmp_path / 'mine'
    mine.mkdir()
    (mine / 'notes.txt').write_text('hello')
    _fails([*quick, '--out', str(mine)], capsys, f'--out {mine}', 'did not write')
    assert [p.name for p in mine.iterdir()] == ['notes.txt']
    _fails(['--transfer', genome, '--out', str(mine)], capsys, f'--out {mine}', 'did not write')
    assert [p.name for p in mine.iterdir()] == ['notes.txt']
    a_file = tmp_path / 'file.txt'
    a_file.write_text('x')
    _fails([*quick, '--out', str(a_file)], capsys, f'--out {a_file}', 'not a directory')
    # An experiment folder holds a summary.json too, the evolver's: not one analyze wrote.
    experiment = tmp_path / 'exp'
    _run_folder(experiment / 'run_00', [10.0, 20.0], periods=10, seed=0)
    (experiment / 'summary.json').write_text(json.dumps({'runs': 1, 'successes': 0}))
    before = sorted(p.name for p in experiment.iterdir())
    _fails([str(experiment / 'run_00'), '--out', str(experiment)], capsys, f'--out {experiment}')
    assert sorted(p.name for p in experiment.iterdir()) == before
    # An empty folder is fine, and an analysis may be made again where it was made.
    empty = tmp_path / 'empty'
    empty.mkdir()
    for _ in range(2):
        code, _, err = _analyze([*quick, '--out', str(empty)], capsys)
        assert code == 0, err
    assert json.loads((empty / 'analysis.json').read_text())['kind'] == 'trial'
    assert json.loads((empty / 'summary.json').read_text())['periods'] == 10
    # So may a run's, into the folder an analysis of an earlier version wrote (no marker).
    earlier = tmp_path / 'earlier'
    earlier.mkdir()
    (earlier / 'summary.json').write_text(json.dumps({'origin': 'run x', 'figures': {}}))
    (earlier / 'report.md').write_text('# Experiment analysis\n')
    code, _, err = _analyze([str(experiment / 'run_00'), '--out', str(earlier), '--no-render',
                             '--duration', '0.4'], capsys)
    assert code == 0, err
    assert json.loads((earlier / 'summary.json').read_text())['runs'] == 1


def test_the_success_rule_reads_as_the_runs_own_configuration(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The quick preset: at most 20 generations, and the paper's window of 40 in its settings.
    run = tmp_path / 'exp' / 'run_00'
    _run_folder(run, [10.0, 20.0], periods=10, seed=0, genome=False)
    record = json.loads((run / 'config.json').read_text())
    record['config']['generations'] = 20
    (run / 'config.json').write_text(json.dumps(record))
    (tmp_path / 'exp' / 'experiment.json').write_text(json.dumps(
        {'format': 'snakebot-evolution/1', 'config': record['config']}))
    for source in (run, tmp_path / 'exp'):
        out = tmp_path / f'out_{source.name}'
        code, printed, err = _analyze([str(source), '--out', str(out), '--no-render'], capsys)
        assert code == 0, err
        rule = json.loads((out / 'summary.json').read_text())['success_rule']
        assert rule == 'best fitness >= 150 within 20 generations'
        assert f'(rule: {rule})' in (out / 'report.md').read_text()


def test_a_generations_table_that_lost_its_end_is_refused_and_nothing_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    experiment = tmp_path / 'exp'
    _run_folder(experiment / 'run_00', [10.0, 20.0, 151.0], periods=10, seed=0, genome=False)
    _run_folder(experiment / 'run_01', [5.0, 6.0], periods=10, seed=1, genome=False)
    out = tmp_path / 'out'
    code, _, err = _analyze([str(experiment), '--out', str(out), '--no-render'], capsys)
    assert code == 0, err
    before = {path: path.read_bytes() for path in out.rglob('*') if path.is_file()}
    table = experiment / 'run_00' / 'generations.csv'
    # The last row loses its end: 151.000000 became 15, which would read as a number.
    text = table.read_text()
    table.write_text(text[:text.rindex('151.0') + 2])
    # One line naming the file and the line, exit 2, the earlier analysis left as it was:
    # a run of the experiment is not left out for it, nor analysed up to its last whole row.
    _fails([str(experiment), '--out', str(out), '--no-render'], capsys, str(table),
           'cut off in line 4', 'lost its end')
    assert {path: path.read_bytes() for path in out.rglob('*') if path.is_file()} == before
    # So is a table whose only generation is cut off, or whose cell was changed.
    single = tmp_path / 'run_single'
    _run_folder(single, [10.0], periods=10, seed=0, genome=False)
    (single / 'generations.csv').write_text((single / 'generations.csv').read_text()[:-3])
    _fails([str(single), '--out', str(tmp_path / 'single_out')], capsys,
           str(single / 'generations.csv'), 'cut off in line 2')
    assert not (tmp_path / 'single_out').exists()
    table.write_text(text.replace('20.000000', '2O.000000'))
    _fails([str(experiment), '--out', str(tmp_path / 'garbled_out'), '--no-render'], capsys,
           str(table), 'line 3', 'column best')
    assert not (tmp_path / 'garbled_out').exists()


def test_an_output_folder_holds_one_analysis_and_nothing_stale(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # An earlier genome's snapshots and GIF must not stay beside a later analysis that drew
    # none; a file the user put there is not analyze's to remove.
    out = tmp_path / 'earlier'
    first = ['--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--duration',
             '0.4', '--no-ablation', '--gif-every', '5', '--out', str(out)]
    code, _, err = _analyze(first, capsys)
    assert code == 0, err
    assert (out / 'snapshots.png').exists() and (out / 'trial.gif').exists()
    listed = json.loads((out / 'analysis.json').read_text())['files']
    assert set(TRIAL_FILES) <= set(listed) and 'analysis.json' not in listed
    (out / 'notes.txt').write_text('mine')
    other = tmp_path / 'other.json'
    save_genome(dataclasses.replace(load_genome(GENOMES / 'sidewinder.json'),
                                    lrf=dataclasses.replace(load_genome(
                                        GENOMES / 'sidewinder.json').lrf, range_cm=30.0)),
                other)
    code, _, err = _analyze(['--genome', str(other), '--scene', 'open', '--duration', '0.4',
                             '--no-ablation', '--no-render', '--out', str(out)], capsys)
    assert code == 0, err
    left = sorted(path.name for path in out.iterdir())
    assert left == sorted(['analysis.json', 'notes.txt', 'trajectory.png', 'lrf.png',
                           'angles.png', 'summary.json', 'report.md'])
    assert json.loads((out / 'summary.json').read_text())['origin'] == f'genome {other}'
    assert (out / 'notes.txt').read_text() == 'mine'


def test_a_genome_s_analysis_without_out_goes_under_out_not_into_the_working_folder(
        tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.analyze', '--genome',
         str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--duration', '0.2',
         '--no-render', '--no-ablation'],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == ['out']
    report = tmp_path / 'out' / 'analysis_sidewinder' / 'report.md'
    assert report.is_file()
    assert done.stdout.splitlines()[-1] == f'report: {report.relative_to(tmp_path)}'


def test_an_analysis_made_before_folders_listed_their_files_is_replaced_too(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The marker of an earlier version holds no list: what it could have written goes.
    out = tmp_path / 'old'
    out.mkdir()
    (out / 'analysis.json').write_text(json.dumps({'format': 'snakebot-analysis/1',
                                                   'kind': 'trial', 'source': 'genome x'}))
    for name in ('snapshots.png', 'trial.gif', 'summary.json', 'notes.txt'):
        (out / name).write_text('earlier')
    code, _, err = _analyze(['--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open',
                             '--duration', '0.4', '--no-ablation', '--no-render', '--out',
                             str(out)], capsys)
    assert code == 0, err
    assert not (out / 'snapshots.png').exists() and not (out / 'trial.gif').exists()
    assert (out / 'notes.txt').read_text() == 'earlier'


def test_a_trial_s_analysis_says_what_it_does_before_the_wait(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # `analyze --genome G` was silent for 20-40 s (the trial, two more trials, the renders).
    argv = ['--genome', str(GENOMES / 'sidewinder.json'), '--scene', 'open', '--duration', '0.4',
            '--no-render']
    assert main([*argv, '--out', str(tmp_path / 'a')]) == 0
    assert capsys.readouterr().err.splitlines() == [
        'analyze: simulating the trial, then drawing its figures, and two more trials (the lrf '
        'held at 0, the chaos floor): tens of seconds']
    assert main([*argv, '--no-ablation', '--out', str(tmp_path / 'b')]) == 0
    assert capsys.readouterr().err.splitlines() == [
        'analyze: simulating the trial, then drawing its figures: tens of seconds']
