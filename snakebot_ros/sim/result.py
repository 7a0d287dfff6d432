"""What a trial gives back: its score, how it went, and (offline) its trace."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from snakebot_ros.config import WorldVariation
from snakebot_ros.perturb import world_to_dict
from snakebot_ros.scene import SIDES

if TYPE_CHECKING:
    from snakebot_ros.sim.trial import Trace


@dataclass
class TrialResult:
    """Outcome of one trial, scored by both fitness readings (SPEC 5 and 10)."""

    fitness: float
    """The score by the trial's ``fitness_reading``: one of the two below."""
    distance_cm: float
    """Displacement of the centre of mass (along +X, or planar on the open plane). cm."""
    reached_end: bool
    """The displacement reached the goal (150 by the displacement reading), whatever the
    trial's reading."""
    wall_contacts: dict[str, int]
    """Contact events per side: periods in which a side is touched after not being touched."""
    periods: int
    """Control periods simulated."""
    duration_s: float = 0.0
    """Simulated time. Seconds."""
    blew_up: bool = False
    blow_up_reason: str = ''
    scene: str = ''
    engine: str = ''
    """Physics engine that ran the trial."""
    world: WorldVariation = field(default_factory=WorldVariation)
    """How the trial's world differed from the nominal one."""
    fitness_displacement: float = 0.0
    """150 × displacement / goal distance (SPEC 5); 0 for a blow-up."""
    fitness_path: float = 0.0
    """150 × planar length of the centre of mass's path / goal distance (SPEC 10); 0 for a
    blow-up."""
    path_cm: float = 0.0
    """Planar length of the centre of mass's path, sampled once a control period; 0 for a
    blow-up. cm."""
    fitness_reading: str = 'displacement'
    """Which reading ``fitness`` is: ``displacement`` or ``path``."""
    trace: Trace | None = field(default=None, repr=False)

    @property
    def speed_cm_s(self) -> float:
        """Mean speed over the periods run. cm/s."""
        return self.distance_cm / max(self.duration_s, 1e-9)

    def summary(self) -> dict[str, object]:
        """JSON-ready summary (what ``evaluate --json`` prints)."""
        return {
            'fitness': round(self.fitness, 6),
            'fitness_reading': self.fitness_reading,
            'fitness_displacement': round(self.fitness_displacement, 6),
            'fitness_path': round(self.fitness_path, 6),
            'distance_cm': round(self.distance_cm, 4),
            'path_cm': round(self.path_cm, 4),
            'reached_end': self.reached_end,
            'wall_contacts': sum(self.wall_contacts.get(s, 0) for s in ('left', 'right')),
            'wall_contacts_by_side': dict(self.wall_contacts),
            'speed_cm_s': round(self.speed_cm_s, 4),
            'periods': self.periods,
            'blew_up': self.blew_up,
            'blow_up_reason': self.blow_up_reason,
            'scene': self.scene,
            'engine': self.engine,
            **({} if self.world.nominal else {'world': world_to_dict(self.world)}),
        }


def readings_text(fitness_reading: str, fitness_displacement: float, fitness_path: float,
                  digits: int = 2) -> str:
    """Both readings for a person, the scoring one first: ``123.40 (path; displacement
    45.60)``."""
    own, other_name, other = ((fitness_path, 'displacement', fitness_displacement)
                              if fitness_reading == 'path'
                              else (fitness_displacement, 'path', fitness_path))
    return f'{own:.{digits}f} ({fitness_reading}; {other_name} {other:.{digits}f})'


def contact_events(contacts: np.ndarray) -> dict[str, int]:
    """Count, per side, the periods in which that side's walls get touched anew."""
    touched = np.asarray(contacts.any(axis=1))  # (K, sides)
    before = np.vstack([np.zeros((1, touched.shape[1]), dtype=bool), touched[:-1]])
    onsets = (touched & ~before).sum(axis=0)
    return {side: int(onsets[j]) for j, side in enumerate(SIDES)}
