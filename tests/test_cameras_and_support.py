"""Gravity and support surfaces for the cameras real datasets have: steep, low, high, tilted."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scene3d.errors import InputError
from scene3d.geometry import PlaneParams, analyse_scene, estimate_gravity, extract_planes, scene_cloud
from scene3d.io.catalog import load_objects
from scene3d.io.folder import write_scene_folder
from scene3d.library import soda_can
from scene3d.pipeline import CompositeParams
from scene3d.scene import Scene

from scenes import NYU, camera_pose, look_down_at, support_frame
from tests_support import composite_on, run_cli

DESK = ((-0.8, 0.5, 0.0), (0.8, 1.5, 0.75))  # 1.6 m x 1.0 m, 0.75 m high
LOW_TABLE = ((-0.5, 1.2, 0.0), (0.5, 1.9, 0.5))


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.mark.parametrize("pitch_deg", [72.0, 80.0])
def test_a_desk_seen_steeply_from_above_is_the_support(pitch_deg: float) -> None:
    # the desk fills the view: its normal is 72-80 degrees from the camera's up axis
    scene, gravity = support_frame(look_down_at((0.0, 1.0, 0.75), 0.7, pitch_deg), [DESK])
    geometry = analyse_scene(scene)
    assert geometry.gravity.source == "planes"
    assert angle_deg(geometry.gravity.down, gravity) < 1.0
    (desk,) = geometry.targets
    assert desk.kind == "elevated" and desk.camera_height_m == pytest.approx(0.7, abs=0.01)
    assert all(s.kind != "floor" for s in geometry.surfaces)


def test_a_camera_at_cart_height_puts_objects_on_the_cart_top_not_the_floor(renderer) -> None:
    # 0.91 m above the floor, looking at a 0.5 m table: the floor is well under a metre down
    scene, gravity = support_frame(camera_pose((0.0, 0.2, 0.91), 25.0), [LOW_TABLE])
    geometry = analyse_scene(scene)
    assert angle_deg(geometry.gravity.down, gravity) < 1.0
    floors = [s for s in geometry.surfaces if s.kind == "floor"]
    assert floors and all(s.camera_height_m == pytest.approx(0.91, abs=0.02) for s in floors)
    assert [round(s.height_above_floor_m, 2) for s in geometry.targets] == [0.5]
    composite = composite_on(scene, geometry, [soda_can(0)], 3, np.random.default_rng(0), renderer)
    for placement in composite.placements:
        assert geometry.targets[placement.surface_index].height_above_floor_m == pytest.approx(0.5, abs=0.02)


def test_a_camera_high_up_finds_the_floor_and_the_table() -> None:
    side_table = ((1.0, 0.8, 0.0), (1.8, 1.5, 0.5))
    scene, gravity = support_frame(camera_pose((0.3, -0.8, 2.5), 45.0), [side_table, DESK])
    geometry = analyse_scene(scene)
    assert angle_deg(geometry.gravity.down, gravity) < 1.0
    assert {s.kind for s in geometry.surfaces} == {"floor", "elevated"}
    heights = sorted(round(s.height_above_floor_m, 2) for s in geometry.targets)
    assert heights == [0.5, 0.75]


@pytest.mark.parametrize("tilt_deg", [2.0, 3.0])
def test_a_known_gravity_a_few_degrees_off_is_refined_on_the_floor(tilt_deg: float) -> None:
    scene, gravity = support_frame(
        camera_pose((0.0, -0.5, 1.5), 30.0), [DESK], tilt_known_gravity_deg=tilt_deg
    )
    assert angle_deg(scene.gravity, gravity) == pytest.approx(tilt_deg, abs=0.01)
    geometry = analyse_scene(scene)
    assert geometry.gravity.source == "known, refined on the level planes"
    assert angle_deg(geometry.gravity.down, gravity) < 0.5
    np.testing.assert_allclose(geometry.gravity.given_down, scene.gravity)
    (desk,) = geometry.targets
    assert desk.height_above_floor_m == pytest.approx(0.75, abs=0.01)


def test_a_known_gravity_far_off_the_planes_is_kept_as_given() -> None:
    scene, _ = support_frame(camera_pose((0.0, -0.5, 1.5), 30.0), [DESK], tilt_known_gravity_deg=10.0)
    geometry = analyse_scene(scene)
    assert geometry.gravity.source == "known (the level planes disagree)"
    np.testing.assert_allclose(geometry.gravity.down, scene.gravity)


def test_looking_up_at_a_wall_is_not_a_floor_seen_from_above() -> None:
    wall = ((-3.0, 3.0, 0.0), (3.0, 3.1, 2.6))
    scene, _ = support_frame(camera_pose((0.0, 0.3, 1.4), -10.0), [wall])
    planes = extract_planes(scene_cloud(scene))
    assert planes  # the wall is a plane ...
    assert estimate_gravity(scene, planes).source == "camera-prior"  # ... but 2.7 m off: not a desk below


def test_without_any_level_plane_the_error_names_gravity_and_the_fix() -> None:
    depth = np.full((480, 640), 3.0, np.float32)
    depth[:, 320:] = 4.0  # two walls facing the camera, too far off to be a desk below it
    scene = Scene("walls", np.zeros((480, 640, 3), np.uint8), depth, NYU)
    with pytest.raises(InputError) as error:
        analyse_scene(scene)
    assert "gravity could not be estimated" in error.value.reason
    assert "give 'gravity'" in error.value.reason


def test_objects_stand_only_within_the_plane_range_and_large_enough_to_see(renderer) -> None:
    # a floor reaching far beyond the 3.5 m planes are fitted in, seen from a standing camera
    scene, _ = support_frame(camera_pose((0.0, -0.5, 1.6), 12.0), [])
    geometry = analyse_scene(scene)
    params = CompositeParams()
    composite = composite_on(
        scene, geometry, [soda_can(0)], 8, np.random.default_rng(2), renderer, params=params
    )
    assert composite.placements
    for placement in composite.placements:
        depth = placement.pose[2, 3]
        assert depth <= params.placement.max_depth_m
        size_m = max(placement.height_m, 2 * placement.footprint_radius_m)
        assert np.sqrt(NYU.fx * NYU.fy) * size_m / depth >= params.placement.min_projected_px
    assert composite.placement_refusals  # candidates were drawn beyond the range and refused
    assert set(composite.placement_refusals) <= {"farther than 3.5 m", "smaller than 16 px"}


def test_a_tiny_minimum_size_and_a_long_range_allow_far_objects(renderer) -> None:
    scene, _ = support_frame(camera_pose((0.0, -0.5, 1.6), 12.0), [])
    geometry = analyse_scene(scene, PlaneParams())
    from dataclasses import replace

    params = CompositeParams()
    params = replace(params, placement=replace(params.placement, max_depth_m=20.0, min_projected_px=1.0))
    composite = composite_on(
        scene, geometry, [soda_can(0)], 8, np.random.default_rng(2), renderer, params=params
    )
    assert max(p.pose[2, 3] for p in composite.placements) > 3.5


@pytest.mark.slow
@pytest.mark.parametrize("camera", ["steep-desk", "cart-height"])
def test_planes_and_place_from_the_command_line_stand_objects_on_the_furniture(
    capsys, tmp_path, camera: str
) -> None:
    """A scene folder without gravity: ``planes`` finds gravity within 1 degree and the furniture
    as the one placement target; ``place`` stands every object's base on it (within 1 cm)."""
    if camera == "steep-desk":
        scene, gravity = support_frame(look_down_at((0.0, 1.0, 0.75), 0.7, 80.0), [DESK])
    else:
        scene, gravity = support_frame(camera_pose((0.0, 0.2, 0.91), 25.0), [LOW_TABLE])
    write_scene_folder(scene, tmp_path / camera)
    code, _, err = run_cli(
        capsys, "planes", "--scene", str(tmp_path / camera), "--out", str(tmp_path / "planes")
    )
    assert code == 0, err
    summary = json.loads((tmp_path / "planes" / "planes.json").read_text())
    assert angle_deg(np.array(summary["gravity"]["down"]), gravity) < 1.0
    (target,) = [s for s in summary["surfaces"] if s["placement_target"]]
    assert target["kind"] == "elevated"
    if camera == "cart-height":
        assert target["height_above_floor_m"] == pytest.approx(0.5, abs=0.02)
    out = tmp_path / "out"
    args = ["place", "--scene", str(tmp_path / camera), "--per-image", "3", "--no-compare", "--out", str(out)]
    code, _, err = run_cli(capsys, *args)
    assert code == 0, err
    annotations = json.loads((out / "coco.json").read_text())["annotations"]
    assert annotations
    normal, offset = np.array(target["normal"]), target["offset_m"]
    for annotation in annotations:  # the lowest point of each object lies on the furniture
        (asset,) = load_objects([annotation["asset"]])
        rotation, translation = (
            np.reshape(annotation["pose"]["R"], (3, 3)),
            np.array(annotation["pose"]["t_m"]),
        )
        heights = (asset.mesh.vertices @ rotation.T + translation) @ normal + offset
        assert abs(heights.min()) < 0.01
