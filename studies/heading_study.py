"""The heading study: where the same open-loop gaits go on each engine, over perturbed worlds,
and whether ODE's world-aligned friction box is what holds a heading.

ODE's ``dContactApprox1`` bounds the two friction forces of a ground contact independently
along world X and Y: a friction box, which resists sliding along its diagonals sqrt(2) x more
than along its axes. Our corridor runs along world X and the body starts along world Y, on the
box's axes. If the box is what keeps a sidewinder on its heading, turning the box by 45 degrees
(``OdeSettings.friction_yaw_deg``; exactly the same physics as turning the corridor and the
body by -45 degrees in an unturned box, ``tests/test_ode_engine.py``) should spread the
headings and cost corridor fitness.

For every gait (the shipped sidewinder, the reference waves of the convergence studies and
the committed CMA-ES corridor bests) and every engine variant (PyBullet, MuJoCo, ODE, ODE with
the box turned by 45 degrees), one trial in the nominal world and one in each of ``--worlds``
worlds of the default perturbation set, in ``open_x`` (the open plane) and in the corridor.
Per gait and variant it records the heading of the centre of mass's displacement on the plane
(degrees from +X) and the corridor fitness; it prints and writes one table (the circular spread
of the headings over the worlds, the corridor's median and the share of worlds reaching 150,
per variant over the gaits) and one figure. Run:

    .venv/bin/python studies/heading_study.py --out results/heading_study

It writes ``headings.csv``, ``heading.md`` and ``heading.png`` there.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from snakebot_ros.analysis.validation import (Job, Row, reference_genomes, run_jobs,
                                              study_parser, write_csv, write_text)
from snakebot_ros.config import OdeSettings, PhysicsConfig, TrialConfig
from snakebot_ros.genome import Genome, load_genome
from snakebot_ros.perturb import load_perturbation_set, world_seeds

REPO = Path(__file__).resolve().parents[1]
VARIANTS: dict[str, PhysicsConfig] = {
    'pybullet': PhysicsConfig(engine='pybullet'),
    'mujoco': PhysicsConfig(engine='mujoco'),
    'ode': PhysicsConfig(engine='ode'),
    'ode, box turned 45 deg': PhysicsConfig(
        engine='ode', ode=dataclasses.replace(OdeSettings(), friction_yaw_deg=45.0)),
}
COMMITTED = ['genomes/sidewinder.json',
             *(f'results/baselines/corridor_7844/seed_{s}/best.json' for s in range(3)),
             'results/baselines/corridor_rate60_model4_4000/best.json']
SEED = 0
"""World seeds ``SEED * 1000 + i``."""
SCENES = ('open_x', 'corridor')
MEASURE = ('fitness', 'blew_up', 'heading_deg', ('distance_cm', 'displacement_cm'))


def gaits() -> dict[str, Genome]:
    """The open-loop gaits of the study, by name."""
    found = {f'wave {name}': genome for name, genome in reference_genomes().items()
             if name != 'sensing'}
    for path in COMMITTED:
        if (REPO / path).is_file():
            found[path] = load_genome(REPO / path)
    return found


def trial_config(variant: str, scene: str, world_index: int) -> tuple[int, TrialConfig]:
    """The world seed (-1: the nominal world) and the trial of one variant in ``scene``
    in world ``world_index`` of the default perturbation set (-1: the nominal world)."""
    config = TrialConfig(scene=scene, physics=VARIANTS[variant])
    if world_index < 0:
        return -1, config
    seed = world_seeds(SEED, world_index + 1)[world_index]
    return seed, dataclasses.replace(config, world=load_perturbation_set().draw(seed,
                                                                                config.robot))


def jobs(worlds: int) -> list[Job]:
    """Every gait in every variant and scene, in the nominal world and ``worlds`` perturbed
    ones: the heading and the fitness."""
    found = []
    for gait, genome in gaits().items():
        for variant in VARIANTS:
            for scene in SCENES:
                for world_index in range(-1, worlds):
                    seed, config = trial_config(variant, scene, world_index)
                    found.append(Job(genome, config, labels={
                        'gait': gait, 'variant': variant, 'scene': scene, 'world_seed': seed},
                        measure=MEASURE, full_trace=False))
    return found


def circular_spread_deg(angles_deg: np.ndarray) -> float:
    """Circular standard deviation of headings, degrees (NaNs left out)."""
    vector = np.exp(1j * np.radians(angles_deg[np.isfinite(angles_deg)])).mean()
    return float(np.degrees(np.sqrt(-2 * np.log(max(abs(vector), 1e-12)))))


def report(rows: list[Row], worlds: int, out: Path) -> None:
    """Write ``headings.csv``, ``heading.md`` and ``heading.png`` in ``out`` and print the
    table."""
    names = list(dict.fromkeys(r['gait'] for r in rows))
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / 'headings.csv')

    def pick(gait: str, variant: str, scene: str, key: str) -> np.ndarray:
        return np.array([float(r[key]) for r in rows
                         if r['gait'] == gait and r['variant'] == variant
                         and r['scene'] == scene and int(r['world_seed']) >= 0])

    lines = [f'{len(names)} open-loop gaits, each in the nominal world and {worlds} worlds '
             f'of the default perturbation set (seeds {SEED * 1000}...), per engine variant.',
             '',
             '| variant | heading spread over worlds, open plane (median over gaits, deg) '
             '| gaits whose spread < 15 deg | corridor fitness, median over gaits of the '
             'median over worlds | corridor worlds reaching 150 | nominal corridor fitness, '
             'best gait |',
             '| --- | --- | --- | --- | --- | --- |']
    spreads: dict[str, list[float]] = {}
    for variant in VARIANTS:
        spreads[variant] = [circular_spread_deg(pick(g, variant, 'open_x', 'heading_deg'))
                            for g in names]
        medians = [float(np.median(pick(g, variant, 'corridor', 'fitness'))) for g in names]
        reached = np.concatenate([pick(g, variant, 'corridor', 'fitness') for g in names])
        nominal = max(float(r['fitness']) for r in rows
                      if r['variant'] == variant and r['scene'] == 'corridor'
                      and int(r['world_seed']) < 0)
        lines.append(f'| {variant} | {np.median(spreads[variant]):.1f} | '
                     f'{sum(s < 15 for s in spreads[variant])} of {len(names)} | '
                     f'{np.median(medians):.1f} | {int((reached >= 150).sum())} of '
                     f'{len(reached)} | {nominal:.1f} |')
    write_text(lines, out / 'heading.md')

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    rng = np.random.default_rng(0)
    for x, variant in enumerate(VARIANTS):
        for k, gait in enumerate(names):
            headings = pick(gait, variant, 'open_x', 'heading_deg')
            offset = 0.6 * (k / max(len(names) - 1, 1) - 0.5)
            ax1.scatter(np.full(len(headings), x + offset), headings, s=8,
                        color=plt.cm.tab20(k % 20))
        fitness = np.concatenate([pick(g, variant, 'corridor', 'fitness') for g in names])
        ax2.scatter(x + rng.uniform(-0.25, 0.25, len(fitness)), fitness, s=6, alpha=0.6)
        ax2.plot([x - 0.3, x + 0.3], [np.median(fitness)] * 2, color='black')
    for ax in (ax1, ax2):
        ax.set_xticks(range(len(VARIANTS)), list(VARIANTS), fontsize=8)
        ax.grid(alpha=0.3)
    ax1.set_ylabel('heading on the open plane, degrees from +X')
    ax1.set_title('Headings over perturbed worlds (one colour per gait)', fontsize=9)
    ax2.axhline(150, color='green', ls='--', lw=1)
    ax2.set_ylabel('corridor fitness')
    ax2.set_title('Corridor fitness over the same worlds (line: median)', fontsize=9)
    fig.tight_layout()
    fig.savefig(out / 'heading.png', dpi=110)
    plt.close(fig)
    print(f'wrote {out}/headings.csv, heading.md and heading.png')


def main(argv: Sequence[str] | None = None) -> None:
    """Run the study and write its table and figure."""
    parser = study_parser(__doc__.split('\n\n')[0], out='results/heading_study')
    parser.add_argument('--worlds', type=int, default=8)
    args = parser.parse_args(argv)
    report(run_jobs(jobs(args.worlds), workers=args.workers), args.worlds, args.out)


if __name__ == '__main__':
    main()
