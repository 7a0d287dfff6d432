"""The evolution engine passes the project's linters: ruff (PEP 8 at 99 columns, single quotes)
and mypy."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PATHS = ['snakebot_ros/evolution', 'snakebot_ros/cli/evolver.py',
         'benchmarks/evolution_throughput.py', *sorted(
             str(path.relative_to(REPO)) for path in (REPO / 'tests').glob('test_evolution_*.py'))]


@pytest.mark.parametrize('tool', [['ruff', 'check'], ['mypy']])
def test_evolution_code_passes(tool: list[str]) -> None:
    pytest.importorskip(tool[0])
    result = subprocess.run([sys.executable, '-m', *tool, *PATHS], cwd=REPO, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
