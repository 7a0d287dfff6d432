"""The behavioural strategies of best-of-run bots, as in the paper's section 3.

For each genome: count its wall contacts per side, measure its sensor use by ablation (the same
trial again with the ``lrf`` terminal held at 0 and, for a genome with the wall terminals, its
wall estimator blind, so ``wall_offset`` and ``wall_heading`` are 0 too; the fitness change is
the sensors' worth),
measure the genome's own chaos floor (the trial again with every mass changed by one part in a
billion, which no controller can notice), and label it with :func:`classify`. The thresholds
are module constants, documented where they are defined, so that a reader can check a label by
hand from the table.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

from snakebot_ros.analysis.metrics import physics_checks
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import Genome
from snakebot_ros.gp.tree import uses
from snakebot_ros.physics.engine import PhysicsEngine
from snakebot_ros.scene import Scene, load_scene
from snakebot_ros.sim.fitness import REACHED_FITNESS
from snakebot_ros.sim.trial import TrialResult, run_trial

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec


NOT_REACHED = 'did not reach the end'
LEFT_WALL = 'bumps the left wall'
EITHER_WALL = 'bumps either wall'
CONTACTLESS_SENSING = 'contactless wall following (uses its sensors)'
CONTACTLESS_OPEN_LOOP = 'contactless, open loop (sensors unused)'
"""Not one of the paper's strategies: a bot that clears the corridor without touching it and
without using its sensors. The paper saw none; if evolution finds one, it is named, not forced
into one of the other labels."""
SHORT_OF_GOAL = 'did not reach 150'
"""Where no wall stands (the open plane, rough ground): there is no end to reach, only the
scene's 150 (its goal distance, as the scene's fitness counts it)."""
OPEN_SENSING = 'reached 150, uses its sensors'
OPEN_LOOP = 'reached 150, open loop (sensors unused)'
"""Where no wall stands, a bot that reached 150 touched no wall: what is left to say is whether
it used its sensors (the same test as the contactless labels')."""
IMPLAUSIBLE = 'physics exploit (implausible motion)'
"""Not a strategy: the trial fails :func:`~snakebot_ros.analysis.metrics.physics_checks` (the
bot was flung faster than its servos can move it, rose above the walls, or passed through one),
so its fitness measures a solver explosion, whatever its value."""
LABELS = (IMPLAUSIBLE, NOT_REACHED, LEFT_WALL, EITHER_WALL, CONTACTLESS_SENSING,
          CONTACTLESS_OPEN_LOOP, SHORT_OF_GOAL, OPEN_SENSING, OPEN_LOOP)

CONTACTLESS_MAX_EVENTS = 1
"""Most side-wall contact events (left + right onsets) a "contactless" bot may have in a trial.
One, not zero: a single graze in 20 s, such as a wave's crest brushing the second pair of walls,
which is 10 % narrower than the bot is long, is not the repeated bumping along the way that the
paper's wall-bumping strategies describe."""
LEFT_SHARE_MIN = 0.8
"""Least share of the side-wall contact events that must be on the left for "bumps the left
wall": the paper's bot "keeps close and occasionally bumps from the left side wall"; a stray
touch on the right (at most one in five) does not make it a bot that bumps either wall."""
SENSOR_USE_MIN_DROP = 10.0
"""Least fitness lost when the ``lrf`` terminal is held at 0 for a bot to count as using its
sensors. Ten points is 6.7 % of the corridor (about 32 cm of 4.83 m) and about twice the mean
chaos floor the physics study measured over its reference gaits (5.2 points,
``results/physics_convergence/``): any change of the commands, however small, moves a chaotic
trial by about that much, so a smaller drop is not evidence of sensing."""
CHAOS_MARGIN = 2.0
"""The drop must also exceed this many times the genome's own chaos floor (see
:func:`assess`): a bot that scrapes along a wall can move by 30 points under a 1e-9 change of
mass, and then even a 10-point drop is noise."""
CHAOS_MASS_FACTOR = 1.0 + 1e-9
"""Mass change of the chaos probe: the same as the physics study's chaos floor."""
@dataclass(frozen=True)
class Strategy:
    """One genome's wall contacts, sensor use and label."""

    fitness: float
    """Fitness of the intact trial."""
    ablated_fitness: float
    """Fitness of the same trial with the ``lrf`` terminal held at 0."""
    left_contacts: int
    """Contact events with the left wall (+Y) in the intact trial."""
    right_contacts: int
    """Contact events with the right wall (-Y)."""
    uses_lrf_terminal: bool
    """Whether either expression contains ``lrf`` at all (a steered gait: always, its wall
    estimator reads the range finders)."""
    reached_end: bool
    blew_up: bool
    label: str
    chaos_fitness: float | None = None
    """Fitness of the intact trial with every mass × (1 + 1e-9): what chaos alone does."""
    implausible: tuple[str, ...] = ()
    """Why the intact trial is not believable locomotion (empty: it is)."""

    @property
    def sensor_effect(self) -> float:
        """Fitness the sensors are worth: intact minus ablated (negative: they hurt)."""
        return self.fitness - self.ablated_fitness

    @property
    def chaos_floor(self) -> float:
        """How far the fitness moves under the imperceptible mass change (0 when not probed)."""
        return 0.0 if self.chaos_fitness is None else abs(self.fitness - self.chaos_fitness)

    @property
    def uses_sensors(self) -> bool:
        """Whether ablation costs at least :data:`SENSOR_USE_MIN_DROP` and more than
        :data:`CHAOS_MARGIN` times the chaos floor."""
        return uses_sensors(self.sensor_effect, self.chaos_floor)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form, with the derived figures."""
        data: dict[str, object] = asdict(self)
        data['implausible'] = list(self.implausible)
        data['sensor_effect'] = self.sensor_effect
        data['chaos_floor'] = self.chaos_floor
        data['uses_sensors'] = self.uses_sensors
        return data


def uses_sensors(sensor_effect: float, chaos_floor: float = 0.0) -> bool:
    """Whether a fitness lost by ablation is evidence of sensing (see the thresholds above)."""
    return sensor_effect >= SENSOR_USE_MIN_DROP and sensor_effect > CHAOS_MARGIN * chaos_floor


def classify(*, fitness: float, ablated_fitness: float, left_contacts: int,
             right_contacts: int, blew_up: bool = False, plausible: bool = True,
             chaos_floor: float = 0.0, walls: bool = True) -> str:
    """The strategy label of a bot, from its numbers alone.

    In order: a trial that is not believable locomotion is a "physics exploit"; a bot below 150
    (or whose physics blew up) "did not reach the end"; a bot with at most
    :data:`CONTACTLESS_MAX_EVENTS` side-wall contacts is contactless, and "uses its sensors"
    when ablation costs it at least :data:`SENSOR_USE_MIN_DROP` and more than
    :data:`CHAOS_MARGIN` × ``chaos_floor``; a bot with at least
    :data:`LEFT_SHARE_MIN` of its contacts on the left "bumps the left wall"; any other
    "bumps either wall". In a scene without ``walls`` the labels say no more than the numbers
    can: :data:`SHORT_OF_GOAL`, or 150 reached with (:data:`OPEN_SENSING`) or without
    (:data:`OPEN_LOOP`) the sensors' use.
    """
    if not plausible:
        return IMPLAUSIBLE
    if not walls:
        if blew_up or fitness < REACHED_FITNESS:
            return SHORT_OF_GOAL
        return OPEN_SENSING if uses_sensors(fitness - ablated_fitness, chaos_floor) else OPEN_LOOP
    if blew_up or fitness < REACHED_FITNESS:
        return NOT_REACHED
    side_contacts = left_contacts + right_contacts
    if side_contacts <= CONTACTLESS_MAX_EVENTS:
        if uses_sensors(fitness - ablated_fitness, chaos_floor):
            return CONTACTLESS_SENSING
        return CONTACTLESS_OPEN_LOOP
    if left_contacts >= LEFT_SHARE_MIN * side_contacts:
        return LEFT_WALL
    return EITHER_WALL


def reads_lrf(spec: ControllerSpec) -> bool:
    """Whether a controller can read its range finders at all: a genome whose expressions
    contain ``lrf`` or a wall terminal (its wall estimator reads them); a steered gait
    always."""
    if isinstance(spec, Genome):
        return bool(uses(spec.horizontal, 'lrf') or uses(spec.vertical, 'lrf')
                    or spec.uses_walls)
    return True


def sensing_fields(genome: Genome) -> dict[str, bool]:
    """What a genome's trees read of its range finders, for a report: ``uses_lrf`` (the
    ``lrf`` terminal), and, for a genome with the wall terminals option, ``uses_walls`` (a
    wall terminal, which the wall estimator makes from the same readings)."""
    fields = {'uses_lrf': bool(uses(genome.horizontal, 'lrf') or uses(genome.vertical, 'lrf'))}
    if genome.walls is not None:
        fields['uses_walls'] = genome.uses_walls
    return fields


def sensing_cell(record: dict[str, object]) -> str:
    """A report's "trees use `lrf`" cell from :func:`sensing_fields`' keys: ``yes`` or
    ``no``, and whether the trees hold a wall terminal where the genome has them."""
    cell = 'yes' if record['uses_lrf'] else 'no'
    if 'uses_walls' in record:
        cell += '; wall terminals: ' + ('yes' if record['uses_walls'] else 'no')
    return cell


def assess(genome: ControllerSpec, config: TrialConfig, *, scene: Scene | None = None,
           engine: PhysicsEngine | None = None,
           intact: TrialResult | None = None) -> tuple[Strategy, TrialResult, TrialResult]:
    """Simulate ``genome`` intact (unless ``intact`` is given), with ``lrf`` held at 0, and
    with every mass × :data:`CHAOS_MASS_FACTOR` (the chaos probe).

    Returns the strategy and the intact and ablated trial results, so that the intact trial's
    trace can be drawn without simulating it again.
    """
    if scene is None:
        scene = load_scene(config.scene, length_m=config.robot.length_m)
    if intact is None:
        intact = run_trial(genome, config, engine=engine, scene=scene)
    ablated = run_trial(genome, config, engine=engine, scene=scene, ablate_lrf=True)
    heavier = replace(config, robot=replace(config.robot,
                                            mass_kg=config.robot.mass_kg * CHAOS_MASS_FACTOR))
    probe = run_trial(genome, heavier, engine=engine, scene=scene)
    left, right = intact.wall_contacts.get('left', 0), intact.wall_contacts.get('right', 0)
    reasons: list[str] = []
    if intact.trace is not None and len(intact.trace.time_s):
        reasons = physics_checks(intact.trace, scene, period_s=config.period_s)['reasons']
    label = classify(fitness=intact.fitness, ablated_fitness=ablated.fitness,
                     left_contacts=left, right_contacts=right, blew_up=intact.blew_up,
                     plausible=not reasons, chaos_floor=abs(intact.fitness - probe.fitness),
                     walls=bool(scene.boxes))
    strategy = Strategy(fitness=intact.fitness, ablated_fitness=ablated.fitness,
                        left_contacts=left, right_contacts=right,
                        uses_lrf_terminal=reads_lrf(genome),
                        reached_end=intact.reached_end, blew_up=intact.blew_up, label=label,
                        chaos_fitness=probe.fitness, implausible=tuple(reasons))
    return strategy, intact, ablated
