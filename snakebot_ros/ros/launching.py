"""Starting the nodes as processes: the plain-Python twin of ``launch/snakebot.launch.py``, and
the one launcher that the tests, the benchmarks and ``analyze --transfer --ros`` share.

``launch/snakebot.launch.py`` and :func:`pair_lines` turn the same launch arguments (genome,
engine, scene, mode, world, params_file) into the same two nodes: ``sim_node`` and
``controller``, the controller on sim time in lockstep. Without a ROS installation (no
``ros2 launch``), ``python -m snakebot_ros.ros.launching genome:=G.json mode:=lockstep`` starts
the pair with the same arguments and stops both on Ctrl-C, or when the sim exits: with
``exit_when_done`` (the default in lockstep) the sim exits when its trial is over, having
logged its fitness, and the controller is stopped after it. The twin starts the controller
once the sim is up (:class:`NodePair`'s ``sim_first``): a sim that refuses its settings ends the
twin with its one line and its status, and no controller is started.

Plain Python, no rclpy: a node is a ``python -m snakebot_ros.ros.MODULE`` process, and
:func:`isolated_env` keeps it on a ROS domain of its own, discovering this host only.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import IO

import numpy as np

PACKAGE = 'snakebot_ros'
SIM_MODULE = f'{PACKAGE}.ros.sim_node'
CONTROLLER_MODULE = f'{PACKAGE}.ros.controller_node'
MODES = ('realtime', 'lockstep')
LAUNCH_ARGUMENTS: dict[str, tuple[str, str]] = {
    'genome': ('', 'controller file for the controller and the sensors: a GP genome or a '
                   'steered gait'),
    'engine': ('', "physics engine: pybullet, mujoco or ode (empty: the parameter file's; the "
                   "shipped file's: the genome's record, else pybullet)"),
    'scene': ('', "shipped scene name or scene JSON file (empty: the parameter file's; the "
                  "shipped file's: the genome's record, else corridor)"),
    'mode': ('realtime', 'realtime (25 Hz wall clock) or lockstep (sim time)'),
    'world': ('', 'seed of a perturbed world (empty: the nominal world)'),
    'params_file': ('', 'parameter file (empty: the installed config/snakebot.yaml)'),
    'exit_when_done': ('', 'end the launch when the trial is over, its fitness printed: true or '
                           'false (empty: true in lockstep, false in real time)'),
}
"""The launch file's arguments: name -> (default, description). An empty default adds no
parameter, so that the parameter file's value holds (``ros2 launch`` passes a declared
default as if given)."""
DOMAIN_IDS = (1, 101)
"""ROS domains drawn for a private graph, inclusive: the range whose DDS ports stay below the
ephemeral ones on Linux."""
STOP_S = 10.0
"""How long a node gets to end after SIGINT before it is killed. Seconds."""
SIM_STARTED = ' trial of '
"""Words of ``sim_node``'s start line (``lockstep trial of 20 s in scene ...``), logged once
its settings are checked and its world is built: the sim is up."""
SIM_READY_S = 60.0
"""The twin starts the controller once the sim has said :data:`SIM_STARTED`, or after this
long if the sim is still running without a word of it (a log format without the message).
Seconds."""

ParameterValue = str | bool | int | float
BOOLEANS: dict[str, bool | None] = {'': None, 'true': True, 'false': False}
"""A boolean launch argument's words (``ros2 launch`` passes text), '' for not given."""


def source_root() -> Path:
    """The directory holding the ``snakebot_ros`` package that runs this code."""
    return Path(__file__).resolve().parents[2]


def default_params_file() -> Path:
    """``config/snakebot.yaml``: next to the package in a checkout, else under the install
    prefix's ``share/snakebot_ros`` (colcon, pip)."""
    here = Path(__file__).resolve()
    candidates = [here.parents[2] / 'config' / 'snakebot.yaml']
    candidates += [parent / 'share' / PACKAGE / 'config' / 'snakebot.yaml'
                   for parent in here.parents]
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config' / 'snakebot.yaml')
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f'config/snakebot.yaml is in none of: '
                            f'{", ".join(str(p) for p in candidates)}')


def private_domain_id(rng: np.random.Generator | None = None) -> int:
    """A ROS domain for a graph of its own, drawn from :data:`DOMAIN_IDS` (by ``rng``, or from
    the operating system's entropy)."""
    rng = np.random.default_rng() if rng is None else rng
    low, high = DOMAIN_IDS
    return int(rng.integers(low, high + 1))


def isolated_env(domain_id: int, log_dir: Path | None = None,
                 base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a node process: ``base`` (default: this process's) on ROS domain
    ``domain_id`` with discovery limited to this host, ROS logs in ``log_dir`` if given, and
    this package importable by ``python -m``."""
    env = dict(os.environ if base is None else base)
    env.update({'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'PYTHONUNBUFFERED': '1',
                'PYTHONPATH': os.pathsep.join([str(source_root()), env.get('PYTHONPATH', '')]
                                              ).rstrip(os.pathsep)})
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)
    return env


def ros_value(value: ParameterValue) -> str:
    """A parameter value as ``-p NAME:=VALUE`` takes it (YAML: ``true``, ``1.5``, ``text``)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)  # always with a point, so that it stays a double
    return str(value)


@dataclass(frozen=True)
class NodeLine:
    """How one node is started: its executable, its options, and its ROS parameters (after
    those of the parameter file)."""

    executable: str
    """``sim_node`` or ``controller``: the node's name and its console script."""
    module: str
    arguments: tuple[str, ...] = ()
    parameters: Mapping[str, ParameterValue] = field(default_factory=dict)

    def command(self, params_file: Path | None = None) -> list[str]:
        """``python -m MODULE ARGUMENTS --ros-args [--params-file F] -p NAME:=VALUE ...``."""
        ros: list[str] = []
        if params_file is not None:
            ros += ['--params-file', str(params_file)]
        for name, value in self.parameters.items():
            ros += ['-p', f'{name}:={ros_value(value)}']
        return [sys.executable, '-m', self.module, *self.arguments,
                *(['--ros-args', *ros] if ros else [])]


@dataclass(frozen=True)
class PairLaunch:
    """The launch arguments of the pair, and what a caller adds to each node."""

    genome: str = ''
    engine: str = ''
    """Empty: the parameter file's, or the node's default."""
    scene: str = ''
    mode: str = 'realtime'
    world: str = ''
    """Seed of a perturbed world; empty: the nominal world."""
    params_file: str = ''
    exit_when_done: bool | None = None
    """Whether the pair ends with its trial; None: in lockstep only."""
    sim_arguments: tuple[str, ...] = ()
    """Further ``sim_node`` options, such as ``--summary F`` or ``--exit-when-done``."""
    sim_parameters: Mapping[str, ParameterValue] = field(default_factory=dict)
    controller_arguments: tuple[str, ...] = ()

    @classmethod
    def from_arguments(cls, values: Mapping[str, str]) -> PairLaunch:
        """From launch argument values (``name`` -> text, as ``ros2 launch`` gives them)."""
        unknown = sorted(set(values) - set(LAUNCH_ARGUMENTS))
        if unknown:
            raise ValueError(f'unknown launch argument {unknown[0]!r}; the arguments are '
                             f'{", ".join(LAUNCH_ARGUMENTS)}')
        mode = values.get('mode', 'realtime') or 'realtime'
        if mode not in MODES:
            raise ValueError(f'mode: expected one of {", ".join(MODES)}, got {mode!r}')
        world = values.get('world', '')
        if world and (not world.lstrip('-').isdigit() or int(world) < -1):
            raise ValueError(f'world: expected a seed >= 0, or -1 for the nominal world, got '
                             f'{world!r}')
        ends = values.get('exit_when_done', '').strip().lower()
        if ends not in BOOLEANS:
            raise ValueError(f'exit_when_done: expected true or false (or nothing), got '
                             f'{values["exit_when_done"]!r}')
        return cls(genome=values.get('genome', ''), engine=values.get('engine', ''),
                   scene=values.get('scene', ''), mode=mode, world=world,
                   params_file=values.get('params_file', ''), exit_when_done=BOOLEANS[ends])

    @property
    def ends_with_trial(self) -> bool:
        """Whether the sim exits when its trial is over, and the pair with it: as asked, else
        in lockstep (whose trial takes seconds; a real-time pair runs until stopped)."""
        return self.mode == 'lockstep' if self.exit_when_done is None else self.exit_when_done


def pair_lines(launch: PairLaunch) -> tuple[NodeLine, NodeLine]:
    """The sim's and the controller's lines for ``launch``: what ``launch/snakebot.launch.py``
    starts too. The launch arguments become ROS parameters, so they win over the parameter
    file; in lockstep the controller runs on the sim's ``/clock``."""
    sim: dict[str, ParameterValue] = {'use_sim_time': False, 'mode': launch.mode}
    controller: dict[str, ParameterValue] = {'use_sim_time': launch.mode == 'lockstep'}
    for name in ('engine', 'scene', 'genome'):
        value = getattr(launch, name)
        if value:  # an empty override would be no value at all for ROS
            sim[name] = value
    controller_arguments = tuple(launch.controller_arguments)
    if launch.genome:
        # The controller takes it as an option; as its parameter too, for --managed.
        controller['genome'] = launch.genome
        controller_arguments = ('--genome', launch.genome, *controller_arguments)
    if launch.world:
        sim['world'] = int(launch.world)
    if launch.ends_with_trial:
        sim['exit_when_done'] = True
    elif launch.exit_when_done is False:
        sim['exit_when_done'] = False  # over a parameter file's true
    sim.update(launch.sim_parameters)
    return (NodeLine('sim_node', SIM_MODULE, tuple(launch.sim_arguments), sim),
            NodeLine('controller', CONTROLLER_MODULE, controller_arguments, controller))


class NodeProcess:
    """One node (or any ``python -m MODULE``) in a process of its own.

    Its stderr, where ROS logs, goes to ``log_path`` (appended, so that a node restarted under
    the same name keeps one log; :meth:`log` reads this process's part), to this process's own
    stderr with ``screen``, or nowhere; with ``relay`` (and no ``log_path``) it comes through
    this process, line by line, so that :meth:`log` has it too.
    """

    def __init__(self, module: str, args: Sequence[str], env: Mapping[str, str],
                 log_path: Path | None = None, *, screen: bool = False,
                 command: Sequence[str] | None = None, relay: bool = False) -> None:
        self.module = module
        self.args = list(args)
        self.log_path = log_path
        argv = list(command) if command is not None else [sys.executable, '-m', module,
                                                          *self.args]
        relay = relay and log_path is None
        self._echo = screen
        stderr: int | IO[bytes] | None = (subprocess.PIPE if relay else
                                          None if screen else subprocess.DEVNULL)
        log: IO[bytes] | None = None
        self._log_start = 0
        self._relayed: list[bytes] = []
        self._relay: threading.Thread | None = None
        if log_path is not None:
            log_path.parent.mkdir(parents=True, exist_ok=True)
            log = stderr = open(log_path, 'ab')
            self._log_start = log.tell()  # where this process's lines begin
        try:
            self.process = subprocess.Popen(argv, env=dict(env), stderr=stderr,
                                            stdout=None if screen else subprocess.DEVNULL,
                                            cwd=source_root())
        finally:
            if log is not None:
                log.close()  # the child holds its own descriptor
        if relay:
            self._relay = threading.Thread(target=self._pass_on, daemon=True)
            self._relay.start()

    def _pass_on(self) -> None:
        """``relay``: the child's stderr kept, each line as it comes, and passed on to this
        process's with ``screen``."""
        stream = self.process.stderr
        assert stream is not None
        out = sys.stderr.buffer
        for line in iter(stream.readline, b''):
            self._relayed.append(line)
            if self._echo:
                out.write(line)
                out.flush()
        stream.close()

    def _relayed_all(self) -> None:
        """After the exit: wait until the relay has passed on the child's last lines."""
        if self._relay is not None:
            self._relay.join(timeout=STOP_S)

    def log(self) -> str:
        """Everything this process of the node wrote on stderr so far (its ROS log lines
        among them), not what an earlier process of the same name left in the file."""
        if self.log_path is None:
            return b''.join(self._relayed).decode('utf-8', errors='replace')
        with open(self.log_path, 'rb') as file:
            file.seek(self._log_start)
            return file.read().decode('utf-8', errors='replace')

    def alive(self) -> bool:
        return self.process.poll() is None

    def wait(self, timeout_s: float | None = None) -> int:
        """Wait for the exit; its status (``subprocess.TimeoutExpired`` after ``timeout_s``)."""
        status = self.process.wait(timeout=timeout_s)
        self._relayed_all()
        return status

    def kill(self) -> None:
        """SIGKILL: the node dies without any clean-up, as in a crash."""
        self.process.kill()
        self.wait(timeout_s=STOP_S)

    def interrupt(self, timeout_s: float = 15.0) -> int:
        """SIGINT (Ctrl-C), then the exit status."""
        self.process.send_signal(signal.SIGINT)
        return self.wait(timeout_s)

    def stop(self, timeout_s: float = STOP_S) -> None:
        """End the process whatever its state: SIGINT, then SIGKILL if it lingers."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        self._relayed_all()


class NodePair:
    """``sim_node`` and ``controller`` of a :class:`PairLaunch`, started at once (a context
    manager that stops both).

    With ``sim_first`` the controller starts only once the sim is up (it has logged
    :data:`SIM_STARTED`), and not at all when the sim exits first, refusing its settings: then
    :attr:`nodes` holds the sim alone, and the sim's error is the last line its user reads.
    """

    def __init__(self, launch: PairLaunch, *, env: Mapping[str, str],
                 log_dir: Path | None = None, screen: bool = False,
                 sim_first: bool = False) -> None:
        params = Path(launch.params_file) if launch.params_file else None
        self.lines = pair_lines(launch)
        self.nodes: list[NodeProcess] = []
        try:
            for line in self.lines:
                if self.nodes and sim_first and not self._sim_up():
                    break
                self.nodes.append(NodeProcess(
                    line.module, line.arguments, env, screen=screen,
                    log_path=None if log_dir is None else log_dir / f'{line.executable}.log',
                    command=line.command(params), relay=sim_first))
        except BaseException:
            self.stop()
            raise

    def _sim_up(self, poll_s: float = 0.05) -> bool:
        """Wait until the sim has said it started (True) or has exited (False); True after
        :data:`SIM_READY_S` of a sim that runs without saying it."""
        end = time.monotonic() + SIM_READY_S
        while self.sim.alive():
            if SIM_STARTED in self.sim.log() or time.monotonic() > end:
                return True
            time.sleep(poll_s)
        return False

    @property
    def started(self) -> bool:
        """Whether both nodes were started (with ``sim_first``: the sim did not refuse)."""
        return len(self.nodes) == len(self.lines)

    @property
    def sim(self) -> NodeProcess:
        return self.nodes[0]

    @property
    def controller(self) -> NodeProcess:
        return self.nodes[1]

    def __enter__(self) -> NodePair:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_sim(self, timeout_s: float | None = None) -> int:
        """Wait for the sim to exit (``--exit-when-done``); its status."""
        return self.sim.wait(timeout_s)

    def wait_any(self, poll_s: float = 0.2) -> NodeProcess:
        """Wait until one of the two exits; that one."""
        while True:
            for node in self.nodes:
                if not node.alive():
                    return node
            time.sleep(poll_s)

    def stop(self) -> None:
        """Stop the controller, then the sim."""
        for node in reversed(self.nodes):
            node.stop()


def parse_launch_arguments(argv: Sequence[str]) -> dict[str, str]:
    """``name:=value`` words, as ``ros2 launch`` takes them, into a dict."""
    values: dict[str, str] = {}
    for word in argv:
        name, sep, value = word.partition(':=')
        if not sep or not name:
            raise ValueError(f'expected NAME:=VALUE, got {word!r}; the arguments are '
                             f'{", ".join(LAUNCH_ARGUMENTS)}')
        values[name] = value
    return values


def _usage() -> str:
    lines = [f'usage: python -m {PACKAGE}.ros.launching [NAME:=VALUE ...]',
             'Start sim_node and controller as launch/snakebot.launch.py does, without ROS '
             "launch; Ctrl-C stops both. Arguments (ros2 launch's syntax):"]
    lines += [f'  {name}:=  {text} (default {default!r})'
              for name, (default, text) in LAUNCH_ARGUMENTS.items()]
    return '\n'.join(lines)


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM, like Ctrl-C, stops the pair and ends this process cleanly."""
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _from_here(launch: PairLaunch) -> PairLaunch:
    """``launch`` with its genome, parameter file and scene file taken from this shell's
    directory, as ``ros2 launch`` takes them (the nodes run in the checkout); a shipped scene's
    name stays a name."""
    def here(path: str) -> str:
        return str(Path(path).resolve()) if path else ''
    scene = launch.scene
    if scene.endswith('.json') and Path(scene).is_file():
        scene = here(scene)
    return replace(launch, genome=here(launch.genome), params_file=here(launch.params_file),
                   scene=scene)


def main(argv: list[str] | None = None) -> int:
    """``python -m snakebot_ros.ros.launching``: the pair, on this shell's ROS graph; the exit
    status of the node that ends first, 0 after Ctrl-C."""
    words = sys.argv[1:] if argv is None else argv
    if any(word in ('-h', '--help') for word in words):
        print(_usage())
        return 0
    try:
        launch = _from_here(PairLaunch.from_arguments(parse_launch_arguments(words)))
        if not launch.params_file:
            launch = replace(launch, params_file=str(default_params_file()))
    except (ValueError, FileNotFoundError) as error:
        print(f'launching: error: {error}', file=sys.stderr)
        return 2
    with _terminate_as_interrupt():
        try:
            pair = NodePair(launch, env=dict(os.environ), screen=True, sim_first=True)
        except KeyboardInterrupt:
            return 0  # stopped while the sim started: nothing left running
        with pair:
            return _wait_pair(pair, launch)


def _wait_pair(pair: NodePair, launch: PairLaunch) -> int:
    """The twin's wait for its started pair; its exit status (see :func:`main`)."""
    try:
        if not pair.started:
            # The sim refused to start (its one line said why): no controller to wait for.
            return pair.sim.wait()
        ended = pair.wait_any()
    except KeyboardInterrupt:
        return 0
    status = int(ended.wait())
    if ended is pair.sim and status == 0 and launch.ends_with_trial:
        # The sim logged the trial's fitness and left: the controller has nothing to do.
        pair.controller.stop()
        print(f'launching: the trial is over; controller ended with status '
              f'{pair.controller.process.returncode}', file=sys.stderr, flush=True)
        return int(pair.controller.process.returncode or 0)
    return status


if __name__ == '__main__':
    sys.exit(main())
