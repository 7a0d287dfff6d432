"""The folder ``analyze`` writes into: new, empty, or one that ``analyze`` wrote before.

An analysis overwrites its own files, so it must never write into a folder holding anything
else (a run, a bag, a user's notes). ``analyze`` marks every folder it writes with
:data:`MARKER_FILE` before its first figure, and may write again into a folder so marked, or
into one holding the ``summary.json``, ``transfer.json`` or ``sensor_firing.json`` of an
analysis made before the marker existed.

A folder belongs to one analysis: the marker lists every file the analysis wrote there (its
manifest, ``files``), and the next analysis into the folder first removes those files, and only
those, so that nothing of an earlier genome's analysis (its snapshots, its GIF) is left beside
the new one's.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path, PurePosixPath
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


_TRIAL_OUTPUTS = ('trajectory.png', 'lrf.png', 'angles.png', 'snapshots.png', 'trial.gif',
                  'summary.json', 'report.md')
EARLIER_OUTPUTS = (*_TRIAL_OUTPUTS, *(f'best/{name}' for name in _TRIAL_OUTPUTS),
                   'convergence.png', 'strategies.csv', 'transfer.json', 'transfer.md',
                   'transfer.png', 'sensor_firing.md', 'sensor_firing.json', 'diagnostics.json',
                   'diagnostics.png', 'comparison.md', 'comparison.json', 'comparison.png')
"""What an analysis made before the marker listed its files could have written: the files it
leaves in a folder that :func:`written_by_analyze` knows for its own are replaced as these."""


def _listed(out: Path) -> list[Path]:
    """The files the marker of ``out`` lists as written by the analysis before, each a plain
    relative path inside ``out`` (anything else in the list is ignored, never touched); for an
    analysis made before markers listed files, the names it could have written."""
    marker = _json_object(out / MARKER_FILE)
    names = marker.get('files') if marker is not None else None
    if not isinstance(names, list):
        names = list(EARLIER_OUTPUTS) if written_by_analyze(out) else []
    found = []
    for name in names:
        if not isinstance(name, str) or not name:
            continue
        relative = PurePosixPath(name)
        if relative.is_absolute() or '..' in relative.parts or name == MARKER_FILE:
            continue
        found.append(out.joinpath(*relative.parts))
    return found


def _files(out: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``out`` (relative POSIX path -> modification time and size)."""
    found = {}
    for folder, _, names in os.walk(out):
        for name in names:
            path = Path(folder, name)
            if path.is_symlink() or not path.is_file():
                continue
            stat = path.stat()
            found[path.relative_to(out).as_posix()] = (stat.st_mtime_ns, stat.st_size)
    found.pop(MARKER_FILE, None)
    return found


def _remove_earlier(out: Path) -> None:
    """Remove the files the earlier analysis of ``out`` listed, then the folders that this
    leaves empty (never ``out`` itself, never a file the list does not name)."""
    for path in _listed(out):
        if path.is_file() and not path.is_symlink():
            path.unlink()
            parent = path.parent
            while parent != out and parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
                parent = parent.parent


def _mark(out: Path, kind: str, source: str, files: list[str]) -> None:
    write_json(out / MARKER_FILE, {'format': MARKER_FORMAT, 'kind': kind, 'source': source,
                                   'files': files})


@contextmanager
def claimed_output(out: Path, *, kind: str, source: str) -> Iterator[Path]:
    """Create ``out`` if needed, remove what an earlier analysis wrote there (the files its
    marker lists), and mark it as an analysis of ``source`` (a ``kind``: trial, run,
    experiment, transfer, ...); on leaving, even by an error, the marker lists every file the
    analysis wrote (new or rewritten), so that the next one replaces them all."""
    out.mkdir(parents=True, exist_ok=True)
    _remove_earlier(out)
    before = _files(out)
    _mark(out, kind, source, [])
    try:
        yield out
    finally:
        written = sorted(name for name, seen in _files(out).items()
                         if before.get(name) != seen)
        _mark(out, kind, source, written)

