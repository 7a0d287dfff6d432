"""snakebot_ros.files: the helpers every evidence script writes its result with."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from snakebot_ros.files import script_command, write_report


def test_a_report_is_its_table_and_its_data(tmp_path: Path) -> None:
    write_report(tmp_path, 'table.md', ['| a |', '| 1 |'], 'data.json', {'command': 'x', 'n': 1})
    assert (tmp_path / 'table.md').read_text() == '| a |\n| 1 |\n'
    assert json.loads((tmp_path / 'data.json').read_text()) == {'command': 'x', 'n': 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ['data.json', 'table.md']


def test_the_command_names_the_script_and_its_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    assert script_command('long_runs', ['sync']) == 'scripts/long_runs.py sync'
    monkeypatch.setattr(sys, 'argv', ['whatever.py', '--seed', '3'])
    assert script_command('readme_tables', None) == 'scripts/readme_tables.py --seed 3'
    assert script_command('readme_tables', []) == 'scripts/readme_tables.py'
