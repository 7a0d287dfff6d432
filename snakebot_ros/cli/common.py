"""What every command line of the package shares: user errors end with one line and status 2."""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from snakebot_ros.config import ENGINES, FITNESS_READINGS, TrialConfig, WorldVariation
from snakebot_ros.physics.engine import engine_problem

from snakebot_ros.genome import Genome, GenomeError
from snakebot_ros.perturb import BUILTIN_SETS, DEFAULT_SET, PerturbationError
from snakebot_ros.scene import BUILTIN_SCENES, SceneError

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.steered import SteeredGait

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


RECORDED_DAMAGE = ('limp', 'stuck')
"""The damage a genome's provenance may record: the evolver's ``--limp`` and ``--stuck``
actuators (``WorldVariation.limp_actuators`` and ``stuck_actuators``)."""
OPTION_FLAGS = {'engine': '--engine', 'scene': '--scene', 'fitness': '--fitness'}
"""How a command names the options that override a genome's record (sim_node: parameters)."""


def _recorded_engine(recorded: object, source: str, flag: str) -> str:
    """The engine ``provenance.engine`` of the genome file ``source`` records, checked: an
    unknown one is the file's bad field, one that cannot run here says which option helps."""
    if not isinstance(recorded, str) or recorded not in ENGINES:
        raise GenomeError('provenance.engine', f'unknown engine {recorded!r}; the engines are '
                          f'{", ".join(ENGINES)}' + (f' ({flag} to run it on one of them)'
                                                     if flag else ''), source)
    problem = engine_problem(recorded)
    if problem:
        raise UsageError(f'{source}: provenance.engine records {recorded}, which cannot run '
                         f'here ({problem.removeprefix("--engine: ")})'
                         + (f'; give {flag} to choose another' if flag else ''))
    return recorded


def _recorded_scene(recorded: object, source: str, config: TrialConfig) -> str:
    """The scene ``provenance.scene`` records, checked (a name or file that does not load is
    the file's bad field)."""
    from snakebot_ros.scene import SceneError, load_scene

    if not isinstance(recorded, str) or not recorded:
        raise GenomeError('provenance.scene', f'expected a scene name or file, got '
                          f'{recorded!r}', source)
    try:
        load_scene(recorded, length_m=config.robot.length_m)
    except SceneError as error:
        raise GenomeError('provenance.scene', str(error), source) from None
    return recorded


def _recorded_damage(provenance: Mapping[str, Any], source: str,
                     config: TrialConfig) -> dict[str, tuple[int, ...]]:
    """The damaged actuators ``provenance.limp`` and ``provenance.stuck`` record, checked."""
    count = 2 * config.robot.n_joints
    found: dict[str, tuple[int, ...]] = {}
    for name in RECORDED_DAMAGE:
        if name not in provenance:
            continue
        value = provenance[name]
        if not isinstance(value, list) or not all(
                isinstance(item, int) and not isinstance(item, bool) and 0 <= item < count
                for item in value):
            raise GenomeError(f'provenance.{name}', f'expected a list of actuators 0 to '
                              f'{count - 1}, got {value!r}', source)
        if value:
            found[name] = tuple(sorted(set(value)))
    return found


def load_controller_file(path: str, *, max_range_cm: float) -> Genome | SteeredGait:
    """The controller a ``--genome`` file holds, of either kind (SPEC 10), checked as its kind's
    reader checks it: a GP genome exactly as :func:`snakebot_ros.genome.load_genome` reads it
    (ranges up to ``max_range_cm``), a steered gait as
    :func:`snakebot_ros.sim.controllers.steered.steered_from_dict` does; a ``GenomeError``
    naming the file and the field for anything refused."""
    from snakebot_ros.sim.controllers.base import read_controller
    return read_controller(path, max_range_cm=max_range_cm)


def genome_trial(prog: str, genome: Genome | SteeredGait, config: TrialConfig, *, source: str,
                 engine: str | None = None, scene: str | None = None,
                 fitness: str | None = None,
                 flags: Mapping[str, str] = OPTION_FLAGS) -> tuple[TrialConfig, str]:
    """The one rule of every reader of a genome file (SPEC 9): ``config`` running the genome
    from the file ``source`` on the engine, in the scene and damaged world, and scored by the
    reading that the options give (``engine``, ``scene``, ``fitness``: None when not given),
    else that the genome records (``provenance.engine``, ``provenance.scene``,
    ``provenance.limp`` and ``provenance.stuck``, ``fitness_reading``), else ``config``'s own;
    and the one line ``PROG: ..., as the genome records (OPTIONS to change)`` saying what was
    taken from the file, '' when nothing was. The genome's controller readings (``time_unit``,
    ``max_rate_deg_s``, ``walls``) always hold and are named in that line. A bad option is a
    :class:`UsageError` naming it (``flags``: how the command spells its options); a bad
    record a :class:`GenomeError` naming the field of the file."""
    provenance = genome.provenance or {}
    taken: list[str] = []
    changeable: list[str] = []
    flags = {**OPTION_FLAGS, **flags}
    if engine is not None:
        config = with_engine(config, engine)
    elif 'engine' in provenance:
        recorded = _recorded_engine(provenance['engine'], source, flags['engine'])
        config = replace(config, physics=replace(config.physics, engine=recorded))
        taken.append(f'engine {recorded}')
        changeable.append(flags['engine'])
    else:
        config = with_engine(config, config.physics.engine)
    if scene is not None:
        config = replace(config, scene=scene)
    elif 'scene' in provenance:
        config = replace(config, scene=_recorded_scene(provenance['scene'], source, config))
        taken.append(f'scene {config.scene}')
        changeable.append(flags['scene'])
    damage = _recorded_damage(provenance, source, config)
    if damage:
        config = replace(config, world=replace(
            config.world,
            limp_actuators=damage.get('limp', config.world.limp_actuators),
            stuck_actuators=damage.get('stuck', config.world.stuck_actuators)))
        taken += [f'{name} actuators {",".join(map(str, actuators))}'
                  for name, actuators in damage.items()]
    reading = fitness if fitness is not None else genome.fitness_reading
    if reading not in FITNESS_READINGS:
        raise UsageError(f'{flags["fitness"]}: expected one of {", ".join(FITNESS_READINGS)}, '
                         f'got {reading!r}')
    config = replace(config, fitness_reading=reading)
    if fitness is None and genome.fitness_reading != 'displacement':
        taken.append(f'scored by the {reading} reading')
        changeable.append(flags['fitness'])
    if getattr(genome, 'time_unit', 'second') != 'second':
        taken.append(f'time in {config.period_s * 1000:g} ms steps')
    if genome.max_rate_deg_s is not None:
        taken.append(f'commands rate-limited to {genome.max_rate_deg_s:g} deg/s')
    walls = getattr(genome, 'walls', None)
    if walls is not None:
        taken.append(f'wall terminals from rays read '
                     f'{"every period" if walls.sampling == "every_period" else "when held"}'
                     f' and the IMU of segment {walls.imu_segment}')
    if not taken:
        return config, ''
    changeable = [flag for flag in changeable if flag]
    return config, (f'{prog}: {", ".join(taken)}, as the genome records'
                    + (f' ({", ".join(changeable)} to change)' if changeable else ''))


def world_words(config: TrialConfig, seed: int | None = None,
                set_name: str | None = None) -> str:
    """The world of a trial in a few words, '' for the nominal one: the perturbed world of
    ``seed`` (of the set ``set_name``) and the damaged actuators, which every world keeps."""
    words = [f'perturbed world {seed}' + (f' of set {set_name!r}' if set_name else '')
             ] if seed is not None else []
    for name, actuators in (('limp', config.world.limp_actuators),
                            ('stuck', config.world.stuck_actuators)):
        if actuators:
            words.append(f'{name} actuators {",".join(map(str, actuators))}')
    return ', '.join(words)


def with_recorded_damage(config: TrialConfig, world: WorldVariation) -> WorldVariation:
    """``world`` (a world drawn from a perturbation set) carrying the damage
    ``config``'s world has: a perturbed world of a damaged genome stays damaged
    (:func:`snakebot_ros.sim.robust.keeping_damage`)."""
    from snakebot_ros.sim.robust import keeping_damage

    return keeping_damage(config, world)


def check_port(flag: str, port: int) -> None:
    """Refuse (:class:`UsageError`) a TCP ``port`` that a server of ours could not listen on at
    127.0.0.1, before any work: out of 0 (any free port) to 65535, or in use now."""
    import socket

    if not 0 <= port <= 65535:
        raise UsageError(f'{flag} {port}: expected a port from 1 to 65535 (0: any free port)')
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        # As a server sets it: a port left in TIME_WAIT is free, one listened on is not.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(('127.0.0.1', port))
        except OSError as error:
            raise UsageError(f'{flag} {port}: cannot listen on 127.0.0.1:{port} '
                             f'({error.strerror or error}); give a free port, or 0 for any'
                             ) from None


NOMINAL_WORLD_SEED = -1
"""The world seed that means the nominal world, everywhere a seed picks a world (``evaluate
--world``, ``sim_node``'s ``world``, ``config/snakebot.yaml``)."""


def check_world_seed(flag: str, seed: int) -> None:
    """Refuse a world seed below :data:`NOMINAL_WORLD_SEED` (-1: the nominal world)."""
    if seed < NOMINAL_WORLD_SEED:
        raise UsageError(f'{flag} {seed}: expected a seed >= 0, or {NOMINAL_WORLD_SEED} for '
                         'the nominal world')
