"""Gravity and support surfaces on frames of known geometry and on a real table-top frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from scene3d.geometry import (
    PlaneParams,
    analyse_scene,
    estimate_gravity,
    extract_planes,
    placement_surfaces,
    scene_cloud,
    support_surfaces,
)
from scene3d.point_cloud import pixel_normals, scene_points

from scenes import room_frame


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.mark.parametrize(("pitch", "roll", "noise"), [(30, 0, False), (40, 8, True), (20, -5, True)])
def test_planes_and_gravity_match_the_truth(pitch: float, roll: float, noise: bool) -> None:
    scene, truth = room_frame(pitch, roll, noise=noise, hole_fraction=0.05 if noise else 0.0)
    geometry = analyse_scene(scene)
    assert geometry.gravity.source == "planes"
    assert angle_deg(geometry.gravity.down, truth.gravity) < 1.0
    heights = sorted(s.camera_height_m for s in geometry.surfaces)
    # the camera is 1.4 m above the floor and 0.65 m above the table top
    assert heights[0] == pytest.approx(1.4 - 0.75, abs=0.01)
    assert heights[-1] == pytest.approx(1.4, abs=0.01)
    for surface in geometry.surfaces:
        normal, _ = truth.planes["table" if surface.camera_height_m < 1.0 else "floor"]
        assert angle_deg(surface.normal, normal) < 1.0


def test_known_gravity_is_used_as_given() -> None:
    scene, truth = room_frame(35, 3, known_gravity=True)
    gravity = estimate_gravity(scene, extract_planes(scene_cloud(scene)))
    assert gravity.source == "known"
    assert gravity.confidence == 1.0
    np.testing.assert_allclose(gravity.down, truth.gravity)


def test_furniture_is_preferred_to_the_floor() -> None:
    scene, _ = room_frame(30)
    geometry = analyse_scene(scene)
    assert len(geometry.surfaces) >= 2
    assert [round(s.camera_height_m, 2) for s in geometry.targets] == [0.65]


def test_surface_mask_and_polygon_agree_with_the_table() -> None:
    scene, truth = room_frame(30)
    geometry = analyse_scene(scene)
    (table,) = geometry.targets
    points, usable = scene_points(scene)
    world = (
        points @ np.linalg.inv(truth.camera_from_world)[:3, :3].T
        + np.linalg.inv(truth.camera_from_world)[:3, 3]
    )
    on_top = usable & (np.abs(world[..., 2] - 0.75) < 0.002) & (np.abs(world[..., 1] - 1.4) < 0.4)
    # the mask is the table top; the only extra pixels are the top centimetre of the
    # front face, which lies within the 1 cm sensor tolerance of the plane
    iou = (table.mask & on_top).sum() / (table.mask | on_top).sum()
    assert iou > 0.95
    extra = table.mask & ~on_top
    assert np.all(np.abs(world[extra][:, 2] - 0.75) < 0.0105)
    # the table top is 1.1 m x 0.8 m; its visible polygon covers most of it
    assert 0.8 < table.area_m2 <= 0.88 + 0.02


def test_extraction_is_deterministic() -> None:
    scene, _ = room_frame(30, noise=True, hole_fraction=0.1)
    first, second = extract_planes(scene_cloud(scene)), extract_planes(scene_cloud(scene))
    assert [(p.normal.tolist(), p.offset_m) for p in first] == [
        (p.normal.tolist(), p.offset_m) for p in second
    ]


def test_pixel_normals_of_a_tilted_plane() -> None:
    scene, truth = room_frame(30)
    points, usable = scene_points(scene)
    normals = pixel_normals(points, usable)
    floor_normal, _ = truth.planes["floor"]
    known = np.linalg.norm(normals, axis=-1) > 0
    on_floor = (np.abs(points @ floor_normal + truth.planes["floor"][1]) < 1e-3).astype(np.uint8)
    # away from other surfaces by more than the smoothing window and the difference step
    floor_pixels = known & cv2.erode(on_floor, np.ones((31, 31), np.uint8)).astype(bool)
    cosines = np.abs(normals[floor_pixels] @ floor_normal)
    assert np.percentile(cosines, 1) > np.cos(np.radians(1.0))


def test_without_horizontal_planes_there_is_no_support() -> None:
    scene, _ = room_frame(pitch_deg=-10)  # looking up at the walls
    gravity = estimate_gravity(scene, extract_planes(scene_cloud(scene)))
    assert support_surfaces(scene, scene_cloud(scene), gravity) == []
    assert placement_surfaces([]) == []


def test_real_tabletop_surface_is_the_table(realdata) -> None:
    from conftest import tabletop_scene

    scene = tabletop_scene(realdata, 0)
    geometry = analyse_scene(scene, PlaneParams())
    assert geometry.gravity.source == "planes"
    union = np.zeros(scene.depth_m.shape, bool)
    for surface in geometry.targets:
        union |= surface.mask
    # bare marble of the table top, picked by eye: right of the tablet, below the fruit bowl
    for u, v in [(500, 420), (560, 360), (420, 440), (150, 420)]:
        assert union[v, u], f"table pixel ({u}, {v}) not in the support surface"
    # wall and vase pixels are not
    for u, v in [(100, 100), (600, 60), (300, 230)]:
        assert not union[v, u], f"non-table pixel ({u}, {v}) in the support surface"
    # the largest surface is the table; any other lies above it (things standing on the table)
    table = geometry.targets[0]
    assert table.area_m2 > 0.2
    assert all(s.camera_height_m <= table.camera_height_m + 1e-9 for s in geometry.surfaces)


def test_surfaces_never_extend_behind_what_the_camera_saw() -> None:
    # a wall just above the counter lies within the noise tolerance of the counter plane;
    # its pixels must not push the counter polygon behind the wall. Outline vertices on depth
    # holes (surfaces are joined across them) saw nothing, so only those beside a reading count.
    from scene3d.compose import OcclusionParams
    from scene3d.io.catalog import load_scene

    scene = load_scene("demo_kitchen_0001")
    # the farthest reading around each pixel: an outline vertex beside an occluder rounds either way
    depth = cv2.dilate(scene.depth_m, np.ones((3, 3), np.uint8))
    tolerance = OcclusionParams().tolerance_m(depth)
    checked = 0
    for surface in analyse_scene(scene).targets:
        vertices = surface.from_plane_uv(surface.polygon_uv_m)
        pixels = np.clip(np.round(scene.intrinsics.project(vertices)).astype(int), 0, [639, 479])
        seen = depth[pixels[:, 1], pixels[:, 0]]
        behind = (vertices[:, 2] - seen - tolerance[pixels[:, 1], pixels[:, 0]])[seen > 0]
        checked += behind.size
        assert np.all(behind <= 0.01), f"{surface.label}: outline {behind.max():.3f} m behind the scene"
    assert checked > 50
