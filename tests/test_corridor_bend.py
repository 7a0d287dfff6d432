"""The corridor's bend as a perturbed quantity: scenes bent by a factor, and the worlds that
draw it."""
from __future__ import annotations

import dataclasses

import pytest

from snakebot_ros.config import TrialConfig, WorldVariation
from snakebot_ros.perturb import (load_perturbation_set, world_from_dict, world_to_dict)
from snakebot_ros.scene import load_scene, with_bend_scale, with_width_scale
from snakebot_ros.sim.world import SimWorld
from snakebot_ros.sensing.lrf import LrfMounting
from tests.conftest import ROBOT


def _centres(scene) -> list[float]:
    return [(right + left) / 2 for _, _, right, left in scene.corridor]


def _widths(scene) -> list[float]:
    return [left - right for _, _, right, left in scene.corridor]


@pytest.mark.parametrize('scale', [-1.0, 0.0, 2.0])
def test_a_bent_corridor_moves_every_pair_across_and_keeps_its_widths(scale: float) -> None:
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    bent = with_bend_scale(scene, scale)
    assert _centres(bent) == pytest.approx([scale * c for c in _centres(scene)], abs=1e-12)
    assert _widths(bent) == pytest.approx(_widths(scene), abs=1e-12)
    assert max(_centres(scene)) > 0.25  # the paper's corridor bends left, by 0.405 L at its end
    for k, (_, _, right, left) in enumerate(bent.corridor):
        left_box, right_box = bent.boxes[2 * k], bent.boxes[2 * k + 1]
        assert left_box.centre_m[1] - left_box.half_extents_m[1] == pytest.approx(left)
        assert right_box.centre_m[1] + right_box.half_extents_m[1] == pytest.approx(right)
    back = next(box for box in bent.boxes if box.side == 'back')
    (_, y, _), (_, half, _) = back.centre_m, back.half_extents_m
    low, high = y - half, y + half
    assert low < min(right for *_, right, _ in bent.corridor)
    assert high > max(left for *_, left in bent.corridor)


def test_a_scale_of_one_is_the_scene_itself() -> None:
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    assert with_bend_scale(scene, 1.0) is scene


def test_the_world_builds_the_bent_corridor_its_variation_names() -> None:
    config = TrialConfig(periods=1, world=WorldVariation(corridor_bend_scale=-1.0))
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    world = SimWorld(config, LrfMounting(0.0, 0.69), scene)
    try:
        assert _centres(world.scene) == pytest.approx([-c for c in _centres(scene)])
    finally:
        world.close()


def test_only_the_corridors_set_draws_a_bend_and_only_a_bend_is_written() -> None:
    # Worlds of the older sets draw and write what they always did; a drawn bend is written,
    # and reads back to the same world.
    for name in ('default', 'model', 'imu'):
        world = load_perturbation_set(name).draw(7)
        assert world.corridor_bend_scale == 1.0
        assert 'corridor_bend_scale' not in world_to_dict(world)
    bends = [load_perturbation_set('corridors').draw(seed) for seed in range(40)]
    scales = [world.corridor_bend_scale for world in bends]
    assert all(-2.0 <= s <= 2.0 for s in scales) and min(scales) < 0 < max(scales)
    assert all(0.97 <= world.corridor_width_scale <= 1.03 for world in bends)
    assert all(0.9 <= world.passage_width_scale <= 1.1 for world in bends)
    assert 'passage_width_scale' in world_to_dict(bends[0])
    assert 'passage_width_scale' not in world_to_dict(load_perturbation_set('default').draw(7))
    record = world_to_dict(bends[0])
    assert record['corridor_bend_scale'] == scales[0]
    assert world_from_dict(record, source='test') == bends[0]
    assert dataclasses.replace(bends[0], corridor_bend_scale=1.0) != bends[0]


def test_the_passage_narrows_after_the_start_pair_and_the_world_builds_it() -> None:
    # The start pair keeps its width (the body lies across it); every later pair scales.
    scene = load_scene('corridor', length_m=ROBOT.length_m)
    narrow = with_width_scale(scene, 0.9, from_pair=1)
    assert _widths(narrow)[0] == pytest.approx(_widths(scene)[0])
    assert _widths(narrow)[1:] == pytest.approx([0.9 * w for w in _widths(scene)[1:]])
    assert _centres(narrow) == pytest.approx(_centres(scene))
    config = TrialConfig(periods=1, world=WorldVariation(passage_width_scale=0.9,
                                                         corridor_bend_scale=0.0))
    world = SimWorld(config, LrfMounting(0.0, 0.69), scene)
    try:
        assert _widths(world.scene) == pytest.approx(_widths(narrow))
        assert _centres(world.scene) == pytest.approx([0.0] * len(scene.corridor))
    finally:
        world.close()
