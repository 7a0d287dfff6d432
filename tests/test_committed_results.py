"""Every committed best genome gives its recorded fitness.

Each evolver run's ``best.json`` under ``results/`` is scored again as its run scored it: one
trial in the run's nominal world, or, for a run in robust mode, the perturbed worlds of the
generation that found it, summed up by the run's robust statistic. The same for each CMA-ES
baseline run's ``best.json``, scored as ``evolver --method cmaes`` scores its candidates.
Trials are deterministic, so any difference means the physics, the genome's reading or the
world drawing changed since the result was made: the result would then belong to older code,
and its README would have to say so.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from snakebot_ros.analysis.runs import load_run, replay_as_scored
from snakebot_ros.genome import load_genome
from snakebot_ros.sim.controllers import read_controller
from tests.cmaes_support import replay_baseline_best
from tests.conftest import REPO

RESULTS = REPO / 'results'


def _committed(pattern: str) -> list[Path]:
    """The folders of the committed files that match ``pattern`` (under ``results/``): what a
    clean clone holds, not the experiments a working tree may be writing."""
    try:
        listed = subprocess.run(['git', 'ls-files', '-z', '--', 'results'], cwd=REPO,
                                capture_output=True, check=True).stdout.decode().split('\0')
        files = {REPO / name for name in listed if name}
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: all of it
        files = set(RESULTS.rglob('*'))
    return sorted(path.parent for path in RESULTS.glob(pattern) if path in files)


EVOLVED = [d for d in _committed('**/run_*/best.json') if (d / 'config.json').is_file()]
BASELINES = _committed('baselines/*/seed_*/best.json')
EXPERIMENTS = sorted({*_committed('**/experiment.json'), *_committed('**/baseline.json')})


def _name(directory: Path) -> str:
    return str(directory.relative_to(RESULTS))


def test_the_committed_results_are_found() -> None:
    # The globs must find the experiments the README cites, or the tests below check nothing.
    names = {_name(d) for d in EVOLVED}
    assert {'evolution/paper/run_00', 'evolution/paper/run_19',
            'evolution/improved/run_00'} <= names
    assert 'baselines/corridor_1000/seed_1' in {_name(d) for d in BASELINES}


@pytest.mark.parametrize('folder', EXPERIMENTS, ids=_name)
def test_every_committed_experiment_has_its_readme(folder: Path) -> None:
    # Its own README.md, or its group's that names it: where its command, commit and wall time
    # are written down.
    own, group = folder / 'README.md', folder.parent / 'README.md'
    assert own.is_file() or (group.is_file() and f'`{folder.name}' in group.read_text(
        encoding='utf-8')), f'{_name(folder)}: no README.md says how it was made'


@pytest.mark.parametrize('run_dir', EVOLVED, ids=_name)
def test_an_evolved_best_replays_to_its_recorded_fitness(run_dir: Path) -> None:
    # A GP genome, or a steered gait of a --family steered run.
    genome = read_controller(run_dir / 'best.json')
    generation = (genome.provenance or {}).get('generation')
    assert genome.fitness is not None and isinstance(generation, int)
    again = replay_as_scored(load_run(run_dir), genome, generation)
    assert again == pytest.approx(genome.fitness, abs=1e-6)


@pytest.mark.parametrize('seed_dir', BASELINES, ids=_name)
def test_a_baseline_best_replays_to_its_recorded_fitness(seed_dir: Path) -> None:
    # Scored as evolver --method cmaes scores a candidate of the best's generation.
    genome = load_genome(seed_dir / 'best.json')
    assert genome.fitness is not None
    assert replay_baseline_best(seed_dir / 'best.json') == pytest.approx(genome.fitness,
                                                                         abs=1e-6)


def test_evaluate_reproduces_a_robust_mode_best_as_the_readme_says() -> None:
    # A robust-mode run scored generation g's genomes in the worlds (seed * 1000 + g) * 1000 + i,
    # which are `evaluate --perturb K --seed (seed * 1000 + g)`'s worlds; the mean is the record.
    best = RESULTS / 'evolution' / 'improved' / 'run_04' / 'best.json'
    genome = load_genome(best)
    assert genome.provenance is not None
    seed = 1000 * genome.provenance['seed'] + genome.provenance['generation']
    result = subprocess.run(
        [sys.executable, '-m', 'snakebot_ros.cli.evaluate', '--genome', str(best), '--engine',
         'mujoco', '--perturb', '2', '--perturb-set', 'model', '--seed', str(seed), '--json',
         '--workers', '1'], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)['mean'] == pytest.approx(genome.fitness, abs=1e-6)


DOCUMENTS = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
"""The files whose `evolver ...` commands are checked: the README and the studies in docs/."""


def _readme_evolver_commands() -> list[tuple[str, list[str]]]:
    """The `evolver ...` commands of the README and docs/ that write a committed experiment
    (``--out results/...`` with an ``experiment.json``), each as (folder, arguments); ``{a,b}``
    in the folder and an optional ``[--flag]`` expand to one command per folder, the flag given
    for the second."""
    commands = []
    for path in DOCUMENTS:
        for command in re.findall(r'`evolver ([^`]+)`', path.read_text(encoding='utf-8')):
            found = re.search(r'--out (results/\S+)', command)
            if found is None:
                continue
            out = found.group(1)
            braces = re.fullmatch(r'(.*)\{(\w+),(\w+)\}', out)
            folders = ([braces.group(1) + braces.group(2), braces.group(1) + braces.group(3)]
                       if braces else [out])
            optional = re.search(r'\[(--[\w-]+)\]', command)
            for i, folder in enumerate(folders):
                words = re.sub(r'\[--[\w-]+\]', optional.group(1) if optional and i else '',
                               command).replace(out, folder).split()
                if (REPO / folder / 'experiment.json').is_file():
                    commands.append((folder, words))
    return commands


README_COMMANDS = _readme_evolver_commands()


def test_the_readme_commands_are_found() -> None:
    # The headline's commands are in the README, the other experiments' in docs/.
    folders = {folder for folder, _ in README_COMMANDS}
    assert {'results/evolution/paper', 'results/evolution/improved',
            'results/evolution/improved_small', 'results/robust_mode/open_fixed'} <= folders
    assert REPO / 'docs' / 'evolution-and-presets.md' in DOCUMENTS


@pytest.mark.parametrize('folder,words', README_COMMANDS, ids=[f for f, _ in README_COMMANDS])
def test_a_readme_command_remakes_its_experiment(folder: str, words: list[str],
                                                 tmp_path: Path) -> None:
    # With today's presets, the README's command for a committed experiment must give the
    # configuration that experiment recorded: otherwise it makes another experiment.
    from snakebot_ros.cli.evolver import build_parser, experiment_options
    from snakebot_ros.evolution.run import _as_json, _recorded_in, plan_experiment
    args = build_parser().parse_args(words)
    experiment = plan_experiment(tmp_path / 'new', experiment_options(args), resume=False)
    recorded = json.loads((REPO / folder / 'experiment.json').read_text())
    assert _recorded_in(recorded['config'], _as_json(experiment.config.to_dict())), folder
