"""``analyze --levers``: what each lever of a steered gait does, with the feedback held."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from snakebot_ros.analysis.levers import MIN_TURN_DEG, lever_gait, levers_used, one_push, verdict
from snakebot_ros.config import PhysicsConfig, TrialConfig
from snakebot_ros.sim.controllers.steered import SteeredController, load_steered
from snakebot_ros.sim.trial import run_controller, run_trial
from tests.analyze_support import analyze, refused
from tests.conftest import GENOMES, assert_drawn

STEERED = GENOMES / 'steered.json'
SHORT = TrialConfig(scene='open', periods=40, physics=PhysicsConfig(engine='mujoco'))


def test_a_controller_run_as_made_is_the_trial_of_its_file() -> None:
    gait = load_steered(STEERED)
    config = dataclasses.replace(SHORT, scene='corridor')
    made = run_controller(SteeredController(gait, config), config, full_trace=False)
    assert made.fitness == run_trial(gait, config, full_trace=False).fitness


def test_a_feedback_held_at_0_is_the_gait_without_feedback() -> None:
    # With both gains 0 the feedback is tanh(0) = 0 in every period: the same commands.
    gait = load_steered(STEERED)
    still = dataclasses.replace(gait, gains={'k_e': 0.0, 'k_psi': 0.0})
    held = run_controller(SteeredController(gait, SHORT, held_feedback=0.0), SHORT)
    plain = run_trial(still, SHORT)
    assert held.trace is not None and plain.trace is not None
    assert (held.trace.commands == plain.trace.commands).all()
    # Held at +1, the arc lever bends every joint by its value more than at 0.
    pushed = run_controller(SteeredController(lever_gait(gait, 'arc', 0.05), SHORT,
                                              held_feedback=1.0), SHORT)
    assert pushed.trace is not None
    assert not (pushed.trace.commands == plain.trace.commands).all()
    with pytest.raises(ValueError, match='held feedback'):
        SteeredController(gait, SHORT, held_feedback=1.5)


def test_a_push_reports_heading_and_speed() -> None:
    gait = lever_gait(load_steered(STEERED), 'arc', 0.05)
    left, rest = one_push(gait, SHORT, 1.0), one_push(gait, SHORT, 0.0)
    assert rest['speed_cm_s'] > 5 and not rest['blew_up']
    assert left['heading_deg'] != rest['heading_deg']


def _world(minus: float, plus: float, blew_up: bool = False) -> dict:
    return {'turn_minus_deg': minus, 'turn_plus_deg': plus, 'blew_up': blew_up}


def test_a_lever_steers_only_if_its_pushes_turn_opposite_ways_alike_everywhere() -> None:
    assert verdict([_world(-20, 15), _world(-5, 30)]) == (True, 'steers: u = +1 turns it left')
    assert verdict([_world(12, -8), _world(3, -40)]) == (True, 'steers: u = +1 turns it right')
    spins = verdict([_world(-20, 15), _world(60, 80)])  # one world turns left either way
    assert spins == (False, 'its pushes turn the body opposite ways in 1 of 2 worlds')
    small = MIN_TURN_DEG / 2
    assert not verdict([_world(-20, 15), _world(-small, small)])[0]
    assert verdict([_world(-20, 15), _world(20, -15)]) == (
        False, 'u = +1 turns it left in some worlds and right in others')
    assert verdict([_world(-20, 15, blew_up=True)]) == (False, 'a push blew up')


def test_the_levers_measured_are_the_gait_s_own_unless_named() -> None:
    gait = load_steered(STEERED)
    own = levers_used(gait, {})
    assert own and all(value != 0 for value in own.values())
    assert set(own) <= {'taper', 'arc', 'lift_taper', 'phase'}
    assert levers_used(gait, {'arc': 0.03}) == {'arc': 0.03}


def test_the_command_line_writes_the_table_figure_and_numbers(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'levers'
    argv = ['--levers', str(STEERED), '--lever', 'arc=0.05', '--engines', 'mujoco',
            '--worlds', '1', '--duration', '1.2', '--workers', '1', '--out', str(out)]
    code, printed, err = analyze(argv, capsys)
    assert code == 0, err
    record = json.loads((out / 'levers.json').read_text(encoding='utf-8'))
    assert list(record['levers']) == ['arc'] and record['seeds'] == [0]
    worlds = record['worlds']['mujoco']['arc']
    assert [w['world'] for w in worlds] == ['nominal', 0]
    assert '| `arc` (0.05) |' in printed
    assert_drawn(out / 'levers.png')
    # Run again, the earlier analysis is replaced, as every analysis folder's is.
    assert analyze(argv, capsys)[0] == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith('.')) == [
        'analysis.json', 'levers.json', 'levers.md', 'levers.png']


@pytest.mark.parametrize('extra, words', [
    (['--lever', 'tail=0.1'], ('--lever tail=0.1', 'arc')),
    (['--lever', 'arc=x'], ('--lever arc=x', 'not a number')),
    (['--lever', 'arc=0.9'], ('--lever arc=0.9', '[-0.4, 0.4]')),
    (['--engine', 'mujoco'], ('--engine', '--engines')),
])
def test_bad_lever_options_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       extra: list[str], words: tuple[str, ...]) -> None:
    refused(['--levers', str(STEERED), *extra, '--out', str(tmp_path / 'x')], capsys, *words)


def test_a_genome_has_no_levers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    refused(['--levers', str(GENOMES / 'sidewinder.json'), '--out', str(tmp_path / 'x')],
            capsys, 'sidewinder.json', 'GP genome')


def test_a_lever_option_alone_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    refused(['--genome', str(STEERED), '--lever', 'arc=0.1'], capsys, '--lever goes with '
            '--levers')
