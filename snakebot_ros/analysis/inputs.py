"""Loading what the user points ``analyze`` at: a recorded trial (bag), a genome, or a run.

A bag is read with :func:`snakebot_ros.bags.read_trial_bag`. A bag whose trial was cut off (the
recording stopped before the end, so it holds periods but no summary message) is read here,
period by period, as far as it goes, and marked incomplete. Every refusal is an
:class:`~snakebot_ros.analysis.runs.AnalysisInputError` whose text starts with the path.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from snakebot_ros import bags
from snakebot_ros.analysis.runs import AnalysisInputError, is_run_directory, run_folders
from snakebot_ros.config import TrialConfig
from snakebot_ros.scene import BUILTIN_SCENES, SIDES, Scene, SceneError, load_scene
from snakebot_ros.sim.trial import Trace, TrialResult, run_trial
from snakebot_ros.topics import (COMMANDS_TOPIC, JOINT_NAMES, JOINT_STATES_TOPIC, MessageError,
                                 joint_positions, stamp_ns)

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec


InputKind = Literal['bag', 'run', 'experiment']
BAG_MARKERS = ('metadata.yaml',)
BAG_SUFFIXES = ('.mcap', '.db3')


def detect(path: Path) -> InputKind:
    """What ``path`` is: a bag, a run folder or an experiment folder; anything else refused."""
    if not path.exists():
        raise AnalysisInputError(f'{path}: no such file or directory')
    if not path.is_dir():
        if path.suffix in BAG_SUFFIXES:
            raise AnalysisInputError(f'{path}: give the bag directory (the one holding '
                                     'metadata.yaml), not its storage file')
        raise AnalysisInputError(f'{path}: not a directory (expected a bag, a run folder or an '
                                 'experiment folder; a genome file goes with --genome)')
    if not any(path.iterdir()):
        raise AnalysisInputError(f'{path}: empty directory: neither a bag nor a run folder')
    if any((path / name).exists() for name in BAG_MARKERS) or any(
            p.suffix in BAG_SUFFIXES for p in path.iterdir()):
        return 'bag'
    if run_folders(path):
        return 'experiment'
    if is_run_directory(path):
        return 'run'
    raise AnalysisInputError(f'{path}: neither a bag (metadata.yaml) nor a run folder '
                             '(generations.csv) nor an experiment folder (run_*/)')


@dataclass(frozen=True)
class TrialSource:
    """One trial to analyse: its trace and what is known about where it came from."""

    origin: str
    """Human-readable source, e.g. ``bag results/x`` or ``genome genomes/g.json``."""
    trace: Trace
    scene: Scene
    config: TrialConfig
    """Settings that reproduce the trial (its length is the trace's)."""
    genome: ControllerSpec | None
    """The controller the trial ran, of either kind (None: not known)."""
    complete: bool
    """False for a trial cut off before its end (a partial bag)."""
    result: TrialResult | None = None
    """The trial's own outcome (from the bag's summary, or from simulating the genome)."""
    notes: tuple[str, ...] = field(default=())
    from_bag: bool = False
    """True when the trace was read from a bag rather than simulated here."""


def _scene_for(name: str, scene_arg: str | None, length_m: float, where: Path) -> Scene:
    chosen = scene_arg if scene_arg is not None else name
    if scene_arg is None and chosen not in BUILTIN_SCENES:
        raise AnalysisInputError(f'{where}: the trial ran in scene {name!r}, which is not built '
                                 'in: give its file with --scene')
    try:
        return load_scene(chosen, length_m=length_m)
    except SceneError as error:
        raise AnalysisInputError(str(error)) from None


def _period_s(trace: Trace, default: float) -> float:
    """The control period of a recorded trace, from its stamps, in whole nanoseconds.

    Stamps are integer nanoseconds; a period read back as 0.039999... s instead of 0.04 s would
    change the physics step of a replay, and with it the replay's result.
    """
    if len(trace.time_s) < 2:
        return default
    step_ns = round(float(np.median(np.diff(trace.time_s))) * 1e9)
    if step_ns <= 0 or step_ns == round(default * 1e9):
        return default
    return step_ns / 1e9


def _read_partial(path: Path) -> Trace:
    """The trace of a bag with periods but no summary, up to the last whole period."""
    from rosbags.rosbag2 import Reader, ReaderError

    store = bags.typestore()
    wanted = (bags.STEPS_TOPIC, JOINT_STATES_TOPIC, COMMANDS_TOPIC)
    found: dict[str, list[Any]] = {topic: [] for topic in wanted}
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections if c.topic in wanted]
            for connection, _, raw in reader.messages(connections=connections):
                found[connection.topic].append(store.deserialize_cdr(raw, connection.msgtype))
    except (ReaderError, OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise AnalysisInputError(bags.bag_problem(path, error)) from None
    steps, joints, commands = (found[topic] for topic in wanted)
    # A recording stopped mid-period may hold a period's joint state without its step; the
    # last step's centre of mass closes the previous period, so one period fewer is complete.
    count = min(len(steps), len(joints), len(commands))
    if count < 2:
        raise AnalysisInputError(f'{path}: the trial was cut off after {count} period(s): too '
                                 'little to analyse')
    try:
        angles = np.array([joint_positions(list(msg.name), list(msg.position))
                           for msg in joints[:count]])
    except MessageError as error:
        raise AnalysisInputError(f'{path}: {JOINT_STATES_TOPIC}: {error}') from None
    positions = np.array([np.asarray(s.positions_m, dtype=float).reshape(-1, 3)
                          for s in steps[:count]])
    n = positions.shape[1]
    periods = count - 1
    return Trace(
        time_s=np.array([stamp_ns(s.stamp.sec, s.stamp.nanosec) / 1e9
                         for s in steps[:periods]]),
        com=np.array([np.asarray(s.com_m, dtype=float) for s in steps[:count]]),
        positions=positions[:periods],
        joint_angles=angles[:periods],
        commands=np.array([np.asarray(m.data, dtype=float) for m in commands[:periods]]
                          ).reshape(periods, len(JOINT_NAMES)),
        raw_lrf=np.array([np.asarray(s.raw_lrf_m, dtype=float) for s in steps[:periods]]),
        held_lrf=np.array([np.asarray(s.held_lrf_m, dtype=float) for s in steps[:periods]]),
        fired=np.array([np.asarray(s.fired, dtype=bool) for s in steps[:periods]]),
        contacts=np.array([np.asarray(s.contacts, dtype=bool).reshape(n, len(SIDES))
                           for s in steps[:periods]]))


def load_bag(path: Path, *, scene_arg: str | None = None,
             genome: ControllerSpec | None = None) -> TrialSource:
    """A recorded trial from the bag at ``path`` (whole, or as far as a cut-off bag goes).

    ``scene_arg`` names the scene when the bag's is not built in or not recorded; ``genome``
    supplies the genome a cut-off bag lacks (it is stored only in the final summary), which the
    sensor-use ablation needs.
    """
    from rosbags.rosbag2 import ReaderError

    defaults = TrialConfig()
    length_m = defaults.robot.length_m
    try:
        topics = bags.bag_topics(path)
    except (ReaderError, OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise AnalysisInputError(bags.bag_problem(path, error)) from None
    if not topics:
        raise AnalysisInputError(f'{path}: empty bag: it holds no topics')
    notes: list[str] = []
    if bags.SUMMARY_TOPIC in topics:
        try:
            recorded = bags.read_trial_bag(path)
        except bags.BagError as error:
            raise AnalysisInputError(str(error)) from None
        result = recorded.result
        assert result.trace is not None  # read_trial_bag always returns the trace
        scene = _scene_for(result.scene, scene_arg, length_m, path)
        trace = result.trace
        config = replace(defaults, periods=len(trace.time_s),
                         period_s=_period_s(trace, defaults.period_s),
                         scene=scene_arg or result.scene, world=result.world,
                         physics=replace(defaults.physics,
                                         engine=result.engine or defaults.physics.engine),
                         fitness_reading=result.fitness_reading)
        if result.blew_up:
            notes.append(f'the physics blew up ({result.blow_up_reason}): the trial scored 0')
        return TrialSource(origin=f'bag {path}', trace=trace, scene=scene, config=config,
                           genome=genome or recorded.genome, complete=True, result=result,
                           notes=tuple(notes), from_bag=True)
    missing = [topic for topic in (bags.STEPS_TOPIC, JOINT_STATES_TOPIC, COMMANDS_TOPIC)
               if topic not in topics]
    if missing:
        raise AnalysisInputError(f'{path}: not a recorded Snakebot trial: no '
                                 f'{", ".join(missing)} (topics: {", ".join(sorted(topics))})')
    trace = _read_partial(path)
    scene_name = scene_arg or 'corridor'
    scene = _scene_for(scene_name, scene_arg, length_m, path)
    period_s = _period_s(trace, defaults.period_s)
    notes.append(f'partial bag: the trial was cut off; {len(trace.time_s)} whole periods '
                 f'({len(trace.time_s) * period_s:.2f} s) recorded and analysed, no summary '
                 'message')
    if scene_arg is None:
        notes.append('the scene is recorded only in the summary: assumed the corridor '
                     '(give --scene otherwise)')
    if genome is None:
        notes.append('the genome is recorded only in the summary: sensor use not measured '
                     '(give --genome to measure it)')
    config = replace(defaults, periods=len(trace.time_s), period_s=period_s,
                     scene=scene_name)
    return TrialSource(origin=f'bag {path}', trace=trace, scene=scene, config=config,
                       genome=genome, complete=False, notes=tuple(notes), from_bag=True)


def simulate(genome: ControllerSpec, config: TrialConfig, *, origin: str,
             scene: Scene | None = None) -> TrialSource:
    """A trial of ``genome`` simulated now, as a source like a bag's."""
    if scene is None:
        try:
            scene = load_scene(config.scene, length_m=config.robot.length_m)
        except SceneError as error:
            raise AnalysisInputError(str(error)) from None
    result = run_trial(genome, config, scene=scene)
    assert result.trace is not None  # run_trial always records the trace
    notes = [f'the physics blew up ({result.blow_up_reason}): the trial scored 0'] \
        if result.blew_up else []
    return TrialSource(origin=origin, trace=result.trace, scene=scene, config=config,
                       genome=genome, complete=True, result=result, notes=tuple(notes))
