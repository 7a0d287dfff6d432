"""Lint and type checks run as tests, so `make test` keeps the code to the project's style."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    found = Path(sys.executable).with_name(name)
    return str(found) if found.exists() else (shutil.which(name) or name)


def test_ruff() -> None:
    done = subprocess.run([_tool('ruff'), 'check', 'snakebot_ros', 'tests', 'scripts',
                           'benchmarks', 'studies'], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy() -> None:
    done = subprocess.run([sys.executable, '-m', 'mypy', 'snakebot_ros'], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
