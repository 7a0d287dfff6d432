"""One Markdown page per trial or experiment, linking its figures and tables.

The pages are built from the summaries that :mod:`snakebot_ros.analysis.pipeline` writes, so a
page never says anything the JSON next to it does not hold. Links are relative: the folder can
be moved or committed as it is.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from snakebot_ros.analysis.metrics import MAX_COM_HEIGHT_M, MAX_COM_SPEED_M_S
from snakebot_ros.analysis.strategies import (CHAOS_MARGIN, CONTACTLESS_MAX_EVENTS,
                                              CONTACTLESS_OPEN_LOOP,
                                              CONTACTLESS_SENSING, EITHER_WALL, IMPLAUSIBLE,
                                              LEFT_SHARE_MIN, LEFT_WALL, NOT_REACHED,
                                              OPEN_LOOP, OPEN_SENSING, SENSOR_USE_MIN_DROP,
                                              SHORT_OF_GOAL)


def _number(value: Any, digits: int = 2) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(_number(cell) for cell in row) + ' |' for row in rows]
    return lines


def thresholds_section(walls: bool = True) -> list[str]:
    """How the labels are decided, with the thresholds' values: those of a scene with walls,
    or (``walls`` False) of one without."""
    implausible = (f'0. the centre of mass faster than {MAX_COM_SPEED_M_S:g} m/s over a period, '
                   f'higher than {MAX_COM_HEIGHT_M:g} m'
                   + (", or a segment beyond a wall's outer face" if walls else '')
                   + f': **{IMPLAUSIBLE}** (not a strategy: the fitness measures a solver '
                   'explosion);')
    sensing = (f'holding the `lrf` terminal at 0 costs at least {SENSOR_USE_MIN_DROP:g} fitness '
               f'points and more than {CHAOS_MARGIN:g} times the chaos floor')
    chaos = ('Sensor use is the fitness of the trial minus the fitness of the same trial '
             'with the `lrf` terminal held at 0; the chaos floor is how far the fitness moves '
             'when every mass is changed by one part in a billion, which no controller can '
             'notice.')
    if not walls:
        return ['### How strategies are labelled (a scene without walls)', '', implausible,
                f'1. fitness below 150 (or physics blown up): **{SHORT_OF_GOAL}**;',
                f'2. otherwise **{OPEN_SENSING}** when {sensing}, else **{OPEN_LOOP}**.', '',
                "With no wall to touch or follow, the paper's wall strategies do not apply. "
                + chaos, '']
    return [
        '### How strategies are labelled',
        '',
        implausible,
        f'1. fitness below 150 (or physics blown up): **{NOT_REACHED}**;',
        f'2. at most {CONTACTLESS_MAX_EVENTS} side-wall contact event(s): contactless; '
        f'**{CONTACTLESS_SENSING}** when holding the `lrf` terminal at 0 costs at least '
        f'{SENSOR_USE_MIN_DROP:g} fitness points and more than {CHAOS_MARGIN:g} times the '
        f"chaos floor, otherwise **{CONTACTLESS_OPEN_LOOP}** (not one of the paper's "
        'strategies);',
        f'3. at least {LEFT_SHARE_MIN:.0%} of the side-wall contact events on the left: '
        f'**{LEFT_WALL}**;',
        f'4. otherwise: **{EITHER_WALL}**.',
        '',
        'A contact event is a control period in which a wall side gets touched after not being '
        'touched. Sensor use is the fitness of the trial minus the fitness of the same trial '
        'with the `lrf` terminal held at 0; the chaos floor is how far the fitness moves when '
        'every mass is changed by one part in a billion, which no controller can notice.',
        '',
    ]


def _figure(summary: dict[str, Any], name: str, caption: str, prefix: str = '') -> list[str]:
    file = summary.get('figures', {}).get(name)
    if not file:
        return []
    return [f'![{caption}]({prefix}{file})', '', f'*{caption}*', '']


def trial_report(summary: dict[str, Any], *, title: str = '') -> str:
    """The page of one trial."""
    lines = [f'# {title or "Trial analysis"}', '', f'Source: {summary.get("origin", "")}', '']
    if 'engine' in summary:
        world = summary.get('world', 'nominal')
        lines += [f'Trial: scene {summary.get("scene")} on engine {summary["engine"]}, '
                  + ('the nominal world' if world == 'nominal' else 'a perturbed or damaged '
                     'world (summary.json: world)') + '.', '']
    for note in summary.get('notes', []):
        lines.append(f'> **Note:** {note}')
        lines.append('')
    by_side = summary.get('wall_contacts_by_side', {})
    walls = summary.get('walls', True)
    rows: list[list[Any]] = [
        [f'fitness (150 = {summary.get("goal", "end of the corridor in 20 s")})',
         summary.get('fitness')],
        *([['fitness reading', summary['fitness_reading']],
           ['fitness by displacement / by path', f'{summary.get("fitness_displacement"):.2f} / '
            f'{summary.get("fitness_path"):.2f}']] if 'fitness_path' in summary else []),
        ['distance (cm)', summary.get('distance_cm')],
        *([['path length (cm)', summary['path_cm']]] if 'path_cm' in summary else []),
        [summary.get('reached_label', 'reached end'), summary.get('reached_end')],
        ['periods (40 ms)', summary.get('periods')],
        ['complete trial', summary.get('complete')],
        *([['wall contact events left / right / back',
            f'{by_side.get("left")} / {by_side.get("right")} / {by_side.get("back")}']]
          if walls else []),
        ['lateral drift (cm, + is left)', summary.get('lateral_drift_cm')],
        ['fastest centre of mass (m/s)', summary.get('physics', {}).get('max_com_speed_m_s')],
        ['highest centre of mass (m)', summary.get('physics', {}).get('max_com_height_m')],
        ['believable locomotion', summary.get('physics', {}).get('plausible')],
    ]
    use = summary.get('sensor_use')
    steered = (summary.get('genome') or {}).get('kind') == 'steered'
    if use:
        rows += [['fitness with the range finders blinded' if steered else
                  'fitness with lrf held at 0', use.get('ablated_fitness')],
                 ['sensor use (fitness lost without lrf)', use.get('sensor_effect')],
                 ['chaos floor (fitness moved by masses x (1 + 1e-9))', use.get('chaos_floor')],
                 ['the wall estimator reads the range finders' if steered else
                  'expressions use the lrf terminal', use.get('uses_lrf_terminal')],
                 ['uses its sensors (thresholds below)', use.get('uses_sensors')],
                 ['strategy', summary.get('strategy')]]
    elif 'sensor_use' in summary:
        rows.append(['sensor use', 'not measured (no genome)'])
    if 'replayed_fitness' in summary:
        rows.append(['fitness when the genome is replayed', summary['replayed_fitness']])
    lines += ['## Summary', '', *_table(['', 'value'], rows), '']
    genome = summary.get('genome')
    if genome and steered:
        lrf = genome['lrf']
        lines += ['## Steered gait', '',
                  f'LRF: orientation {lrf["orientation_deg"]:g}°, range {lrf["range_cm"]:g} cm,'
                  f' read {lrf["sampling"].replace("_", " ")}; IMU of segment '
                  f'{genome["imu"]["segment"]}.', '', '```',
                  *(f'{name}: {json.dumps(genome[name])}'
                    for name in ('gait', 'estimator', 'feedback', 'levers')), '```', '']
    elif genome:
        lrf = genome['lrf']
        lines += ['## Genome', '',
                  f'LRF: orientation {lrf["orientation_deg"]:g}°, range {lrf["range_cm"]:g} cm,'
                  f' threshold {lrf["threshold_deg"]:g}°; {genome["size"]} tree nodes.', '',
                  '```', f'horizontal: {genome["horizontal"]}',
                  f'vertical:   {genome["vertical"]}', '```', '']
    lines += ['## Figures', '',
              'Instants marked (circles on the time axes, poses in the trajectory): '
              + ', '.join(f'{t:.2f} s' for t in summary.get('instants_s', [])), '']
    lines += _figure(summary, 'trajectory', 'Top view: centre of mass and body poses '
                     '(paper Fig. 7a/b)')
    lines += _figure(summary, 'snapshots', 'Rendered snapshots at the four instants '
                     '(paper Fig. 7a)')
    lines += _figure(summary, 'lrf', 'Readings of LRF #1, #7 and #13 (paper Fig. 7c)')
    lines += _figure(summary, 'angles', 'Horizontal angles and per-cycle peaks of segments '
                     '#1, #7 and #13 (paper Fig. 7d/e)')
    lines += _figure(summary, 'gif', 'The whole trial, animated')
    peaks = summary.get('horizontal_peaks', {})
    if peaks:
        lines += ['### Per-cycle peaks of the horizontal angles', '',
                  *_table(['segment', 'joint', 'cycles', 'mean peak (deg)'],
                          [[f'#{s}', p['joint'], p['cycles'], p['mean_peak_deg']]
                           for s, p in peaks.items()]), '']
    if use:
        lines += thresholds_section(walls)
    lines += ['Numbers: `summary.json` in this folder.', '']
    return '\n'.join(lines)


def next_steps_section(steps: Sequence[str]) -> list[str]:
    """The experiment's ``next_steps``, as a section (none without steps)."""
    return ['## What to try next', '', *(f'- {step}' for step in steps), ''] if steps else []


def experiment_report(summary: dict[str, Any], *,
                      best_summary: dict[str, Any] | None = None) -> str:
    """The page of an experiment (or a single run)."""
    lines = ['# Experiment analysis', '', f'Source: {summary.get("origin", "")}', '',
             f'**{summary["successes"]} of {summary["runs"]} runs** reached '
             f'{summary.get("goal", "the end of the corridor")} (rule: '
             f'{summary["success_rule"]}); '
             f'{summary["plausible_successes"]} of them by believable locomotion.', '']
    unfinished = summary.get('unfinished') or []
    if unfinished:
        lines += [f'{len(unfinished)} of these runs {"has" if len(unfinished) == 1 else "have"} '
                  f'not finished ({", ".join(unfinished)}): '
                  f'{"its" if len(unfinished) == 1 else "their"} rows give the best so far.', '']
    if summary.get('trials'):
        lines += [f'Trials replayed as the runs made them: {", ".join(summary["trials"])}.', '']
    if summary.get('trial_periods') is not None:
        lines += [f'> **Note:** strategies were judged on shortened trials of '
                  f'{summary["trial_periods"]} periods.', '']
    for note in summary.get('notes', []):
        lines += [f'> **Note:** {note}', '']
    lines += ['## Fitness convergence (paper Fig. 5)', '',
              f'![best fitness per generation]({summary["figures"]["convergence"]})', '']
    lines += ['## Strategies of the best-of-run bots', '']
    walls = summary.get('walls', True)
    rows = [[row['run'], row.get('seed'), row['best_fitness'], row['reached'],
             row.get('replayed_fitness'),
             *((row.get('left_contacts'), row.get('right_contacts')) if walls else ()),
             row.get('ablated_fitness'), row.get('sensor_effect'), row.get('chaos_floor'),
             row.get('label')] for row in summary['per_run']]
    lines += _table(['run', 'seed', 'best fitness', 'reached', 'replayed',
                     *(('left', 'right') if walls else ()), 'lrf at 0', 'sensor use',
                     'chaos floor', 'strategy'], rows)
    lines += ['', 'Counts: ' + (', '.join(f'{label}: {count}' for label, count in
                                          summary['strategies'].items()) or 'none'),
              '', 'Table as CSV: [strategies.csv](strategies.csv).', '']
    lines += thresholds_section(walls)
    if best_summary is not None:
        best = summary.get('best', {})
        lines += [f'## The best genome ({best.get("run")}, fitness '
                  f'{_number(best.get("fitness"))}, {best.get("strategy")})', '',
                  'Full page: [best/report.md](best/report.md).', '']
        lines += _figure(best_summary, 'trajectory', 'Top view (paper Fig. 7a/b)', 'best/')
        lines += _figure(best_summary, 'snapshots', 'Rendered snapshots (paper Fig. 7a)',
                         'best/')
        lines += _figure(best_summary, 'lrf', 'LRF readings (paper Fig. 7c)', 'best/')
        lines += _figure(best_summary, 'angles', 'Horizontal angles and peaks (paper Fig. '
                         '7d/e)', 'best/')
        lines += _figure(best_summary, 'gif', 'The whole trial, animated', 'best/')
    lines += next_steps_section(summary.get('next_steps', []))
    lines += ['Numbers: `summary.json` in this folder.', '']
    return '\n'.join(lines)
