"""Cans on the real misc3d table-top frame stand on the table."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from scene3d.compose import OcclusionParams
from scene3d.geometry import analyse_scene
from scene3d.io.folder import load_scene_folder
from scene3d.library import mug, soda_can
from scene3d.pipeline import CompositeParams
from scene3d.placement import PlacementParams
from scene3d.point_cloud import scene_points

from conftest import tabletop_scene
from tests_support import composite_on


@pytest.mark.slow
@pytest.mark.parametrize("positions", ["pixels", "area"])
def test_cans_rest_on_the_real_table(realdata, renderer, positions: str) -> None:
    scene = tabletop_scene(realdata, 0)
    geometry = analyse_scene(scene)
    table = np.zeros(scene.depth_m.shape, bool)
    for surface in geometry.targets:
        table |= surface.mask
    points, usable = scene_points(scene)
    # place on the table itself (the plane of the largest surface), not on things standing on it
    table_plane = geometry.targets[0].offset_m
    on_table = tuple(s for s in geometry.targets if s.offset_m == table_plane)
    geometry = replace(geometry, targets=on_table)
    table_plane_pixels = np.zeros(scene.depth_m.shape, bool)
    for surface in on_table:
        table_plane_pixels |= surface.mask
    # standing cans: a lying can's origin (its base centre) is a radius above the table
    params = CompositeParams(placement=PlacementParams(positions=positions, upright=1.0))
    composite = composite_on(
        scene, geometry, [soda_can(0)], 6, np.random.default_rng(3), renderer, params=params
    )
    assert len(composite.placements) == 6
    assert len(composite.annotations) == 6
    tolerance = OcclusionParams().tolerance_m(scene.depth_m)
    for placement in composite.placements:
        surface = geometry.targets[placement.surface_index]
        base = placement.pose[:3, 3]
        assert abs(surface.height_m(base)) < 0.01
        # the base rim projects into the image, onto the table region or behind something nearer
        angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        rim_uv = placement.base_uv_m + placement.asset.footprint_radius_m * np.stack(
            [np.cos(angles), np.sin(angles)], axis=1
        )
        rim = surface.from_plane_uv(rim_uv)
        cols, rows = np.round(scene.intrinsics.project(rim)).astype(int).T
        assert ((cols >= 0) & (cols < 640) & (rows >= 0) & (rows < 480)).all()
        depth = scene.depth_m[rows, cols]
        hidden = (depth > 0) & (depth < rim[:, 2] - tolerance[rows, cols])
        on_table = table[rows, cols]
        assert (on_table | hidden).mean() >= 0.9
        if positions == "pixels":
            assert on_table.mean() >= 0.9
        # and it lies within 1 cm of the measured table points around it, not just of the fitted plane
        # (its table readings within 15 cm; a base on hidden support, behind the clutter, may
        # have none that near: then those within 30 cm, which the plane fitted to the whole
        # table misses by up to 1.1 cm there, the real table being that much higher behind the
        # clutter than the fit says)
        distance = np.linalg.norm(surface.to_plane_uv(points) - placement.base_uv_m, axis=-1)
        seen = usable & table_plane_pixels
        near = (seen & (distance < 0.15)).sum() > 50
        local = points[seen & (distance < (0.15 if near else 0.3))]
        assert len(local) > 50
        assert abs(np.median(surface.height_m(local))) < (0.01 if near else 0.015)


@pytest.mark.slow
def test_cans_on_the_real_table_stand_behind_its_clutter(realdata, renderer) -> None:
    scene = tabletop_scene(realdata, 0)
    geometry = analyse_scene(scene)
    hidden_by_scene = []
    for seed in range(4):
        composite = composite_on(
            scene, geometry, [soda_can(0), mug(1)], 6, np.random.default_rng(seed), renderer
        )
        hidden_by_scene += [a for a in composite.annotations if a.truncation == 0 and a.visib_fract < 0.9]
    assert hidden_by_scene, "with positions over the whole table, some objects stand behind the fruit bowl"


def test_bundlefusion_frame_loads_as_a_scene_folder_in_millimetres(realdata, tmp_path) -> None:
    source = realdata / "scenes" / "bundlefusion_copyroom"
    for name in ("color.jpg", "depth.png"):
        shutil.copyfile(source / name, tmp_path / name)
    spec = {
        "format": "scene3d-folder",
        "version": 1,
        "color": "color.jpg",
        "depth": "depth.png",
        "depth_scale_m": 0.001,
        "intrinsics": {"fx": 583.0, "fy": 583.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480},
    }
    (tmp_path / "scene.json").write_text(json.dumps(spec))
    scene = load_scene_folder(tmp_path)
    assert np.median(scene.depth_m[scene.valid_depth]) == pytest.approx(1.6, abs=0.05)
    assert (~scene.valid_depth).mean() == pytest.approx(0.03, abs=0.01)


def dining_folder(realdata, tmp_path, depth: str = "depth_raw.png"):
    """The NYU labeled-set dining room as a plain scene folder: colour, raw depth, the crop's
    intrinsics; no labels, no gravity."""
    source = realdata / "scenes" / "nyu_dining_cropped"
    folder = tmp_path / "nyu_dining_cropped"
    folder.mkdir()
    shutil.copyfile(source / "color.png", folder / "color.png")
    shutil.copyfile(source / depth, folder / "depth.png")
    intrinsics = {"fx": 518.8579, "fy": 519.4696, "cx": 285.58, "cy": 208.74, "width": 560, "height": 425}
    spec = {
        "format": "scene3d-folder", "version": 1, "color": "color.png", "depth": "depth.png",
        "depth_scale_m": 0.001, "intrinsics": intrinsics,
    }  # fmt: skip
    (folder / "scene.json").write_text(json.dumps(spec))
    return folder


@pytest.mark.slow
def test_the_glossy_dining_table_with_raw_depth_is_one_surface_and_carries_the_objects(
    realdata, tmp_path, renderer
) -> None:
    scene = load_scene_folder(dining_folder(realdata, tmp_path))
    assert 0.15 < (~scene.valid_depth).mean() < 0.2  # the raw depth's holes, most on the table top
    geometry = analyse_scene(scene)
    floor = [s for s in geometry.surfaces if s.kind == "floor"]
    assert floor and floor[0].camera_height_m == pytest.approx(1.34, abs=0.02)
    table = max(geometry.targets, key=lambda s: s.area_m2)
    assert table.height_above_floor_m == pytest.approx(0.77, abs=0.02)
    assert table.area_m2 > 2.0  # one surface (NYU's inpainted depth gives about 3 m^2), not fragments
    for u, v in [(310, 180), (350, 150), (370, 170)]:  # the bare table top, by eye
        assert table.mask[v, u], f"table pixel ({u}, {v}) not in the table surface"
    composite = composite_on(scene, geometry, [soda_can(0), mug(0)], 5, np.random.default_rng(1), renderer)
    assert len(composite.placements) == 5
    for placement in composite.placements:
        assert geometry.targets[placement.surface_index].height_above_floor_m == pytest.approx(0.77, abs=0.02)
        assert placement.pose[2, 3] <= 3.5
