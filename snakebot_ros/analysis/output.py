"""The folder ``analyze`` writes into: new, empty, or one that ``analyze`` wrote before.

An analysis overwrites its own files, so it must never write into a folder holding anything
else (a run, a bag, a user's notes). ``analyze`` marks every folder it writes with
:data:`MARKER_FILE` before its first figure, and may write again into a folder so marked, or
into one holding the ``summary.json``, ``transfer.json`` or ``sensor_firing.json`` of an
analysis made before the marker existed.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from snakebot_ros.files import write_json

MARKER_FILE = 'analysis.json'
MARKER_FORMAT = 'snakebot-analysis/1'
EARLIER_RECORDS = {'summary.json': ('origin', 'figures'),
                   'transfer.json': ('rows', 'robust_success_rule'),
                   'sensor_firing.json': ('command', 'genomes')}
"""What an analysis wrote before it marked its folder: a file, and keys only its own version
of that file holds (an experiment folder's ``summary.json``, the evolver's, has neither)."""


def _json_object(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def written_by_analyze(out: Path) -> bool:
    """Whether the folder ``out`` holds an analysis ``analyze`` wrote (its marker, or the
    record of an earlier version's analysis)."""
    marker = _json_object(out / MARKER_FILE)
    if marker is not None and marker.get('format') == MARKER_FORMAT:
        return True
    for name, keys in EARLIER_RECORDS.items():
        record = _json_object(out / name)
        if record is not None and all(key in record for key in keys):
            return True
    return False


def output_problem(out: Path) -> str:
    """Why ``analyze`` must not write into ``out`` ('' when it may: ``out`` is new, empty, or
    an earlier analysis)."""
    if not out.exists() and not out.is_symlink():
        return ''
    if not out.is_dir():
        return f'--out {out} is ' + ('a file, not a directory' if out.is_file() else
                                     'not a directory')
    if not any(out.iterdir()) or written_by_analyze(out):
        return ''
    return (f'--out {out} already holds files that analyze did not write; choose an empty or '
            'new directory')


def claim_output(out: Path, *, kind: str, source: str) -> None:
    """Create ``out`` if needed and mark it as an analysis of ``source`` (a ``kind``: trial,
    run, experiment or transfer), so that a later analysis may write there again."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / MARKER_FILE, {'format': MARKER_FORMAT, 'kind': kind, 'source': source})
