"""``evolver --method cmaes --family steered``: CMA-ES over a steered gait's numbers with the
wall estimator in the loop, through the evolver's run folders, checks, resume and analysis.

Tiny budgets and 1 s trials on MuJoCo, the real physics.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from snakebot_ros.cli.common import genome_trial, load_controller_file
from snakebot_ros.cli.evolver import build_parser, experiment_options
from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution import cmaes
from snakebot_ros.evolution.cache import FitnessCache
from snakebot_ros.evolution.executors import ProcessExecutor
from snakebot_ros.evolution.families import (STEERED_FIXED, default_steered_fixed,
                                             steered_family)
from snakebot_ros.evolution.run import continue_run, plan_experiment
from snakebot_ros.sim.controllers.steered import (GAINS, LEVERS, SteeredGait, load_steered,
                                                  steered_from_dict)
from snakebot_ros.sim.trial import run_trial
from tests.conftest import GENOMES, REPO
from tests.test_cmaes import evolver, planned

START = REPO / 'results' / 'wall_estimator' / 'steered.json'
TINY = ['--method', 'cmaes', '--family', 'steered', '--start-from', str(START), '--scene',
        'corridor', '--seed', '3', '--population', '4', '--budget', '8', '--trial-periods', '25',
        '--workers', '2']
SAME_BYTES = ('run_00/best.json', 'run_00/trials.csv', 'run_00/best_gen_000.json',
              'run_00/best_gen_001.json', 'run_00/other_engine.json', 'run_00/robust.json')
"""Files that hold no wall time: equal bytes for equal runs."""


def steered_file(path: Path) -> SteeredGait:
    loaded = load_controller_file(str(path), max_range_cm=69.0)
    assert isinstance(loaded, SteeredGait), path
    return loaded


def replayed(path: Path) -> float:
    """The fitness ``evaluate --genome PATH`` gives: the file read and its trial chosen as
    ``evaluate`` does (the engine and scene its provenance records), then simulated."""
    gait = steered_file(path)
    trial, _ = genome_trial('evaluate', gait, TrialConfig(periods=25), source=str(path))
    return run_trial(gait, trial, full_trace=False).fitness


@pytest.fixture(scope='module')
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny steered search: 8 candidates in 2 generations, with a holdout choice."""
    out = tmp_path_factory.mktemp('steered') / 'tiny'
    assert evolver(*TINY, '--holdout', '2', '--out', str(out)) == 0
    return out


def test_a_steered_search_writes_steered_gaits_that_replay_to_their_fitness(tiny: Path) -> None:
    run = tiny / 'run_00'
    best = steered_file(run / 'best.json')
    provenance = best.provenance or {}
    assert provenance['family'] == 'steered' and provenance['method'] == 'cmaes'
    assert provenance['engine'] == 'mujoco' and provenance['seed'] == 3
    family = steered_family()
    assert set(provenance['parameters']) == set(family.names) and family.dimension == 16
    # The fixed members are the start file's; the searched ones are the point's.
    start = load_steered(START)
    assert family.fixed_of(best) == family.fixed_of(start)
    assert best == family.controller(provenance['unit_box'], family.fixed_of(start),
                                     fitness=best.fitness, provenance=provenance)
    assert 40.0 <= (best.max_rate_deg_s or 0.0) <= 100.0
    # Every file of the run folder is a steered gait that evaluate replays to its fitness.
    assert best.fitness is not None and replayed(run / 'best.json') == best.fitness
    for name in ('best_gen_000.json', 'best_gen_001.json', 'selected.json'):
        gait = steered_file(run / name)
        assert gait.fitness is not None and replayed(run / name) == gait.fitness, name
    # The experiment records the family, its fixed members and the start point.
    record = json.loads((tiny / 'experiment.json').read_text())
    assert record['options']['steered_start'] == str(START)
    assert record['family']['name'] == 'steered'
    assert [p['name'] for p in record['family']['parameters']] == list(family.names)
    settings = record['config']['cmaes']
    assert settings['steered_fixed'] == family.fixed_of(start)
    assert tuple(settings['x0']) == family.point_of(start)
    other = json.loads((run / 'other_engine.json').read_text())
    assert set(other['engines']) == {'pybullet', 'ode'} and not other['failed']
    assert other['genome_fitness'] == best.fitness
    robust = json.loads((run / 'robust.json').read_text())
    assert robust['worlds'] == 8 and robust['genome_fitness'] == best.fitness
    holdout = json.loads((run / 'holdout.json').read_text())
    assert holdout['failed'] == 0 and len(holdout['rows']) >= 1


def test_the_same_steered_search_gives_the_same_bytes_on_one_worker(tiny: Path,
                                                                    tmp_path: Path) -> None:
    again = tmp_path / 'again'
    assert evolver(*TINY[:-1], '1', '--out', str(again)) == 0
    for name in SAME_BYTES:
        assert (tiny / name).read_bytes() == (again / name).read_bytes(), name


def test_an_interrupted_steered_search_resumes_to_the_same_candidates(tiny: Path,
                                                                      tmp_path: Path) -> None:
    out = tmp_path / 'cut'
    config = planned(*TINY, out=out)
    with ProcessExecutor(2) as executor:
        state = continue_run(config, 0, out / 'run_00', executor, stop_after=1)
    assert not state.stop and len(state.rows) == 1
    record = json.loads((tiny / 'experiment.json').read_text())
    (out / 'experiment.json').write_text(json.dumps(record))
    assert evolver('--resume', '--out', str(out)) == 0
    for name in SAME_BYTES:
        assert (tiny / name).read_bytes() == (out / name).read_bytes(), name


def test_a_steered_best_starts_another_search_at_its_point(tiny: Path, tmp_path: Path) -> None:
    best = tiny / 'run_00' / 'best.json'
    out = tmp_path / 'refined'
    config = planned('--method', 'cmaes', '--family', 'steered', '--resume-from', str(best),
                     '--trial-periods', '5', out=out)
    assert config.cmaes is not None
    gait = steered_file(best)
    assert list(config.cmaes.x0 or ()) == (gait.provenance or {})['unit_box']
    assert config.cmaes.steered_fixed == steered_family().fixed_of(gait)


def test_analyze_reads_a_steered_search(tiny: Path, tmp_path: Path) -> None:
    from snakebot_ros.cli.analyze import main as analyze
    copy = tmp_path / 'copy'
    shutil.copytree(tiny, copy)
    assert analyze([str(copy), '--out', str(tmp_path / 'analysis'), '--no-render',
                    '--no-ablation']) == 0
    summary = json.loads((tmp_path / 'analysis' / 'summary.json').read_text())
    best = steered_file(tiny / 'run_00' / 'best.json')
    assert summary['per_run'][0]['replayed_fitness'] == best.fitness
    assert not summary['notes']


def _changed(tmp_path: Path, section: str, name: str, value: object) -> Path:
    data = json.loads(START.read_text())
    data.setdefault(section, {})[name] = value
    path = tmp_path / 'start.json'
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(('section', 'name', 'value', 'words'), [
    ('feedback', 'k_e', 8.0, "feedback.k_e: 8 is outside the steered family's range [-6, 6]"),
    ('levers', 'arc', 0.3, 'levers.arc: 0.3 is outside'),
    ('controller', 'max_rate_deg_s', 120.0, 'controller.max_rate_deg_s: 120 is outside'),
    ('lrf', 'sampling', 'sometimes', 'lrf.sampling'),
    ('estimator', 'memory', 5, 'estimator.memory: unknown field'),
])
def test_a_bad_start_file_is_refused_in_one_line_naming_the_field(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], section: str, name: str,
        value: object, words: str) -> None:
    start = _changed(tmp_path, section, name, value)
    out = tmp_path / 'new'
    args = [*TINY[:TINY.index('--start-from') + 1], str(start), '--out', str(out)]
    assert evolver(*args) == 2
    err = capsys.readouterr().err
    assert words in err and str(start) in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize(('args', 'words'), [
    (['--start-from', str(GENOMES / 'sidewinder.json')], 'format'),
    (['--resume-from', str(GENOMES / 'sidewinder.json')], 'format'),
    (['--start-from', str(START), '--resume-from', str(START)], 'give one'),
    (['--max-rate', '60'], '--max-rate: the steered family searches its rate limit'),
])
def test_steered_options_are_checked_in_one_line(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str],
                                                 args: list[str], words: str) -> None:
    out = tmp_path / 'new'
    assert evolver('--method', 'cmaes', '--family', 'steered', *args, '--out', str(out)) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_start_from_is_an_option_of_the_steered_family_only(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert evolver('--method', 'cmaes', '--start-from', str(START), '--out',
                   str(tmp_path / 'a')) == 2
    assert '--start-from: an option of --family steered' in capsys.readouterr().err
    assert evolver('--start-from', str(START), '--out', str(tmp_path / 'b')) == 2
    assert '--start-from is an option of --method cmaes' in capsys.readouterr().err


def test_without_a_start_file_the_family_keeps_the_committed_gait_s_sensors(
        tmp_path: Path) -> None:
    config = planned('--method', 'cmaes', '--family', 'steered', out=tmp_path / 'none')
    assert config.cmaes is not None and config.cmaes.x0 is None
    assert config.cmaes.steered_fixed == default_steered_fixed() == \
        steered_family().fixed_of(load_steered(START))
    assert config.population == 12  # CMA's default for 16 numbers


def test_the_middle_of_the_feedback_ranges_is_no_feedback_and_the_point_round_trips() -> None:
    family = steered_family()
    x = [0.3] * family.dimension
    for name in (*GAINS, *LEVERS):
        x[family.names.index(name)] = 0.5
    gait = family.controller(x, default_steered_fixed())
    # Gains and levers 0 exactly: the open gait's commands (tests/test_controllers.py).
    assert all(value == 0.0 for value in (*gait.gains.values(), *gait.levers.values()))
    assert set(STEERED_FIXED) <= set(gait.to_dict())
    again = family.point_of(gait)
    assert family.controller(again, default_steered_fixed()) == gait
    # Every searched range lies inside what the file format accepts.
    low = family.controller([0.0] * family.dimension, default_steered_fixed())
    high = family.controller([1.0] * family.dimension, default_steered_fixed())
    assert steered_from_dict(low.to_dict()) == low and steered_from_dict(high.to_dict()) == high


def test_the_cache_keys_a_steered_gait_by_its_exact_content() -> None:
    family = steered_family()
    fixed = default_steered_fixed()
    x = [0.4] * family.dimension
    gait = family.controller(x, fixed)
    scored = family.controller(x, fixed, fitness=12.5, provenance={'run': 1})
    x[family.names.index('k_psi')] = 0.4 + 1e-9
    nudged = family.controller(x, fixed)
    assert nudged.gains['k_psi'] == gait.gains['k_psi']  # the same file, to 6 decimals
    x[family.names.index('k_psi')] = 0.41
    other = family.controller(x, fixed)
    keys = FitnessCache().keys([gait, scored, nudged, other], TrialConfig(periods=5))
    assert keys[0] == keys[1] == keys[2] != keys[3]


def test_a_steered_configuration_starts_from_its_file_s_numbers(tmp_path: Path) -> None:
    config = planned(*TINY, out=tmp_path / 'none')
    fixed, x0 = cmaes.steered_start(START, '--start-from', config)
    assert config.cmaes is not None and config.cmaes.x0 == x0
    start = load_steered(START)
    first = cmaes.candidate_genome(config, x0)
    assert isinstance(first, SteeredGait)
    # The committed gait, within the 6 decimals a searched number is written with; with no
    # rate limit of its own it starts at the highest searched one.
    for name, value in start.gait.items():
        assert first.gait[name] == pytest.approx(value, abs=1e-6)
    for name, value in {**start.gains, **start.levers}.items():
        got = first.gains[name] if name in GAINS else first.lever(name)
        assert got == pytest.approx(value, abs=1e-6)
    assert start.max_rate_deg_s is None and first.max_rate_deg_s == 100.0
    assert fixed == steered_family().fixed_of(start)


def test_a_robust_steered_search_scores_the_mean_of_its_generation_s_worlds(
        tmp_path: Path) -> None:
    from snakebot_ros.analysis.runs import load_run, replay_as_scored
    out = tmp_path / 'robust'
    assert evolver('--method', 'cmaes', '--family', 'steered', '--scene', 'corridor', '--seed',
                   '1', '--population', '2', '--budget', '2', '--trial-periods', '25',
                   '--workers', '2', '--robust', '2', '--perturb-set', 'model',
                   '--out', str(out)) == 0
    best = steered_file(out / 'run_00' / 'best.json')
    generation = (best.provenance or {})['generation']
    assert best.fitness is not None
    assert replay_as_scored(load_run(out / 'run_00'), best, generation) == \
        pytest.approx(best.fitness, abs=1e-9)


def test_analyze_transfer_checks_a_steered_best(tiny: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from snakebot_ros.cli.analyze import main as analyze
    best = tiny / 'run_00' / 'best.json'
    out = tmp_path / 'transfer'
    assert analyze(['--transfer', str(best), '--worlds', '2', '--duration', '1', '--out',
                    str(out)]) == 0
    summary = json.loads((out / 'transfer.json').read_text())
    assert summary['genome_fitness'] == steered_file(best).fitness
    assert 'robust success' in capsys.readouterr().out


def test_resuming_after_the_start_file_changed_is_refused(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    start = tmp_path / 'start.json'
    shutil.copy(START, start)
    out = tmp_path / 'run'
    args = ['--method', 'cmaes', '--family', 'steered', '--start-from', str(start), '--scene',
            'open', '--population', '2', '--budget', '4', '--trial-periods', '5']
    experiment = plan_experiment(out, experiment_options(build_parser().parse_args(
        [*args, '--out', str(out)])), resume=False)
    with ProcessExecutor(1) as executor:
        continue_run(experiment.config, 0, out / 'run_00', executor, stop_after=1)
    (out / 'experiment.json').write_text(json.dumps(experiment.record()))
    assert plan_experiment(out, {}, resume=True).config == experiment.config
    _changed(tmp_path, 'lrf', 'range_cm', 40.0)  # rewrites start.json
    capsys.readouterr()
    assert evolver('--resume', '--out', str(out)) == 2
    err = capsys.readouterr().err
    assert 'differs from what its options give' in err and len(err.strip().splitlines()) == 1


def test_the_run_tables_read_a_steered_search_and_diagnose_refuses_it(
        tiny: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from snakebot_ros.cli.analyze import main as analyze
    assert analyze(['--transfer-table', str(tiny)]) == 0
    assert f'{tiny.name}/run_00 | ' in capsys.readouterr().out
    with pytest.raises(SystemExit) as exited:
        analyze(['--diagnose', str(tiny / 'run_00')])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert 'a --method cmaes run' in err and len(err.strip().splitlines()) == 1


def test_a_steered_candidate_carries_the_run_s_fitness_reading(tmp_path: Path) -> None:
    config = planned('--method', 'cmaes', '--family', 'steered', '--fitness', 'path',
                     out=tmp_path / 'none')
    candidate = cmaes.candidate_genome(config, [0.5] * 16)
    assert isinstance(candidate, SteeredGait) and candidate.fitness_reading == 'path'
    assert candidate.to_dict()['fitness_reading'] == 'path'


def test_a_cmaes_experiment_recorded_before_the_steered_family_resumes(tmp_path: Path) -> None:
    out = tmp_path / 'open'
    args = ['--method', 'cmaes', '--scene', 'open', '--population', '2', '--budget', '4',
            '--trial-periods', '5', '--out', str(out)]
    experiment = plan_experiment(out, experiment_options(build_parser().parse_args(args)),
                                 resume=False)
    with ProcessExecutor(1) as executor:
        continue_run(experiment.config, 0, out / 'run_00', executor, stop_after=1)
    record = experiment.record()
    del record['options']['steered_start']
    del record['config']['cmaes']['steered_start'], record['config']['cmaes']['steered_fixed']
    (out / 'experiment.json').write_text(json.dumps(record))
    resumed = plan_experiment(out, {}, resume=True)
    assert resumed.config == experiment.config and resumed.options['steered_start'] == ''
