"""What every command line of the package shares: user errors end with one line and status 2."""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import NoReturn

from snakebot_ros.config import ENGINES, TrialConfig
from snakebot_ros.physics.engine import engine_problem

from snakebot_ros.genome import GenomeError
from snakebot_ros.perturb import BUILTIN_SETS, DEFAULT_SET, PerturbationError
from snakebot_ros.scene import BUILTIN_SCENES, SceneError

USER_ERRORS = (GenomeError, SceneError, PerturbationError)


class UsageError(ValueError):
    """Bad options or input that the user can fix; reported as one line, exit status 2."""


def fail(prog: str, message: str) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit with status 2."""
    print(f'{prog}: error: {message}', file=sys.stderr)
    raise SystemExit(2)


def check_imported_copy() -> None:
    """Refuse (:class:`UsageError`) to go on with another copy of the package than the one
    ``PYTHONPATH`` names: ``python -m`` puts the working folder first on the import path, so
    ``PYTHONPATH=FROZEN python -m ...`` run from a checkout imports the checkout, and a long run
    meant for a frozen copy would follow every edit of the working tree."""
    here = Path(__file__).resolve().parents[1]
    for entry in filter(None, os.environ.get('PYTHONPATH', '').split(os.pathsep)):
        named = Path(entry).resolve() / here.name
        if (named / '__init__.py').is_file():
            if named != here:
                raise UsageError(
                    f'PYTHONPATH names {named}, but {here} was imported (python -m puts the '
                    'working folder first): run with python -P, or from that folder')
            return


def run_cli(prog: str, body: Callable[[], int]) -> int:
    """Run ``body`` turning user errors into a one-line message and exit status 2."""
    try:
        return body()
    except (*USER_ERRORS, UsageError) as exc:
        fail(prog, str(exc))
    except KeyboardInterrupt:
        print(f'{prog}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``evaluate ... | head``): nothing left to say to it. Point
        # stdout at nothing so that the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


def add_engine_option(parser: argparse.ArgumentParser, default: str | None,
                      default_text: str | None = None) -> None:
    """The ``--engine`` option every command that simulates shares."""
    parser.add_argument('--engine', default=default, metavar='NAME',
                        help=f'physics engine: {", ".join(ENGINES)} '
                             f'(default {default_text or default})')


def with_engine(config: TrialConfig, engine: str) -> TrialConfig:
    """``config`` running on ``engine``; an unknown name, or an engine that cannot run here,
    is a :class:`UsageError`."""
    problem = engine_problem(engine)
    if problem:
        raise UsageError(problem)
    return replace(config, physics=replace(config.physics, engine=engine))


def shipped_choices(names: Sequence[str], what: str, default: str | None) -> str:
    """Help text of an option naming a shipped data file or a user's file: every shipped name
    (``default`` marked), then a JSON file of ``what``."""
    listed = ', '.join(f"'{name}'" + (' (default)' if name == default else '')
                       for name in names)
    return f'{listed}, or a {what} JSON file'


def scene_help(default: str | None = 'corridor') -> str:
    """What a ``--scene`` option takes: every shipped scene, or a scene file."""
    return shipped_choices(BUILTIN_SCENES, 'scene', default)


def perturb_set_help(default: str | None = DEFAULT_SET) -> str:
    """What a ``--perturb-set`` option takes: every shipped perturbation set, or a file."""
    return shipped_choices(BUILTIN_SETS, 'perturbation set', default)
