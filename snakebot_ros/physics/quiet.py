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


@contextlib.contextmanager
def silenced_stdout() -> Iterator[None]:
    """Within the block, whatever C code writes to fd 1 is discarded."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all (a daemon): nothing to protect
        yield
        return
    sink = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(sink, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(sink)
