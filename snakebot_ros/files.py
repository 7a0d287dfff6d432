"""Atomic file writes: a reader (or a run killed mid-write) sees the old file or the whole new one.

Checkpoints, statistics, genomes and reports are all written this way, so no half-written file
survives a kill. The text goes to a temporary file in the same directory (created with the
user's umask, like any other file), is flushed to disk, and then replaces the target.
"""
from __future__ import annotations

import json
import os
import uuid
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
