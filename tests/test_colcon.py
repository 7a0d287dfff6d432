"""``colcon build`` installs the package the way ``ros2 run snakebot_ros sim_node`` needs it.

The executables land in ``install/snakebot_ros/lib/snakebot_ros/`` and run with the Python that
ran colcon; the ament index knows the package; the message definitions are installed in
``share/snakebot_ros/msg_defs`` and found there by the installed package.
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.skipif(importlib.util.find_spec('colcon_core') is None,
                                reason='colcon is not installed')
EXECUTABLES = ('sim_node', 'controller', 'evolver', 'evaluate', 'analyze')


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp('colcon')
    command = [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
               'sys.exit(main())',
               '--log-base', str(work / 'log'), 'build', '--paths', str(REPO),
               '--build-base', str(work / 'build'), '--install-base', str(work / 'install')]
    done = subprocess.run(command, cwd=work, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return work / 'install'


def _sourced(install: Path, script: str) -> subprocess.CompletedProcess[str]:
    """Run ``script`` in bash after sourcing the install's setup.bash, as a user would."""
    env = {key: value for key, value in os.environ.items()
           if key not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    return subprocess.run(['bash', '-c', f'source "{install}/setup.bash" && {script}'],
                          cwd=install.parent, env=env, capture_output=True, text=True,
                          timeout=120)


def test_the_executables_are_installed_for_ros2_run(install: Path) -> None:
    lib = install / 'snakebot_ros' / 'lib' / 'snakebot_ros'
    for name in EXECUTABLES:
        path = lib / name
        assert path.is_file() and os.access(path, os.X_OK), name
        # The same Python as the one that built them.
        shebang = path.read_text().splitlines()[0]
        assert Path(shebang[2:].strip()).resolve() == Path(sys.executable).resolve(), shebang
    index = install / 'snakebot_ros' / 'share' / 'ament_index' / 'resource_index'
    assert (index / 'packages' / 'snakebot_ros').is_file()
    # The launch file and the parameter file, where `ros2 launch` and users look for them.
    share = install / 'snakebot_ros' / 'share' / 'snakebot_ros'
    assert (share / 'launch' / 'snakebot.launch.py').is_file()
    assert (share / 'config' / 'snakebot.yaml').is_file()


def test_installed_sim_node_help_runs(install: Path) -> None:
    done = _sourced(install, 'install/snakebot_ros/lib/snakebot_ros/sim_node --help')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('usage: sim_node') and '--mode' in done.stdout


def test_the_installed_package_finds_its_message_definitions(install: Path) -> None:
    script = ('python3 -c "import snakebot_ros, snakebot_ros.bags as b; '
              'print(snakebot_ros.__file__); print(b.msg_defs_dir()); b.typestore()"')
    done = _sourced(install, script.replace('python3', sys.executable))
    assert done.returncode == 0, done.stderr
    module, msg_defs = done.stdout.split()
    assert Path(module).is_relative_to(install)  # the installed copy, not the checkout
    assert Path(msg_defs) == install / 'snakebot_ros' / 'share' / 'snakebot_ros' / 'msg_defs'
