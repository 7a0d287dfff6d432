"""A machine without PyBullet (ROS 2 Jazzy's Python 3.12, for which PyBullet 3.2.7 has no
wheel): every command that would need it says so in one line, exit 2, and MuJoCo and ODE run.
Each check runs in a process of its own with ``import pybullet`` blocked."""
from __future__ import annotations

import json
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
