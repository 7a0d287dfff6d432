"""The model-validation studies (``studies/*.py``) and their one worker
(:mod:`snakebot_ros.analysis.validation`): every study's trial gives the row its CSV holds,
measured as a trial measures it, and the studies write their tables from short trials."""
from __future__ import annotations

import csv
import dataclasses
import importlib.util
import math
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from snakebot_ros.analysis import validation
from snakebot_ros.analysis.validation import Job, run_job, run_jobs
from snakebot_ros.config import TrialConfig
from snakebot_ros.genome import load_genome
from snakebot_ros.gp.tree import to_sexpr
from snakebot_ros.sim.trial import run_trial

REPO = Path(__file__).resolve().parents[1]
SIDEWINDER = REPO / 'genomes' / 'sidewinder.json'
SHORT = 25
"""Periods of a short trial (1 s)."""


def load_study(name: str) -> ModuleType:
    """``studies/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f'study_{name}', REPO / 'studies' / f'{name}.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def short(job: Job, periods: int = SHORT) -> Job:
    """``job`` with a trial of ``periods`` control periods."""
    return dataclasses.replace(job, config=dataclasses.replace(job.config, periods=periods))


# The columns of each study's trial rows, as its committed CSV has them (before the columns
# its table adds: ``setting`` and ``abs_error``).
COLUMNS = {
    'physics_convergence': ['gait', 'scene', 'solver', 'substeps', 'iterations', 'fitness',
                            'seconds', 'max_period_speed_deg_s', 'blew_up'],
    'mujoco_convergence': ['gait', 'scene', 'integrator', 'timestep_ms', 'iterations', 'fitness',
                           'seconds', 'max_period_speed_deg_s', 'blew_up'],
    'ode_convergence': ['gait', 'scene', 'solver', 'actuator', 'timestep_ms', 'iterations',
                        'soft_stops', 'fitness', 'cpu_seconds', 'max_period_speed_deg_s',
                        'max_angle_deg', 'blew_up'],
    'engine_calibration': ['gait', 'scene', 'engine', 'fitness', 'distance_cm', 'heading_deg',
                           'wall_contacts', 'blew_up'],
    'engine_speed_sweep': ['amplitude_rad', 'omega_rad_s', 'phase_rad', 'peak_speed_deg_s',
                           'engine', 'distance_cm', 'blew_up'],
    'heading_study': ['gait', 'variant', 'scene', 'world_seed', 'fitness', 'blew_up',
                      'heading_deg', 'distance_cm'],
    'model_sensitivity': ['genome', 'variant', 'fitness'],
    'engine_heading': ['genome', 'variant', 'fitness', 'heading_deg', 'joint_angles'],
}


def _study_jobs(name: str, module: ModuleType) -> list[Job]:
    if name == 'engine_speed_sweep':
        return module.jobs([(0.4, 4.0, 0.6)], 60.0)
    if name == 'heading_study':
        return module.jobs(1)
    if name == 'model_sensitivity':
        return module.jobs([str(SIDEWINDER)], 'open')
    if name == 'engine_heading':
        return module.jobs([SIDEWINDER], 'open_x')
    return module.jobs()


@pytest.mark.parametrize('name', sorted(COLUMNS))
def test_each_study_worker_runs_one_short_job(name: str) -> None:
    # Each study's last job: its last setting, engine, variant or perturbed world.
    job = short(_study_jobs(name, load_study(name))[-1])
    row = run_job(job)
    assert list(row) == COLUMNS[name]
    # The worker's trial is the job's: the same score as the trial run directly (the
    # worker's engine, reused from earlier tests, changes nothing).
    direct = run_trial(job.genome, job.config, full_trace=job.full_trace)
    key = 'fitness' if 'fitness' in row else 'distance_cm'
    assert row[key] == getattr(direct, key)
    assert all(row[key] == value for key, value in job.labels.items())


def test_reference_gaits_are_the_waves_they_are_named_after() -> None:
    genomes = validation.reference_genomes()
    assert len(genomes) == 9 and 'sensing' in genomes
    assert (to_sexpr(genomes['-0.5/3.0/0.5'].horizontal)
            == '(* -0.3 (cos (+ (* 3.0 time) (* 0.5 segment_id))))')
    assert (to_sexpr(genomes['-0.5/3.0/0.5'].vertical)
            == '(* 0.5 (sin (+ (* 3.0 time) (* 0.5 segment_id))))')
    assert genomes['+0.4/4.0/0.6'].lrf == validation.REFERENCE_LRF
    assert 'lrf' in to_sexpr(genomes['sensing'].horizontal)
    assert validation.wave(-0.2, 0.2, 2.0, 0.6, max_rate_deg_s=60.0).max_rate_deg_s == 60.0
    assert validation.wave(-0.2, 0.2, 2.0, 0.6).max_rate_deg_s is None


def test_quantities_are_the_trials_own_numbers() -> None:
    genome = load_genome(SIDEWINDER)
    config = TrialConfig(scene='corridor', periods=50)
    row = run_job(Job(genome, config, labels={'what': 'sidewinder'},
                      measure=tuple(q for q in validation.QUANTITIES if q != 'displacement_cm')
                      + (('planar_cm', 'displacement_cm'),)))
    result = run_trial(genome, config)
    trace = result.trace
    assert trace is not None
    assert list(row)[:2] == ['what', 'fitness'] and list(row)[-1] == 'planar_cm'
    assert row['fitness'] == result.fitness and row['distance_cm'] == result.distance_cm
    assert row['blew_up'] is False and row['seconds'] > 0
    shift = trace.com[-1, :2] - trace.com[0, :2]
    assert row['heading_deg'] == math.degrees(math.atan2(shift[1], shift[0]))
    assert row['planar_cm'] == pytest.approx(100 * math.hypot(*shift))
    assert row['wall_contacts'] == (result.wall_contacts.get('left', 0)
                                    + result.wall_contacts.get('right', 0))
    assert np.array_equal(row['joint_angles'], trace.joint_angles)
    steps = np.abs(np.diff(trace.joint_angles, axis=0)).max()
    assert row['max_period_speed_deg_s'] == pytest.approx(math.degrees(steps / 0.04))
    largest = math.degrees(float(np.abs(trace.joint_angles).max()))
    assert row['max_angle_deg'] == largest and 0 < largest <= 55 * 1.05  # the stops: 55 deg
    with pytest.raises(ValueError, match='unknown quantity'):
        Job(genome, config, measure=('speed',))


def test_a_blown_up_trial_has_no_heading() -> None:
    # MuJoCo's explicit Euler at 4 ms blows the corridor trial up at once.
    mujoco = load_study('mujoco_convergence')
    job = next(j for j in mujoco.jobs([('euler', 4, 20)]) if j.labels['scene'] == 'corridor')
    row = run_job(dataclasses.replace(job, measure=('fitness', 'blew_up', 'heading_deg',
                                                    'max_period_speed_deg_s')))
    assert row['blew_up'] is True and row['fitness'] == 0.0
    assert math.isnan(row['heading_deg']) and row['max_period_speed_deg_s'] == 0.0


def test_the_chaos_floor_moves_only_the_masses() -> None:
    physics = load_study('physics_convergence')
    reference = physics.trial_config('open', physics.REFERENCE)
    chaos = physics.trial_config('open', physics.CHAOS)
    assert chaos.robot.mass_kg == reference.robot.mass_kg * (1 + 1e-9)
    assert dataclasses.replace(chaos, robot=reference.robot) == reference
    assert reference.physics.solver == 'dantzig' and reference.physics.substeps == 80
    ode = load_study('ode_convergence')
    soft = ode.trial_config('corridor', ('step', 'universal', 8, 20, True))
    assert soft.physics.engine == 'ode' and soft.physics.ode.timestep_s == 0.008
    assert (soft.physics.ode.stop_erp, soft.physics.ode.stop_cfm) == (0.2, 1e-5)


def test_one_and_two_workers_give_the_same_rows_in_order() -> None:
    jobs = [short(job, 10) for job in load_study('engine_calibration').jobs()[:4]]
    one = run_jobs(jobs, workers=1, progress=None)
    two = run_jobs(jobs, workers=2, progress=None)
    assert [r['engine'] for r in two] == ['pybullet', 'mujoco', 'ode', 'pybullet']
    assert one == two


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def test_speed_sweep_runs_end_to_end(tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    sweep = load_study('engine_speed_sweep')
    sweep.main(['--amplitudes', '0.2', '--omegas', '2', '--workers', '1', '--out',
                str(tmp_path)])
    rows = _rows(tmp_path / 'sweep.csv')
    assert list(rows[0]) == COLUMNS['engine_speed_sweep']
    assert [r['engine'] for r in rows] == ['pybullet', 'mujoco', 'ode']
    # A slow wave (23 deg/s) crawls on both engines, about as far (within 0.5 to 2 x).
    ratio = float(rows[1]['distance_cm']) / float(rows[0]['distance_cm'])
    assert 0.5 < ratio < 2.0
    assert f'{ratio:>8.2f}' in capsys.readouterr().out
    assert (tmp_path / 'sweep.png').stat().st_size > 0


def test_model_sensitivity_and_engine_heading_tables(tmp_path: Path) -> None:
    load_study('model_sensitivity').main([str(SIDEWINDER), '--workers', '1',
                                          '--out', str(tmp_path / 's')])
    table = (tmp_path / 's' / 'sensitivity.md').read_text(encoding='utf-8').splitlines()
    assert table[0] == 'Fitness on the open scene (`studies/model_sensitivity.py`).'
    cells = table[4].split(' | ')
    # The shipped sidewinder: 103.65 on PyBullet's open plane, 108.4 on MuJoCo's (README).
    assert cells[1:3] == ['103.7', '108.4'] and len(cells) == 8
    with open(tmp_path / 's' / 'sensitivity.csv', newline='') as fh:
        assert next(csv.reader(fh))[1:3] == ['pybullet', 'mujoco']
    load_study('engine_heading').main([str(SIDEWINDER), '--workers', '1',
                                       '--out', str(tmp_path / 'h')])
    heading = (tmp_path / 'h' / 'heading.md').read_text(encoding='utf-8').splitlines()
    assert heading[0] == 'Nominal trials in `open_x`; fitness (heading, degrees from +X).'
    assert heading[4].startswith(f'| `{SIDEWINDER}` | ') and heading[4].count('|') == 8


@pytest.mark.parametrize('name', ['physics_convergence', 'mujoco_convergence', 'ode_convergence'])
def test_convergence_tables_from_short_trials(name: str, tmp_path: Path) -> None:
    study = load_study(name)
    settings = [study.REFERENCE, study.CHAOS, study.SETTINGS[0]]
    jobs = [short(job) for job in study.jobs(settings)
            if job.labels['gait'] == '+0.5/4.0/0.6' and job.labels['scene'] == 'open']
    rows = run_jobs(jobs, workers=1, progress=None)
    if name == 'ode_convergence':
        random = [short(job) for job in study.random_jobs(settings[2:], count=1)]
        study.report(rows, run_jobs(random, workers=1, progress=None), tmp_path, settings,
                     random_count=1)
        assert len(_rows(tmp_path / 'stability.csv')) == 1
    else:
        study.report(rows, tmp_path, settings)
    written = _rows(tmp_path / 'convergence.csv')
    assert len(written) == 3 and written[0]['abs_error'] == '0.0'
    assert (tmp_path / 'convergence.png').stat().st_size > 0
    if name == 'physics_convergence':
        # --from-csv reads the rows back with their types.
        assert study.read_rows(tmp_path / 'convergence.csv') == rows
    else:
        summary = (tmp_path / 'summary.txt').read_text(encoding='utf-8').splitlines()
        assert len(summary) == 1 + 3 + 1 + (name == 'ode_convergence')
        # The reference agrees with itself; the row shows zero errors.
        assert summary[1].split()[1:3] == ['0.00', '0.00']


def test_calibration_and_heading_study_tables_from_short_trials(tmp_path: Path) -> None:
    calibration = load_study('engine_calibration')
    jobs = [short(job) for job in calibration.jobs() if job.labels['gait'] == 'sidewinder.json']
    calibration.report(run_jobs(jobs, workers=1, progress=None), tmp_path / 'c')
    summary = (tmp_path / 'c' / 'summary.txt').read_text(encoding='utf-8').splitlines()
    assert [line.split()[:2] for line in summary[1:3]] == [['sidewinder.json', 'open'],
                                                            ['sidewinder.json', 'corridor']]
    assert len(_rows(tmp_path / 'c' / 'calibration.csv')) == 6
    heading = load_study('heading_study')
    jobs = [short(job) for job in heading.jobs(1) if job.labels['gait'] == 'wave +0.5/4.0/0.6']
    assert len(jobs) == 4 * 2 * 2
    heading.report(run_jobs(jobs, workers=1, progress=None), 1, tmp_path / 'h')
    table = (tmp_path / 'h' / 'heading.md').read_text(encoding='utf-8').splitlines()
    assert table[0].startswith('1 open-loop gaits, each in the nominal world and 1 worlds')
    assert [line.split(' | ')[0] for line in table[4:]] == [f'| {v}' for v in heading.VARIANTS]
    assert (tmp_path / 'h' / 'heading.png').stat().st_size > 0


def test_progress_is_a_bar_on_a_terminal_and_a_line_a_tenth_in_a_log() -> None:
    import io

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for stream in (io.StringIO(), Terminal()):
        meter = validation._Progress(20, stream)
        for _ in range(20):
            meter.step()
        meter.close()
        text = stream.getvalue()
        if isinstance(stream, Terminal):
            assert '20/20' in text and '\x1b[' in text  # rich's bar, drawn in place
        else:
            lines = text.splitlines()
            assert len(lines) == 10 and lines[-1].startswith('20/20 trials')
            assert '\x1b[' not in text
