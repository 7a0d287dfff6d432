"""Keep PyBullet's C-level chatter off standard output.

PyBullet prints its build time at import and a line whenever the constraint solver changes,
straight to file descriptor 1. ``evaluate --json`` promises one JSON object on stdout, and the
lines tell a user nothing, so they are discarded.
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def _silenced(fd: int, stream: Any) -> Iterator[None]:
    """Within the block, whatever C code writes to file descriptor ``fd`` is discarded."""
    stream.flush()
    try:
        saved = os.dup(fd)
    except OSError:  # no such stream at all (a daemon): nothing to protect
        yield
        return
    sink = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(sink, fd)
        yield
    finally:
        stream.flush()
        os.dup2(saved, fd)
        os.close(saved)
        os.close(sink)


def silenced_stdout() -> contextlib.AbstractContextManager[None]:
    """Within the block, whatever C code writes to fd 1 is discarded."""
    return _silenced(1, sys.stdout)


@contextlib.contextmanager
def silenced_output() -> Iterator[None]:
    """Within the block, whatever C code writes to fd 1 or fd 2 is discarded (PyBullet's
    import banner goes to either, depending on the build)."""
    with _silenced(1, sys.stdout), _silenced(2, sys.stderr):
        yield
