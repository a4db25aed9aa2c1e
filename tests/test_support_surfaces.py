"""Gravity and support surfaces against known truth on noisy synthetic frames and on real frames."""

from __future__ import annotations

import numpy as np
import pytest

from scene3d.camera import Intrinsics
from scene3d.geometry import analyse_scene
from scene3d.io.images import read_image, read_rgb
from scene3d.io.nyu_raw import read_nyu_raw
from scene3d.io.tum import read_tum_pair
from scene3d.scene import Scene

from conftest import tabletop_scene
from scenes import SURFACE_HEIGHTS_M, furnished_room


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


@pytest.mark.parametrize(
    ("pitch", "roll", "holes", "seed"),
    [(25, 0, 0.02, 0), (35, 6, 0.08, 1), (20, -8, 0.14, 2), (30, 3, 0.20, 3), (30, 10, 0.05, 4)],
)
def test_surfaces_match_the_truth_on_noisy_tilted_frames(pitch, roll, holes, seed) -> None:
    scene, truth, true_normals = furnished_room(pitch, roll, holes, seed)
    geometry = analyse_scene(scene)
    points = scene.intrinsics.backproject(scene.depth_m.astype(np.float64))
    assert geometry.gravity.source == "planes"
    assert angle_deg(geometry.gravity.down, truth.gravity) <= 1.0
    up = -truth.gravity
    for surface in geometry.surfaces:
        # no wall: every surface rests on a real upward-facing surface at its height. (Its mask
        # also keeps, along its edges, the band of wall or side face within the noise tolerance,
        # about 4 cm at 3 m: for a small far box top that band can be half of its pixels.)
        upward = surface.mask & (true_normals @ up > 0.95) & scene.valid_depth
        assert upward.sum() >= 200, f"surface at {surface.camera_height_m:.2f} m is no upward surface"
        heights = surface.height_m(points[upward])
        assert abs(float(np.median(heights))) < 0.01
        assert angle_deg(surface.normal, up) <= 1.0
    for name, (normal, offset) in truth.planes.items():
        found = [s for s in geometry.surfaces if abs(s.offset_m - offset) <= 0.01]
        assert found, f"the {name} at {SURFACE_HEIGHTS_M[name]} m was not found"
        assert all(angle_deg(s.normal, normal) <= 1.0 for s in found)
    floor = [s for s in geometry.surfaces if s.kind == "floor"]
    assert floor and all(abs(s.height_above_floor_m) < 1e-9 for s in floor)
    for height in (0.75, 0.9):
        assert any(
            abs(s.height_above_floor_m - height) <= 0.01 for s in geometry.surfaces if s.kind == "elevated"
        )


def test_free_height_is_the_space_under_an_overhang() -> None:
    scene, _, _ = furnished_room(30, 0, 0.02, 5)
    geometry = analyse_scene(scene)
    table = next(s for s in geometry.surfaces if abs(s.height_above_floor_m - 0.75) < 0.01)
    assert table.free_height_m is None  # nothing above a table top but a few boxes


@pytest.mark.slow
def test_tabletop_table_is_found_in_all_five_frames(realdata) -> None:
    offsets = []
    for frame in range(5):
        geometry = analyse_scene(tabletop_scene(realdata, frame))
        table = max(geometry.targets, key=lambda s: s.area_m2)
        assert table.area_m2 > 0.15 and table.kind == "elevated"
        # bare marble in front of the camera, right of the tablet, in every frame
        assert table.mask[440:470, 460:600].mean() > 0.6
        offsets.append(table.offset_m)
    # the same table each time: the camera moves a few centimetres between these frames
    assert max(offsets) - min(offsets) < 0.06


def floor_check(scene: Scene) -> tuple:
    geometry = analyse_scene(scene)
    floor = [s for s in geometry.surfaces if s.kind == "floor"]
    assert floor, "no floor found"
    assert max(s.area_m2 for s in floor) > 1.0
    # gravity agrees with the floor's own plane fit (RANSAC, before levelling)
    nearest = min(geometry.planes, key=lambda p: abs(p.offset_m - floor[0].offset_m))
    assert angle_deg(-geometry.gravity.down, nearest.normal) <= 3.0
    return geometry, floor


def test_bundlefusion_floor(realdata) -> None:
    folder = realdata / "scenes" / "bundlefusion_copyroom"
    depth = read_image(folder / "depth.png").astype(np.float32) / 1000.0
    scene = Scene("copyroom", read_rgb(folder / "color.jpg"), depth, Intrinsics(583, 583, 320, 240, 640, 480))
    floor_check(scene)


def test_nyu_raw_basement_floor_after_registration(realdata) -> None:
    folder = realdata / "scenes" / "nyu_raw_basement"
    floor_check(read_nyu_raw(folder / "rgb.ppm", folder / "depth_raw.pgm", "basement"))


def test_tum_office_desk_and_floor(realdata) -> None:
    folder = realdata / "scenes" / "tum_office"
    geometry, _ = floor_check(read_tum_pair(folder / "rgb.png", folder / "depth.png", "tum_office"))
    desks = [s for s in geometry.surfaces if s.kind == "elevated" and s.area_m2 > 0.5]
    assert desks, "no desk top found"
    assert 0.7 <= desks[0].height_above_floor_m <= 0.8
