"""A machine without PyBullet (ROS 2 Jazzy's Python 3.12, for which PyBullet 3.2.7 has no
wheel): every command that would need it says so in one line, exit 2, and MuJoCo and ODE run.
Each check runs in a process of its own with ``import pybullet`` blocked."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import GENOMES, REPO

SIDEWINDER = str(GENOMES / 'sidewinder.json')
BLOCK = ("import sys\n"
         "sys.modules['pybullet'] = None  # 'import pybullet' raises, find_spec finds nothing\n")


def _without_pybullet(code: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-c', BLOCK + code], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def _main(module: str, *argv: str) -> str:
    return f'from {module} import main\nsys.exit(main({list(argv)!r}))\n'


def test_evaluate_names_the_missing_engine_and_runs_on_mujoco() -> None:
    refused = _without_pybullet(_main('snakebot_ros.cli.evaluate', '--genome', SIDEWINDER,
                                      '--scene', 'open', '--duration', '0.2'))
    assert refused.returncode == 2, refused.stderr
    assert refused.stdout == '' and 'Traceback' not in refused.stderr
    assert len(refused.stderr.splitlines()) == 1, refused.stderr
    assert 'engine pybullet needs the Python package pybullet' in refused.stderr
    assert 'mujoco, ode' in refused.stderr
    done = _without_pybullet(_main('snakebot_ros.cli.evaluate', '--genome', SIDEWINDER,
                                   '--scene', 'open', '--duration', '0.2', '--engine',
                                   'mujoco', '--json'))
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['engine'] == 'mujoco'


def test_analyze_asks_for_no_render_and_analyses_without_it(tmp_path: Path) -> None:
    argv = ['--genome', SIDEWINDER, '--scene', 'open', '--duration', '0.2', '--engine',
            'mujoco', '--no-ablation', '--out', str(tmp_path / 'a')]
    refused = _without_pybullet(_main('snakebot_ros.cli.analyze', *argv))
    assert refused.returncode == 2 and 'Traceback' not in refused.stderr, refused.stderr
    assert len(refused.stderr.splitlines()) == 1 and '--no-render' in refused.stderr
    assert not (tmp_path / 'a').exists()
    done = _without_pybullet(_main('snakebot_ros.cli.analyze', *argv, '--no-render'))
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / 'a' / 'summary.json').read_text())['engine'] == 'mujoco'


def test_sim_node_refuses_the_missing_engine_in_one_line() -> None:
    # The node's settings, as a parameter file or its options give them (no ROS graph).
    code = ('from argparse import Namespace\n'
            'from snakebot_ros.ros import sim_node\n'
            'from snakebot_ros.cli.common import UsageError\n'
            'class Node:\n'
            '    def declare_parameter(self, name, default):\n'
            '        return Namespace(value=default)\n'
            'for argv in ([], ["--engine", "mujoco"]):\n'
            '    try:\n'
            '        settings = sim_node._settings(Node(), sim_node.build_parser().parse_args('
            'argv))\n'
            '        print("ok", settings.config.physics.engine)\n'
            '    except UsageError as error:\n'
            '        print("refused", error)\n')
    done = _without_pybullet(code)
    assert done.returncode == 0, done.stderr
    refused, mujoco = done.stdout.splitlines()
    assert refused.startswith('refused engine pybullet needs the Python package pybullet')
    assert mujoco == 'ok mujoco'


def test_the_launch_twin_needs_no_ros_launch() -> None:
    # With PyPI alone there is no ros2 command and no `launch` package: the twin stands in.
    code = ("sys.modules['launch'] = None\nsys.modules['launch_ros'] = None\n"
            + _main('snakebot_ros.ros.launching', '--help'))
    done = _without_pybullet(code)
    assert done.returncode == 0, done.stderr
    assert 'genome:=' in done.stdout and 'mode:=' in done.stdout


def _spawned_without_pybullet(tmp_path: Path, module: str,
                              *argv: str) -> subprocess.CompletedProcess[str]:
    """``python -m module argv`` with ``import pybullet`` blocked in it and in the worker
    processes it spawns (through a ``sitecustomize`` on their path)."""
    site = tmp_path / 'site'
    site.mkdir(exist_ok=True)
    (site / 'sitecustomize.py').write_text(BLOCK)
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(site), *filter(None, [os.environ.get('PYTHONPATH')])])}
    return subprocess.run([sys.executable, '-m', module, *argv], capture_output=True, text=True,
                          timeout=600, cwd=REPO, env=env)


def test_the_evolver_checks_its_best_on_the_engines_that_run_here(tmp_path: Path) -> None:
    # The end of a run scores the best on the other engines. Without PyBullet its trials
    # killed worker after worker ("worker died", each retried) and scored 0.
    out = tmp_path / 'run'
    done = _spawned_without_pybullet(
        tmp_path, 'snakebot_ros.cli.evolver', '--preset', 'quick', '--population', '6',
        '--generations', '1', '--trial-periods', '30', '--workers', '1', '--engine', 'mujoco',
        '--out', str(out))
    said = done.stdout + done.stderr
    assert done.returncode == 0, said
    assert 'died' not in said and 'failed' not in said, said
    assert ('evolver: run 00: the best is not scored on pybullet, which cannot run here '
            '(engine pybullet needs the Python package pybullet') in said
    other = json.loads((out / 'run_00' / 'other_engine.json').read_text())
    assert (set(other['engines']), other['engine'], set(other['not_run'])) == (
        {'ode'}, 'ode', {'pybullet'})
    robust = json.loads((out / 'run_00' / 'robust.json').read_text())
    assert set(robust['other_engines_perturbed']) == {'ode'}


def test_a_transfer_report_scores_the_engines_that_run_here(tmp_path: Path) -> None:
    genome = tmp_path / 'mujoco.json'
    data = json.loads((GENOMES / 'sidewinder.json').read_text())
    genome.write_text(json.dumps({**data, 'provenance': {'run': 0, 'engine': 'mujoco'}}))
    out = tmp_path / 'transfer'
    done = _spawned_without_pybullet(
        tmp_path, 'snakebot_ros.cli.analyze', '--transfer', str(genome), '--scene', 'open',
        '--duration', '0.4', '--worlds', '1', '--workers', '1', '--out', str(out))
    assert done.returncode == 0, done.stderr
    assert 'died' not in done.stderr and 'Traceback' not in done.stderr, done.stderr
    assert ('analyze: --transfer: not scored on pybullet, which cannot run here (engine '
            'pybullet needs the Python package pybullet') in done.stderr
    assert ('analyze: --transfer: 6 trials on mujoco, ode (nominal, 1 perturbed world, the '
            'lrf held at 0)') in done.stderr
    summary = json.loads((out / 'transfer.json').read_text())
    assert set(summary['engines']) == {'mujoco', 'ode'}
    assert summary['robust_success_rule'].endswith('>= 150 on ode')
