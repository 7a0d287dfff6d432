"""Running ``analyze`` in the test's process, as a user would from the command line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from snakebot_ros.cli.analyze import main

REPO = Path(__file__).resolve().parents[1]


def analyze(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``analyze ARGV``: its exit status, what it printed and what it said on stderr."""
    try:
        code = main(argv)
    except SystemExit as stop:
        code = int(stop.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def refused(argv: list[str], capsys: pytest.CaptureFixture[str], *words: str) -> str:
    """``analyze ARGV`` ends with status 2 and one error line holding every one of ``words``;
    returns that line."""
    code, _, err = analyze(argv, capsys)
    lines = [line for line in err.splitlines() if line.startswith('analyze: error:')]
    assert code == 2, err
    assert len(lines) == 1, err
    for word in words:
        assert word in lines[0], err
    return lines[0]


def evolve_tiny(out: Path) -> Path:
    """Two finished runs of a tiny evolution (population 8, 3 generations, 30-period trials)
    in ``out``, as the evolver writes them (a few seconds)."""
    done = subprocess.run([sys.executable, '-m', 'snakebot_ros.cli.evolver', '--population', '8',
                           '--generations', '3', '--runs', '2', '--trial-periods', '30',
                           '--workers', '2', '--out', str(out)],
                          capture_output=True, text=True, cwd=REPO, timeout=600)
    assert done.returncode == 0, done.stderr
    return out
