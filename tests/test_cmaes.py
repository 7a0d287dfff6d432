"""``evolver --method cmaes``: CMA-ES over a gait family, through the evolver's machinery.

Tiny budgets and 1 s trials, but the real physics; the committed baselines (made by the
separate script that preceded the method) are reproduced candidate for candidate.
"""
from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import math
import re
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from snakebot_ros.cli.evolver import build_parser, experiment_options, main
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.evolution import cmaes
from snakebot_ros.evolution.config import ConfigError, EvolutionConfig
from snakebot_ros.evolution.executors import ProcessExecutor
from snakebot_ros.evolution.families import FAMILY_NAMES, family_of, gait_family
from snakebot_ros.evolution.run import (continue_run, generation_world_seeds, plan_experiment,
                                        run_evolution, trials_per_run)
from snakebot_ros.genome import load_genome
from snakebot_ros.gp.tree import to_sexpr, uses
from snakebot_ros.perturb import load_perturbation_set
from snakebot_ros.sim.trial import run_trial
from tests.cmaes_support import legacy_config
from tests.conftest import GENOMES, REPO

BASELINES = REPO / 'results' / 'baselines'
TINY = ['--method', 'cmaes', '--scene', 'corridor', '--seed', '3', '--population', '4',
        '--budget', '8', '--trial-periods', '25', '--workers', '2']
SAME_BYTES = ('run_00/best.json', 'run_00/trials.csv', 'run_00/best_gen_000.json',
              'run_00/best_gen_001.json', 'run_00/other_engine.json', 'run_00/robust.json')
"""Files that hold no wall time: equal bytes for equal runs."""


def evolver(*args: str) -> int:
    """``evolver`` in this process; its exit status."""
    try:
        return main(list(args))
    except SystemExit as exit_:
        return int(exit_.code or 0)


def planned(*args: str, out: Path) -> EvolutionConfig:
    """The configuration an ``evolver`` command line gives, nothing written."""
    parsed = build_parser().parse_args([*args, '--out', str(out)])
    return plan_experiment(out, experiment_options(parsed), resume=False).config


def trial(scene: str = 'corridor', periods: int = 25, engine: str = 'mujoco') -> TrialConfig:
    return TrialConfig(scene=scene, periods=periods, physics=PhysicsConfig(engine=engine))


def rows(path: Path) -> list[dict[str, str]]:
    opener: Any = gzip.open if path.suffix == '.gz' else open
    with opener(path, 'rt', encoding='utf-8') as stream:
        return list(csv.DictReader(stream))


@pytest.fixture(scope='module')
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny experiment: 8 candidates of the open family in 2 generations."""
    out = tmp_path_factory.mktemp('cmaes') / 'tiny'
    assert evolver(*TINY, '--out', str(out)) == 0
    return out


def test_a_run_writes_the_evolver_s_run_folder(tiny: Path) -> None:
    for name in ('experiment.json', 'summary.json', 'summary.csv', 'run_00/config.json',
                 'run_00/run.json', 'run_00/generations.csv', 'run_00/checkpoint.json',
                 'run_00/trials.csv', *SAME_BYTES):
        assert (tiny / name).is_file(), name
    genome = load_genome(tiny / 'run_00' / 'best.json')
    assert not uses(genome.horizontal, 'lrf') and not uses(genome.vertical, 'lrf')
    provenance = genome.provenance or {}
    assert provenance['seed'] == 3 and provenance['method'] == 'cmaes'
    assert provenance['engine'] == 'mujoco' and provenance['family'] == 'open'
    assert set(provenance['parameters']) == set(gait_family('open').names)
    # The best is what the trial gives, and what its point rebuilds.
    assert run_trial(genome, trial(), full_trace=False).fitness == genome.fitness
    assert gait_family('open').genome(provenance['unit_box']).horizontal == genome.horizontal
    table = rows(tiny / 'run_00' / 'generations.csv')
    assert [int(row['evaluations']) for row in table] == [4, 4]
    candidates = rows(tiny / 'run_00' / 'trials.csv')
    assert len(candidates) == 8 and max(float(r['fitness']) for r in candidates) == \
        pytest.approx(genome.fitness, abs=1e-6)
    status = json.loads((tiny / 'run_00' / 'run.json').read_text())
    assert status['stop'] == 'budget' and status['evaluations'] == 8
    record = json.loads((tiny / 'experiment.json').read_text())
    assert record['options']['method'] == 'cmaes' and record['options']['budget'] == 8
    assert record['config']['cmaes']['family'] == 'open' and record['family']['name'] == 'open'
    summary = json.loads((tiny / 'summary.json').read_text())
    assert summary['best']['fitness'] == genome.fitness
    other = json.loads((tiny / 'run_00' / 'other_engine.json').read_text())
    assert set(other['engines']) == {'pybullet', 'ode'} and not other['failed']
    robust = json.loads((tiny / 'run_00' / 'robust.json').read_text())
    assert robust['worlds'] == 8 and robust['genome_fitness'] == genome.fitness


def test_the_same_command_gives_the_same_bytes_on_one_worker(tiny: Path, tmp_path: Path) -> None:
    again = tmp_path / 'again'
    assert evolver(*TINY[:-1], '1', '--out', str(again)) == 0
    for name in SAME_BYTES:
        assert (tiny / name).read_bytes() == (again / name).read_bytes(), name


def test_an_interrupted_run_resumes_to_the_same_candidates(tiny: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    out = tmp_path / 'cut'
    config = planned(*TINY, out=out)
    with ProcessExecutor(2) as executor:
        state = continue_run(config, 0, out / 'run_00', executor, stop_after=1)
    assert not state.stop and len(state.rows) == 1
    # The rest of the experiment's files, as the evolver writes them before its first run.
    (out / 'experiment.json').write_text(json.dumps(json.loads(
        (tiny / 'experiment.json').read_text())))
    assert evolver('--resume', '--out', str(out)) == 0
    for name in SAME_BYTES:
        assert (tiny / name).read_bytes() == (out / name).read_bytes(), name
    record = json.loads((out / 'run_00' / 'config.json').read_text())
    assert record['resumed'] == [{'generation': 1, 'code': record['code']}]
    # Resuming again changes nothing (a finished run goes on nowhere); another option is
    # refused in one line.
    assert evolver('--resume', '--out', str(out)) == 0
    assert json.loads((out / 'run_00' / 'config.json').read_text()) == record
    capsys.readouterr()
    assert evolver('--resume', '--budget', '12', '--out', str(out)) == 2
    assert '--budget 12 differs' in capsys.readouterr().err
    assert evolver(*TINY, '--out', str(out)) == 2  # never overwritten


def test_a_checkpoint_that_does_not_replay_is_refused(tiny: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    import shutil
    out = tmp_path / 'copy'
    shutil.copytree(tiny, out)
    path = out / 'run_00' / 'checkpoint.json'
    data = json.loads(path.read_text())
    data['generations'][1]['x'][0][0] = 0.5
    path.write_text(json.dumps(data))
    capsys.readouterr()
    assert evolver('--resume', '--out', str(out)) == 2
    assert 'generation 1 does not replay identically' in capsys.readouterr().err
    path.write_text(path.read_text()[:-20])
    assert evolver('--resume', '--out', str(out)) == 2
    err = capsys.readouterr().err
    assert str(path) in err and 'not valid JSON' in err and len(err.splitlines()) == 1
    data['generations'][0]['fitness'] = 'high'
    path.write_text(json.dumps(data))
    assert evolver('--resume', '--out', str(out)) == 2
    assert 'generations[0].fitness' in capsys.readouterr().err


def test_restarts_follow_cma_s_own_stops_and_replay(tmp_path: Path) -> None:
    # A tolerance CMA reaches at once makes it restart every few generations.
    out = tmp_path / 'restarts'
    config = planned('--method', 'cmaes', '--scene', 'open', '--population', '3', '--budget',
                     '29', '--trial-periods', '5', out=out)
    assert config.cmaes is not None
    config = dataclasses.replace(config, cmaes=dataclasses.replace(config.cmaes, tolx=0.24))
    with ProcessExecutor(2) as executor:
        first = continue_run(config, 0, out / 'run_00', executor, stop_after=6)
        assert isinstance(first, cmaes.CmaesState)
        final = continue_run(config, 0, out / 'run_00', executor)
    assert isinstance(final, cmaes.CmaesState)
    restarts = [generation.restart for generation in final.history]
    assert restarts[-1] >= 2 and restarts == sorted(restarts)
    assert all(g.stop for g, after in zip(final.history, final.history[1:], strict=False)
               if after.restart > g.restart)
    # After a restart CMA starts from a new mean, drawn from (seed, restart).
    started = next(g for g in final.history if g.restart == 1)
    strategy = cmaes.new_strategy(config, 0, 1)
    assert np.array_equal(strategy.ask(), started.x)
    assert final.history[:6] == first.history
    assert final.trials == 29 and len(final.history[-1].x) == 2  # the last one, cut short
    assert not final.history[-1].told


def test_robust_candidates_score_their_mean_over_fresh_worlds(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    from snakebot_ros.analysis.runs import load_run, replay_as_scored
    out = tmp_path / 'robust'
    assert evolver('--method', 'cmaes', '--scene', 'open', '--seed', '1', '--population', '3',
                   '--budget', '3', '--trial-periods', '25', '--workers', '2', '--robust', '2',
                   '--max-rate', '60', '--out', str(out)) == 0
    genome = load_genome(out / 'run_00' / 'best.json')
    assert genome.max_rate_deg_s == 60.0
    from snakebot_ros.evolution.run import generation_trials
    config = planned('--method', 'cmaes', '--scene', 'open', '--trial-periods', '25',
                     '--robust', '2', out=tmp_path / 'none')
    worlds = generation_trials(config, config.trial, 1, 0)
    assert generation_world_seeds(1, 0, 2) == [1000000, 1000001]
    drawn = load_perturbation_set('default')
    assert [w.world for w in worlds] == [drawn.draw(seed, config.trial.robot)
                                         for seed in (1000000, 1000001)]
    scores = [run_trial(genome, world, full_trace=False).fitness for world in worlds]
    assert genome.fitness == pytest.approx(sum(scores) / 2, rel=1e-12)
    # The analysis replays it in the worlds of its generation, as for a GP run.
    assert replay_as_scored(load_run(out / 'run_00'), genome, 0) == \
        pytest.approx(genome.fitness, abs=1e-9)
    capsys.readouterr()
    assert evolver('--resume', '--robust', '3', '--out', str(out)) == 2
    assert '--robust 3 differs' in capsys.readouterr().err


def test_robust_engines_score_each_world_on_its_engine_and_the_worse_engine_decides(
        tmp_path: Path) -> None:
    out = tmp_path / 'both'
    assert evolver('--method', 'cmaes', '--scene', 'open', '--seed', '2', '--population', '2',
                   '--budget', '2', '--trial-periods', '25', '--workers', '2', '--robust', '2',
                   '--robust-engines', 'mujoco,pybullet', '--robust-statistic', 'engine_min',
                   '--out', str(out)) == 0
    genome = load_genome(out / 'run_00' / 'best.json')
    from snakebot_ros.evolution.run import generation_trials
    config = planned('--method', 'cmaes', '--scene', 'open', '--trial-periods', '25',
                     '--robust', '2', '--robust-engines', 'mujoco,pybullet',
                     out=tmp_path / 'none')
    worlds = generation_trials(config, config.trial, 2, 0)
    assert [world.physics.engine for world in worlds] == ['mujoco', 'pybullet']
    scores = [run_trial(genome, world, full_trace=False).fitness for world in worlds]
    assert genome.fitness == pytest.approx(min(scores), rel=1e-12)
    assert scores[0] != scores[1]


@pytest.mark.parametrize(('args', 'words'), [
    (['--method', 'nope'], '--method: unknown method'),
    (['--method', 'cmaes', '--family', 'nope'], '--family: unknown gait family'),
    (['--method', 'cmaes', '--budget', '0'], '--budget 0'),
    (['--method', 'cmaes', '--budget', 'many'], '--budget'),
    (['--method', 'cmaes', '--sigma0', '0'], '--sigma0 0'),
    (['--method', 'cmaes', '--sigma0', '1.5'], '--sigma0 1.5'),
    (['--method', 'cmaes', '--population', '1'], '--population 1'),
    (['--method', 'cmaes', '--generations', '5'], '--generations is an option of --method gp'),
    (['--method', 'cmaes', '--wave-seeds', '0.5'], '--wave-seeds is an option of --method gp'),
    (['--method', 'cmaes', '--time-unit', 'step'], '--time-unit is an option of --method gp'),
    (['--family', 'open'], '--family is an option of --method cmaes'),
    (['--budget', '10'], '--budget is an option of --method cmaes'),
    (['--method', 'cmaes', '--seed', '4000000'], '--seed 4000000'),
    (['--method', 'cmaes', '--robust', '1', '--robust-engines', 'mujoco,pybullet'],
     'needs --robust 2'),
    (['--method', 'cmaes', '--max-rate', '0.5'], '--max-rate 0.5'),
    (['--method', 'cmaes', '--robust', '2', '--perturb-set', 'nosuch'], 'nosuch'),
    (['--method', 'cmaes', '--resume-from', 'missing.json'], '--resume-from missing.json'),
    (['--method', 'cmaes', '--resume-from', str(GENOMES / 'sidewinder.json')],
     'not the best of a CMA-ES run'),
])
def test_bad_options_are_refused_in_one_line_with_status_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
        words: str) -> None:
    out = tmp_path / 'new'
    assert evolver(*args, '--out', str(out)) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_the_default_budget_is_a_gp_run_s_genomes(tmp_path: Path) -> None:
    paper = planned('--method', 'cmaes', '--preset', 'paper', out=tmp_path / 'a')
    assert paper.cmaes is not None and paper.cmaes.budget == 7844 and paper.runs == 20
    assert paper.population == 10 and paper.generations == 785  # the last one of 4
    assert trials_per_run(paper) == 7844
    sensing = planned('--method', 'cmaes', '--family', 'sensing', '--robust', '2',
                      out=tmp_path / 'b')
    assert sensing.population == 11 and sensing.cmaes is not None
    assert sensing.cmaes.budget == 40 * 20 and trials_per_run(sensing) == 2 * 40 * 20


def test_an_experiment_recorded_without_a_method_resumes_as_gp(tmp_path: Path) -> None:
    out = tmp_path / 'gp'
    args = ['--population', '6', '--generations', '2', '--trial-periods', '5']
    config = planned(*args, out=out)
    assert config.method == 'gp' and config.cmaes is None
    experiment = plan_experiment(out, experiment_options(build_parser().parse_args(
        [*args, '--out', str(out)])), resume=False)
    record = experiment.record()
    for name in ('method', 'family', 'sigma0', 'budget'):
        del record['options'][name]
    del record['config']['method'], record['config']['cmaes']
    out.mkdir()
    (out / 'experiment.json').write_text(json.dumps(record))
    with ProcessExecutor(1) as executor:
        run_evolution(config, 0, out / 'run_00', executor, stop_after=1)
    resumed = plan_experiment(out, {}, resume=True)
    assert resumed.options['method'] == 'gp' and resumed.config == config


def test_every_committed_best_is_rebuilt_exactly_by_its_family() -> None:
    bests = sorted(BASELINES.glob('*/seed_*/best.json'))
    assert len(bests) >= 30
    for best in bests:
        genome = load_genome(best)
        provenance = genome.provenance or {}
        family = gait_family(family_of(provenance) or '')
        rebuilt = family.genome(provenance['unit_box'],
                                max_rate_deg_s=genome.max_rate_deg_s or 0.0,
                                fitness=genome.fitness, provenance=provenance)
        assert rebuilt.to_dict() == json.loads(best.read_text()), best
        assert family.physical(provenance['unit_box']) == provenance['parameters'], best


def _readme_commands() -> dict[str, list[str]]:
    """The ``evolver --method cmaes`` command of each folder in results/baselines/README.md."""
    text = (BASELINES / 'README.md').read_text(encoding='utf-8').replace('\\\n', ' ')
    commands = {}
    for line in text.splitlines():
        if line.startswith('evolver --method cmaes'):
            words = shlex.split(line.split('#')[0])[1:]
            out = words[words.index('--out') + 1]
            commands[out.removeprefix('results/baselines/')] = words
    return commands


def _without(words: list[str], flag: str) -> list[str]:
    """``words`` without ``flag`` and its value."""
    if flag not in words:
        return list(words)
    at = words.index(flag)
    return words[:at] + words[at + 2:]


def _start_in_repo(words: list[str]) -> list[str]:
    """``words`` with a ``--resume-from`` path of the repository made absolute; without the
    option when its file is kept in git history only (the README says how to get it)."""
    if '--resume-from' not in words:
        return list(words)
    at = words.index('--resume-from') + 1
    if not (REPO / words[at]).exists():
        return _without(words, '--resume-from')
    return [*words[:at], str(REPO / words[at]), *words[at + 1:]]


def test_the_readme_names_the_command_that_reproduces_each_baseline(tmp_path: Path) -> None:
    commands = _readme_commands()
    folders = {path.parent.name for path in BASELINES.glob('*/baseline.json')}
    assert folders and set(commands) == folders
    for name, words in sorted(commands.items()):
        words = _start_in_repo(_without(words, '--out'))
        config = planned(*words, out=tmp_path / name)
        legacy = legacy_config(json.loads((BASELINES / name / 'baseline.json').read_text()))
        assert config.cmaes is not None and legacy.cmaes is not None
        if '--resume-from' not in words:  # its start point is the recorded one, or none
            config = dataclasses.replace(config, cmaes=dataclasses.replace(
                config.cmaes, x0=legacy.cmaes.x0))
        assert dataclasses.replace(config, start_from='') == legacy, name


@pytest.mark.parametrize(('folder', 'seed', 'budget'), [
    ('open_300', 0, 10),
    ('corridor_from_corridor_engine_min_300', 1, 2),
])
def test_the_method_repeats_a_committed_baseline_candidate_for_candidate(
        tmp_path: Path, folder: str, seed: int, budget: int) -> None:
    # The folder's README command, with a smaller budget (a run with budget N is the first N
    # candidates of any larger one) and one of its seeds.
    words = _readme_commands()[folder]
    for flag in ('--out', '--runs', '--budget', '--seed'):
        words = _without(words, flag)
    words = _start_in_repo(words)
    out = tmp_path / folder
    config = planned(*words, '--seed', str(seed), '--budget', str(budget), out=out)
    with ProcessExecutor(2) as executor:
        state = continue_run(config, 0, out / 'run_00', executor)
    ours = rows(out / 'run_00' / 'trials.csv')
    theirs = rows(BASELINES / folder / f'seed_{seed}' / 'trials.csv.gz')[:budget]
    for mine, recorded in zip(ours, theirs, strict=True):
        assert mine['fitness'] == recorded['fitness']
        assert {k: float(v) for k, v in mine.items()} == {k: float(v) for k, v in
                                                         recorded.items()}
    assert isinstance(state, cmaes.CmaesState) and state.trials == budget


def test_start_points_begin_the_search_at_another_run_s_best(tiny: Path,
                                                              tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    best = tiny / 'run_00' / 'best.json'
    point = (load_genome(best).provenance or {})['unit_box']
    out = tmp_path / 'refined'
    args = ['--method', 'cmaes', '--scene', 'open', '--seed', '5', '--population', '4',
            '--budget', '4', '--trial-periods', '5', '--workers', '2', '--sigma0', '0.05']
    assert evolver(*args, '--resume-from', str(tiny / 'run_00'), '--out', str(out)) == 0
    record = json.loads((out / 'experiment.json').read_text())
    assert record['config']['cmaes']['x0'] == point
    candidates = np.array(json.loads((out / 'run_00' / 'checkpoint.json').read_text())[
        'generations'][0]['x'])
    # CMA's first candidates lie around the given point, and not around the random start a
    # run without one has.
    assert np.abs(candidates - np.array(point)).max() < 0.25
    plain = planned(*args, out=tmp_path / 'plain')
    assert np.abs(np.array(cmaes.new_strategy(plain, 5, 0).mean) - point).max() > 0.25
    # The start is part of the experiment: resuming from another one is refused.
    capsys.readouterr()
    other = BASELINES / 'corridor_1000' / 'seed_0' / 'best.json'
    assert evolver('--resume', '--resume-from', str(other), '--out', str(out)) == 2
    assert '--resume-from' in capsys.readouterr().err


def test_a_start_point_is_checked_against_its_family_and_rate_limit(tmp_path: Path) -> None:
    def config(family: str = 'open', rate: float = 0.0) -> EvolutionConfig:
        return planned('--method', 'cmaes', '--family', family, '--max-rate', str(rate),
                       out=tmp_path / 'none')

    # Genomes of the earlier script name their family in their origin only.
    early = BASELINES / 'corridor_1000' / 'seed_0' / 'best.json'
    point = (load_genome(early).provenance or {})['unit_box']
    assert 'family' not in (load_genome(early).provenance or {})
    assert cmaes.start_point(early, config()) == tuple(point)
    # An open-loop point starts a family that extends it at a gain of 0.
    assert cmaes.start_point(early, config('sensing_amp')) == (*point, 0.5, 0.5, 0.5)
    sensing = BASELINES / 'sensing_corridor_1000' / 'seed_0' / 'best.json'
    with pytest.raises(ConfigError, match='a point of the sensing family'):
        cmaes.start_point(sensing, config())
    # Families with the same numbers but another law are other gaits.
    sensing_on = BASELINES / 'sensing_on_corridor_1000' / 'seed_0' / 'best.json'
    with pytest.raises(ConfigError, match='a point of the sensing_on family'):
        cmaes.start_point(sensing_on, config('sensing_amp'))
    limited = BASELINES / 'open_rate60_300' / 'seed_0' / 'best.json'
    with pytest.raises(ConfigError, match='rate-limited to 60 deg/s.*--max-rate 60'):
        cmaes.start_point(limited, config())
    assert cmaes.start_point(limited, config(rate=60.0)) == \
        tuple((load_genome(limited).provenance or {})['unit_box'])
    # A file whose trees are not its family's at its point is refused.
    data = json.loads(early.read_text())
    data['horizontal'] = '(* 0.5 time)'
    (tmp_path / 'edited.json').write_text(json.dumps(data))
    with pytest.raises(ConfigError, match='not the open family at its unit_box'):
        cmaes.start_point(tmp_path / 'edited.json', config())


def test_the_sensing_family_steers_by_the_lrf_it_searches(tmp_path: Path) -> None:
    out = tmp_path / 'sensing'
    assert evolver(*TINY, '--family', 'sensing', '--out', str(out)) == 0
    genome = load_genome(out / 'run_00' / 'best.json')
    assert uses(genome.vertical, 'lrf') and not uses(genome.horizontal, 'lrf')
    params = (genome.provenance or {})['parameters']
    assert len(params) == gait_family('sensing').dimension == 13
    assert genome.lrf.range_cm == params['lrf_range_cm']
    assert genome.lrf.orientation_deg == params['lrf_orientation_deg']
    assert genome.lrf.threshold_deg == params['lrf_threshold_deg']
    assert -1.0 <= params['lrf_gain'] <= 1.0 and params['lrf_gain'] != 0.0
    assert run_trial(genome, trial(), full_trace=False).fitness == genome.fitness


def test_the_family_bounds_come_from_the_robot() -> None:
    from snakebot_ros.config import RobotConfig
    longer = RobotConfig(n_segments=21)
    family = gait_family('sensing', longer)
    ranges = {p.name: (p.low, p.high) for p in family.parameters}
    assert ranges['lrf_range_cm'] == (5.0, pytest.approx(longer.length_m * 100.0))
    assert gait_family('sensing').parameters[-2].high == 69.0  # the paper's L
    # The amplitudes are graded from the head joint to the last joint of this body.
    x = [0.5] * family.dimension
    x[family.names.index('amp_v_tail')] = 1.0
    coefficients = family.coefficients(family.physical(x))
    tail = coefficients['a_v0'] + coefficients['a_v1'] * longer.n_joints
    assert tail == pytest.approx(0.96, abs=1e-8)
    arc = gait_family('sensing_arc', longer).genome(x[:12])
    assert f'(- segment_id {(1 + longer.n_joints) / 2!r})' in to_sexpr(arc.vertical)


def test_sensing_on_fires_every_sensor_at_the_lifting_wave_s_centre() -> None:
    family = gait_family('sensing_on')
    assert family.dimension == 12
    x = [0.5] * family.dimension
    x[family.names.index('offset_h')] = 0.75  # c_h = 0.2 rad
    genome = family.genome(x)
    assert genome.lrf.threshold_deg == round(math.degrees(0.2), 6)
    result = run_trial(genome, trial(periods=100))
    assert result.trace is not None and (result.trace.fired.sum(axis=0) >= 2).all()
    blind = run_trial(dataclasses.replace(genome, lrf=dataclasses.replace(
        genome.lrf, threshold_deg=54.0)), trial(periods=100)).trace
    assert blind is not None and not blind.fired.any()  # outside the swing: never fires


def test_an_open_loop_point_starts_a_sensing_family_as_the_same_gait() -> None:
    best = BASELINES / 'corridor_1000' / 'seed_0' / 'best.json'
    family = gait_family('sensing_amp')
    start = [*(load_genome(best).provenance or {})['unit_box'], 0.5, 0.5, 0.5]
    assert family.physical(start)['lrf_gain'] == 0.0
    steered = family.genome(start)
    assert uses(steered.vertical, 'lrf')
    long_trial = trial(periods=150)
    # A gain of 0 is the open-loop gait itself.
    assert run_trial(steered, long_trial, full_trace=False).fitness == \
        run_trial(load_genome(best), long_trial, full_trace=False).fitness
    # With a gain, what the sensors hold changes the bending amplitude, and so the motion.
    x = list(start)
    x[family.names.index('lrf_gain')] = 1.0
    x[family.names.index('lrf_range_cm')] = 1.0
    sensing = run_trial(family.genome(x), long_trial)
    assert sensing.trace is not None and (sensing.trace.held_lrf > 0).any()
    blind = family.genome(x)
    blind = dataclasses.replace(blind, lrf=dataclasses.replace(blind.lrf, range_cm=0.5))
    assert run_trial(blind, long_trial, full_trace=False).fitness != sensing.fitness


def test_sensing_arc_bends_the_head_and_the_tail_opposite_ways() -> None:
    from snakebot_ros.gp.evaluate import evaluate_tree
    family = gait_family('sensing_arc')
    x = [0.5] * family.dimension
    x[family.names.index('lrf_gain')] = 1.0  # g = +1 rad at the ends
    genome = family.genome(x)
    joints = np.arange(1, 15, dtype=float)
    seen = evaluate_tree(genome.vertical, time_s=0.3, segment_id=joints, lrf=np.ones(14))
    unseen = evaluate_tree(genome.vertical, time_s=0.3, segment_id=joints, lrf=np.zeros(14))
    assert seen - unseen == pytest.approx((joints - 7.5) / 6.5)
    # No gain: the open-loop gait of the same numbers, trial for trial.
    x[family.names.index('lrf_gain')] = 0.5
    open_loop = gait_family('open').genome(x[:9])
    assert run_trial(family.genome(x), trial(periods=100)).fitness == \
        run_trial(open_loop, trial(periods=100)).fitness


def test_the_wave_seeds_of_a_gp_population_are_the_wave_family() -> None:
    from snakebot_ros.evolution.operators import random_lrf, wave_genome
    family = gait_family('wave')
    for seed in range(20):
        rng = np.random.default_rng(seed)
        genome = wave_genome(rng, 69.0)
        params = dict(zip(family.names, (genome.horizontal[1], genome.vertical[1],
                                         genome.horizontal[5], genome.horizontal[8]),
                          strict=True))
        assert 0.1 <= abs(params['amp_h']) <= 0.9 and 1.0 <= params['omega'] <= 6.0
        assert family.genome_of(params, lrf=genome.lrf) == genome
        # The same draws as a hand-written wave: amplitudes, frequency, phase step, then LRF.
        again = np.random.default_rng(seed)
        a = float(again.uniform(0.1, 0.9)) * (1.0 if again.random() < 0.5 else -1.0)
        b, w, k = (float(again.uniform(lo, hi)) for lo, hi in ((0.1, 0.9), (1.0, 6.0),
                                                               (0.2, 1.2)))
        wave = ('+', '*', w, 'time', '*', k, 'segment_id')
        assert genome.horizontal == ('*', a, 'cos', *wave)
        assert genome.vertical == ('*', b, 'sin', *wave)
        assert genome.lrf == random_lrf(again, 69.0)
    assert set(FAMILY_NAMES) == {'open', 'sensing', 'sensing_on', 'sensing_amp',
                                 'sensing_arc', 'wave', 'steered'}


def test_analyze_reads_a_cmaes_experiment_like_a_gp_one(tiny: Path, tmp_path: Path) -> None:
    import shutil

    from snakebot_ros.analysis.runs import load_experiment, replay_as_scored
    from snakebot_ros.cli.analyze import main as analyze
    experiment = load_experiment(tiny)
    assert [run.name for run in experiment.runs] == ['run_00'] and experiment.runs[0].finished
    run = experiment.runs[0]
    genome = load_genome(tiny / 'run_00' / 'best.json')
    generation = (genome.provenance or {})['generation']
    assert replay_as_scored(run, genome, generation) == genome.fitness
    assert re.search(r'within 2 generations', experiment.summary['success_rule'])
    copy = tmp_path / 'copy'
    shutil.copytree(tiny, copy)
    assert analyze([str(copy), '--out', str(tmp_path / 'analysis'), '--no-render',
                    '--no-ablation']) == 0
    summary = json.loads((tmp_path / 'analysis' / 'summary.json').read_text())
    assert summary['per_run'][0]['replayed_fitness'] == genome.fitness
    # Its small budget is in candidates: no advice on the GP's population and generations.
    assert summary['next_steps'] and not any('generations' in step
                                             for step in summary['next_steps'])
    assert analyze(['--table', str(copy)]) == 0
    table = (copy / 'table.md').read_text()
    assert '| 00 | 3 | 2 (budget) |' in table and f'{genome.fitness:.2f}' in table
