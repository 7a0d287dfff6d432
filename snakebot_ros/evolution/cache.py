"""The fitness cache of a run: a trial's score kept under what the trial depends on (SPEC 10).

Trials are deterministic, so two genomes whose trials are the same trial have the same fitness,
and only one of them needs simulating. What a trial depends on:

- a genome whose trees read ``lrf`` or a wall terminal (directly, or through ``adf``) senses:
  its commands depend on the readings (and, for the wall terminals, on the IMU and on the
  estimator's settings its ``controller.walls`` records), hence on its LRF alleles and on its
  trees as functions of them. It is keyed exactly, by
  :func:`~snakebot_ros.evolution.operators.genome_key` (the alleles as hex floats, the trees'
  texts and that option);
- a genome that cannot sense is a fixed command table: ``time`` and ``segment_id`` give its 28
  clipped commands of every period before the trial, and the fast loop never casts a ray for
  it. It is keyed by a digest of that table (bit for bit, as :class:`~snakebot_ros.gp.evaluate.
  GaitProgram` gives it to the controller) and of the rest of what the controller does with it
  (the rate limit) and how the trial is scored (the genome's recorded options): its sensor
  alleles and the texts of its trees do not enter. ``(* 1 time)`` and ``time``, or two genomes
  that differ only in an LRF allele, share one trial;
- a steered gait (SPEC 10) always senses (its estimator reads the walls every period): it is
  keyed exactly, by its file's content without fitness and provenance (floats as their
  shortest exact text), so two steered gaits share a trial only when every number, the
  mounting, the estimator and the reading are the same.

A key is only valid for one trial configuration: the cache holds one table per configuration
(the open plane of incremental evolution's first stage, the corridor after it), and none
between generations in robust mode with fresh worlds, whose trials change every generation.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING

from snakebot_ros.config import TrialConfig
from snakebot_ros.evolution.operators import genome_key
from snakebot_ros.genome import Genome
from snakebot_ros.gp.evaluate import GaitProgram

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

TrialKey = Hashable
"""What one trial of a genome depends on, within one trial configuration."""


def exact_key(spec: ControllerSpec) -> TrialKey:
    """A controller's exact identity, its fitness and provenance left out: a genome's alleles,
    trees and options, a steered gait's file content."""
    if isinstance(spec, Genome):
        return ('genome', genome_key(spec), _options(spec))
    data = spec.to_dict()
    data.pop('fitness', None)
    data.pop('provenance', None)
    return ('steered', json.dumps(data, sort_keys=True, allow_nan=False))


def behaviour_key(genome: ControllerSpec, trial: TrialConfig) -> TrialKey:
    """The cache key of ``genome`` in trials of ``trial``: its command table's digest when it
    cannot sense, its exact identity when it can (a steered gait always can; see the
    module's docstring)."""
    if not isinstance(genome, Genome):
        return exact_key(genome)
    robot = trial.robot
    program = GaitProgram(genome.horizontal, genome.vertical, n_joints=robot.n_joints,
                          period_ns=trial.period_ns, periods=trial.periods,
                          limit_rad=robot.joint_limit_rad, time_unit=genome.time_unit)
    tables = program.command_tables()
    if tables is None:
        return ('exact', genome_key(genome), _options(genome))
    digest = hashlib.sha256()
    for table in tables:
        digest.update(table.tobytes())
    return ('table', digest.hexdigest(), _options(genome))


def _options(genome: Genome) -> str:
    """Everything a genome records besides its alleles and trees that changes its trial: its
    command rate limit and the controller options of its file (``time`` is in the table)."""
    rate = '' if genome.max_rate_deg_s is None else float(genome.max_rate_deg_s).hex()
    if genome.walls is None:
        return repr((rate, genome.time_unit, genome.fitness_reading))
    return repr((rate, genome.time_unit, genome.fitness_reading, genome.walls))


class FitnessCache:
    """The fitness of every trial a run has scored, per trial configuration.

    :meth:`keys` gives the genomes' keys (each genome's key is worked out once: a genome seen
    again, as a parent or a copy, is looked up by its exact identity); :meth:`table` is the
    fitness known per key, which the run fills as its trials come back.
    """

    def __init__(self) -> None:
        self._tables: dict[TrialConfig, dict[TrialKey, float]] = {}
        self._keys: dict[tuple[TrialConfig, TrialKey], TrialKey] = {}

    def keys(self, genomes: Sequence[ControllerSpec], trial: TrialConfig) -> list[TrialKey]:
        """The keys of ``genomes`` in trials of ``trial``."""
        keys = []
        for genome in genomes:
            exact = (trial, exact_key(genome))
            key = self._keys.get(exact)
            if key is None:
                key = self._keys[exact] = behaviour_key(genome, trial)
            keys.append(key)
        return keys

    def table(self, trial: TrialConfig) -> dict[TrialKey, float]:
        """The fitness known per key for trials of ``trial`` (a live view, to be filled)."""
        return self._tables.setdefault(trial, {})

    def __len__(self) -> int:
        return sum(len(table) for table in self._tables.values())
