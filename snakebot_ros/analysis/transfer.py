"""The transfer report of one genome: will it survive the step from one exact simulated world
to a real body?

Rows, for each engine: the nominal world; N perturbed worlds of a perturbation set (median,
10th percentile, share reaching 150); the nominal world with the ``lrf`` terminal held at 0 (how
much the gait relies on its sensors); optionally the first perturbed world through the ROS nodes
in real time with latency and lost messages. Each row gets a one-line verdict, the whole a
verdict on *robust success* (SPEC 8: median over at least 8 worlds of the default set >= 150,
and >= 150 on the other engine), a strip plot of the distributions, ``transfer.json`` and
``transfer.md``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from snakebot_ros.analysis.ros_trial import RosConditions, realtime_trial
from snakebot_ros.config import ENGINES, TrialConfig
from snakebot_ros.evolution.executors import Executor
from snakebot_ros.files import write_json, write_text
from snakebot_ros.perturb import PerturbationSet, world_seeds
from snakebot_ros.scene import load_scene
from snakebot_ros.sim.fitness import REACHED_FITNESS
from snakebot_ros.sim.robust import ROBUST_SUCCESS_WORLDS, robust_score
from snakebot_ros.sim.trial import run_trial

if TYPE_CHECKING:
    from snakebot_ros.sim.controllers.base import ControllerSpec

ENGINE_COLOURS = {'pybullet': 'tab:blue', 'mujoco': 'tab:orange', 'ode': 'tab:purple'}
"""One colour per engine in the figure."""
DEFAULT_ROS = RosConditions()
"""The live loop's default latency and losses."""
KEEP_SHARE = 0.8
"""A perturbed median keeping this share of the nominal fitness counts as transferring."""


def _verdict_perturbed(nominal: float, median: float, p10: float) -> str:
    if nominal < 10.0:
        return f'barely moves in the nominal world ({nominal:.1f}): nothing to transfer'
    share = median / nominal
    word = 'transfers' if share >= KEEP_SHARE else 'fragile'
    return f'{word}: the median keeps {100 * share:.0f} % of nominal (10th percentile ' \
           f'{100 * p10 / nominal:.0f} %)'


def _verdict_ablated(nominal: float, ablated: float) -> str:
    cost = nominal - ablated
    if cost >= 10.0:
        return f'uses its sensors: blind, it loses {cost:.1f} points'
    # + 0.0: no change reads +0.0, not -0.0.
    return f'open loop in effect: blind, it changes by {round(-cost, 1) + 0.0:+.1f} points'


def _verdict_ros(offline: float, live: float) -> str:
    if offline < 10.0:
        return f'{live:.1f} through ROS against {offline:.1f} offline in the same world'
    share = live / offline
    word = 'survives the live loop' if abs(share - 1.0) <= 0.2 else 'changed by the live loop'
    return f'{word}: {100 * share:.0f} % of the offline trial in the same world'


def goal_text(config: TrialConfig) -> tuple[str, bool]:
    """What fitness 150 stands for in ``config``'s scene by its reading, with the trial's
    length (``end of the corridor in 20 s``, ``7 L of planar displacement in 20 s``), and
    whether that is the end of a corridor."""
    scene = load_scene(config.scene, length_m=config.robot.length_m)
    words, _ = scene.goal_words(config.robot.length_m, config.fitness_reading)
    return f'{words} in {config.duration_s:g} s', words == 'end of the corridor'


def _verdict_nominal(nominal: float, goal: str, corridor_end: bool) -> str:
    if corridor_end:
        return ('reaches the end' if nominal >= REACHED_FITNESS else
                f'does not reach the end ({nominal:.1f} of 150)')
    return (f'reaches 150 ({goal})' if nominal >= REACHED_FITNESS else
            f'does not reach 150 ({nominal:.1f}; 150 = {goal})')


def transfer_report(genome: ControllerSpec, config: TrialConfig, perturbations: PerturbationSet,
                    *, worlds: int, seed: int, executor: Executor, out: Path,
                    ros_genome_path: Path | None = None,
                    ros: RosConditions = DEFAULT_ROS,
                    engines: Sequence[str] = ENGINES) -> dict[str, Any]:
    """Score ``genome`` as described above, on ``engines`` (those that can run here: every
    one, or all but PyBullet on a Python it has no wheel for); write the report into ``out``.
    With ``ros_genome_path`` (the genome's file), also through ``sim_node`` + ``controller``
    in real time, in the first perturbed world with ``ros``'s latency and losses, against the
    offline trial in that world (which lockstep reproduces exactly)."""
    out.mkdir(parents=True, exist_ok=True)
    goal, corridor_end = goal_text(config)
    rows: list[dict[str, Any]] = []
    scores: dict[str, Any] = {}
    for engine in engines:
        trial = dataclasses.replace(config, physics=dataclasses.replace(config.physics,
                                                                        engine=engine))
        nominal = executor.map([genome], trial)[0].fitness
        score = robust_score(genome, trial, perturbations, world_seeds(seed, worlds), executor)
        ablated = run_trial(genome, trial, ablate_lrf=True, full_trace=False).fitness
        scores[engine] = {'nominal': nominal, 'perturbed': score.to_dict(), 'ablated': ablated}
        if ros_genome_path is not None:
            seed0 = world_seeds(seed, 1)[0]
            offline = score.fitness[0]
            live = realtime_trial(ros_genome_path, engine=engine, scene=config.scene,
                                  duration_s=config.duration_s, world_seed=seed0,
                                  perturbation_set=(perturbations.source if Path(
                                      perturbations.source).is_file() else perturbations.name),
                                  conditions=ros)
            scores[engine]['ros_realtime'] = {'world': seed0, 'fitness': live['fitness'],
                                              'offline_fitness': offline,
                                              'latency_ms': ros.latency_ms,
                                              'drop_rate': ros.drop_rate}
        rows += [
            {'engine': engine, 'row': 'nominal', 'fitness': [nominal],
             'verdict': _verdict_nominal(nominal, goal, corridor_end)},
            {'engine': engine, 'row': f'perturbed ({worlds} worlds, {perturbations.name})',
             'fitness': list(score.fitness), 'median': score.median, 'p10': score.p10,
             'reached_share': score.reached_share,
             'verdict': _verdict_perturbed(nominal, score.median, score.p10)},
            {'engine': engine, 'row': 'lrf held at 0', 'fitness': [ablated],
             'verdict': _verdict_ablated(nominal, ablated)},
        ]
        if ros_genome_path is not None:
            live_fitness = float(scores[engine]['ros_realtime']['fitness'])
            offline = float(scores[engine]['ros_realtime']['offline_fitness'])
            rows.append({'engine': engine,
                         'row': f'ROS real time ({ros.latency_ms:g} ms, '
                                f'{100 * ros.drop_rate:g} % lost)',
                         'fitness': [live_fitness],
                         'verdict': _verdict_ros(offline, live_fitness)})
    evolved = str((genome.provenance or {}).get('engine', config.physics.engine))
    others = [engine for engine in engines if engine != evolved]
    other = ' and '.join(others) or 'another engine (none runs here)'
    median = scores[evolved]['perturbed']['median'] if evolved in scores else 0.0
    robust = bool(worlds >= ROBUST_SUCCESS_WORLDS and median >= REACHED_FITNESS and others
                  and all(scores[engine]['nominal'] >= REACHED_FITNESS for engine in others))
    summary = {'genome_fitness': genome.fitness, 'scene': config.scene, 'goal': goal,
               'fitness_reading': config.fitness_reading, 'evolved_engine': evolved,
               'worlds': worlds, 'seed': seed, 'perturbation_set': perturbations.name,
               'engines': scores, 'robust_success': robust, 'rows': rows,
               'robust_success_rule': f'median over >= {ROBUST_SUCCESS_WORLDS} worlds of the '
                                      f'{evolved} engine >= 150 and >= 150 on {other}'}
    write_json(out / 'transfer.json', summary)
    _save(transfer_figure(rows, goal=goal, fitness_reading=config.fitness_reading),
          out / 'transfer.png')
    write_text(out / 'transfer.md', _markdown(summary))
    return summary


def transfer_figure(rows: list[dict[str, Any]], *, goal: str,
                    fitness_reading: str = 'displacement') -> Any:
    """The strip plot of the rows (a matplotlib ``Figure``, not yet saved): one colour per
    engine, the median as a bar, and the line of 150 saying what it stands for (``goal``)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(rows) + 1.8))
    rng = np.random.default_rng(0)  # jitter only, for legibility
    named: set[str] = set()
    for y, row in enumerate(rows):
        values = np.asarray(row['fitness'], dtype=float)
        jitter = rng.uniform(-0.15, 0.15, len(values)) if len(values) > 1 else np.zeros(1)
        engine = row['engine']
        ax.scatter(values, y + jitter, s=18, color=ENGINE_COLOURS.get(engine, 'tab:gray'),
                   alpha=0.8, label=None if engine in named else engine)
        named.add(engine)
        if 'median' in row:
            ax.plot([row['median']] * 2, [y - 0.3, y + 0.3], color='black', lw=2)
    ax.axvline(REACHED_FITNESS, color='black', ls='--', lw=1,
               label=f'{REACHED_FITNESS:g}: {goal}')
    ax.set_yticks(range(len(rows)), [f'{r["engine"]}: {r["row"]}' for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel(f'fitness (by {fitness_reading})')
    ax.grid(alpha=0.3, axis='x')
    ax.legend(loc='lower right', fontsize=8)
    ax.set_title('Transfer: nominal, perturbed (median bar) and blind')
    fig.tight_layout()
    return fig


def _save(figure: Any, path: Path) -> None:
    import matplotlib.pyplot as plt
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _markdown(summary: dict[str, Any]) -> str:
    lines = ['# Transfer report', '',
             f'Scene {summary["scene"]} (150 = {summary["goal"]}; fitness by '
             f'{summary["fitness_reading"]}), evolved on {summary["evolved_engine"]}, recorded '
             f'fitness {summary["genome_fitness"]}; {summary["worlds"]} worlds of the '
             f'{summary["perturbation_set"]!r} set, seed {summary["seed"]}.', '',
             '| engine | row | median | 10th pct. | reached 150 | verdict |',
             '| --- | --- | --- | --- | --- | --- |']
    for row in summary['rows']:
        values = row['fitness']
        median = row.get('median', values[0])
        p10 = row.get('p10', values[0])
        share = row.get('reached_share', float(values[0] >= REACHED_FITNESS))
        lines.append(f'| {row["engine"]} | {row["row"]} | {median:.2f} | {p10:.2f} | '
                     f'{100 * share:.0f} % | {row["verdict"]} |')
    lines += ['', f'**Robust success: {"yes" if summary["robust_success"] else "no"}** '
              f'({summary["robust_success_rule"]}).', '', '![transfer](transfer.png)', '']
    return '\n'.join(lines)
