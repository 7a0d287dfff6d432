"""Atomic file writes: a reader (or a run killed mid-write) sees the old file or the whole new one.

Checkpoints, statistics, genomes and reports are all written this way, so no half-written file
survives a kill. The text goes to a temporary file in the same directory (created with the
user's umask, like any other file), is flushed to disk, and then replaces the target.
"""
from __future__ import annotations

import json
import os
import sys
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Replace ``path`` by ``text`` atomically."""
    target = Path(path)
    temporary = target.with_name(f'.{target.name}.{uuid.uuid4().hex}.tmp')
    try:
        with open(temporary, 'x', encoding='utf-8', newline='') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write plain JSON atomically, indented, NaN refused."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + '\n')


def script_command(script: str, argv: Sequence[str] | None) -> str:
    """How a result says what made it: ``scripts/<script>.py`` and its arguments (the
    process's own when ``argv`` is None)."""
    return ' '.join([f'scripts/{script}.py', *(argv if argv is not None else sys.argv[1:])])


def write_report(directory: Path, markdown_name: str, lines: Sequence[str], json_name: str,
                 record: Any) -> None:
    """A result's two files in ``directory``: the table (``lines``, one per line) and its
    data, each written atomically."""
    write_text(directory / markdown_name, '\n'.join(lines) + '\n')
    write_json(directory / json_name, record)


def read_json_object(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The JSON object in ``path``, or None if it is missing, unreadable or not an object (for
    scripts that tabulate whatever result files a folder holds)."""
    try:
        data = json.loads(Path(path).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def shipped_names(folder: str) -> tuple[str, ...]:
    """The names of the data files shipped in ``snakebot_ros/data/<folder>/`` (each
    ``<name>.json``), sorted: what the package holds, so a file added there is listed too."""
    from importlib import resources
    return tuple(sorted(entry.name.removesuffix('.json')
                        for entry in (resources.files('snakebot_ros') / 'data' / folder).iterdir()
                        if entry.name.endswith('.json') and entry.is_file()))


def read_data_file(name_or_path: str | os.PathLike[str], *, folder: str, builtin: tuple[str, ...],
                   what: str, error: type[ValueError]) -> tuple[Any, str]:
    """Parsed JSON of a shipped data file (``name`` in ``builtin``, from
    ``snakebot_ros/data/<folder>/``) or of a user's file by path, and the name to report it by;
    an unreadable or malformed file raises ``error`` naming the file, and a name that is neither
    shipped nor a file lists the shipped ones."""
    from importlib import resources
    if str(name_or_path) in builtin:
        source = f'{what} {name_or_path!s}'
        text = (resources.files('snakebot_ros') / 'data' / folder
                / f'{name_or_path}.json').read_text(encoding='utf-8')
    else:
        path = Path(name_or_path)
        source = str(path)
        shipped = ', '.join(builtin)
        if not path.exists() and path.suffix != '.json' and len(path.parts) == 1:
            raise error(f'{path}: unknown {what}; give one of the shipped {what}s ({shipped}) '
                        f'or the path of a {what} JSON file')
        try:
            text = path.read_text(encoding='utf-8')
        except FileNotFoundError:
            raise error(f'{path}: no such {what} file (the shipped {what}s are {shipped})') \
                from None
        except OSError as exc:
            raise error(f'{path}: cannot read {what} file ({exc.strerror or exc})') from None
    try:
        return json.loads(text), source
    except json.JSONDecodeError as exc:
        raise error(f'{source}: not valid JSON (line {exc.lineno}, column {exc.colno}: '
                    f'{exc.msg})') from None


def code_version() -> str:
    """Which code is running, for the record of a result: ``git describe --always --dirty`` of
    the checkout the package is imported from (a frozen worktree gives its commit), or the
    installed package's version when it is not a git checkout."""
    import subprocess
    here = Path(__file__).resolve().parent
    try:
        done = subprocess.run(['git', 'describe', '--always', '--dirty', '--abbrev=12',
                               '--exclude', '*'],
                              cwd=here, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        done = None
    if done is not None and done.returncode == 0 and done.stdout.strip():
        return f'git {done.stdout.strip()}'
    from importlib.metadata import PackageNotFoundError, version
    try:
        return f'snakebot_ros {version("snakebot_ros")}'
    except PackageNotFoundError:
        return 'unknown'
