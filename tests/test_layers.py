"""Only the node layer needs ROS: everything else imports with rclpy absent, and without it;
and one module outside the engines steps physics."""
from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import snakebot_ros

NODE_LAYER = 'snakebot_ros.ros'


def test_core_imports_without_rclpy() -> None:
    modules = [m.name for m in pkgutil.walk_packages(snakebot_ros.__path__, 'snakebot_ros.')
               if not m.name.startswith(NODE_LAYER)]
    for name in ('snakebot_ros.sim.trial', 'snakebot_ros.gp.evaluate', 'snakebot_ros.topics',
                 'snakebot_ros.bags', 'snakebot_ros.analysis.inputs'):
        assert name in modules, name
    script = (
        'import importlib, sys\n'
        "sys.modules['rclpy'] = None  # any 'import rclpy' now raises ImportError\n"
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        "loaded = [m for m in sys.modules if sys.modules[m] is not None]\n"
        "assert 'rclpy' not in loaded\n"
        # No module of the node layer is loaded by the rest.
        f"assert not [m for m in loaded if m.split('.')[:2] == {NODE_LAYER.split('.')!r}]\n"
        "print('ok', len(sys.argv))\n")
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('ok')


def test_one_module_outside_physics_steps_an_engine() -> None:
    # The period loop has one home: the world's half, which the offline trial and the ROS
    # simulation node both drive. Anything else that steps physics is a second loop.
    package = snakebot_ros.__path__[0]
    stepping = sorted(str(path.relative_to(package)) for path in Path(package).rglob('*.py')
                      if 'step_period(' in path.read_text(encoding='utf-8')
                      and path.parent.name != 'physics')
    assert stepping == ['sim/world.py']


def _imported(path: Path) -> set[str]:
    """The modules ``path`` imports, at its top or inside a function."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
    return found


def test_evolution_imports_neither_the_analysis_nor_the_command_line() -> None:
    # The evolver writes run folders and the analysis reads them: analysis may import
    # evolution (the run-folder format's home, evolution.stats), never the reverse.
    package = Path(snakebot_ros.__path__[0])
    upward = {str(path.relative_to(package)): sorted(
        name for name in _imported(path)
        if name.split('.')[:2] in (['snakebot_ros', 'analysis'], ['snakebot_ros', 'cli'],
                                   NODE_LAYER.split('.')))
        for path in sorted((package / 'evolution').glob('*.py'))}
    assert {name: found for name, found in upward.items() if found} == {}


RUN_FOLDER_READERS_AND_WRITERS = ('evolution/run.py', 'evolution/cmaes.py', 'evolution/plot.py',
                                  'evolution/holdout.py', 'analysis/runs.py',
                                  'analysis/ablation.py', 'analysis/experiment_table.py',
                                  'analysis/diagnostics.py', 'analysis/screen.py',
                                  'analysis/transfer_table.py')
BASELINE_SUMMARY = ('analysis/experiment_table.py', 'summary.json')
"""A CMA-ES baseline folder's summary.json: not the evolver's, a file of another format."""


def test_the_run_folder_format_has_one_home() -> None:
    # Every file name of a run folder is a name of evolution.stats; the modules that write and
    # read run folders use those names, and none spells one out (a second home of the format).
    from snakebot_ros.evolution import stats
    names = {value for key, value in vars(stats).items()
             if key.endswith('_FILE') and isinstance(value, str)}
    assert {'generations.csv', 'best.json', 'config.json', 'experiment.json', 'run.json',
            'checkpoint.json', 'summary.json', 'summary.csv', 'other_engine.json',
            'robust.json', 'trials.csv', 'holdout.json', 'selected.json'} <= names
    package = Path(snakebot_ros.__path__[0])
    spelled = []
    for module in RUN_FOLDER_READERS_AND_WRITERS:
        tree = ast.parse((package / module).read_text(encoding='utf-8'))
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and (
                    node.value in names or node.value.rsplit('/', 1)[-1] in names) and (
                    (module, node.value) != BASELINE_SUMMARY):
                spelled.append(f'{module}:{node.lineno}: {node.value!r}')
    assert spelled == []
