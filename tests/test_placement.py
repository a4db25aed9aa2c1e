"""Placement rules on a synthetic room with a known table and a box standing on it."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
import shapely

from scene3d.geometry import analyse_scene
from scene3d.library import cereal_box, soda_can
from scene3d.objects import ObjectAsset, sprite_asset
from scene3d.pipeline import CompositeParams
from scene3d.placement import (
    CELL_REACH_M,
    SUPPORT_CELL_M,
    Placement,
    PlacementParams,
    disc_points,
    place_asset,
    placement_space,
    upright_pose,
)
from scene3d.scene import Scene

from raycast import box, raycast
from scenes import NYU, camera_pose
from tests_support import composite_on

WORLD_FROM_CAMERA = camera_pose((0.0, -0.3, 1.4), 35.0)
TABLE = box((-0.6, 1.0, 0.0), (0.5, 1.8, 0.75))
CRATE = box((-0.3, 1.2, 0.75), (0.1, 1.5, 0.95))  # 0.4 m x 0.3 m x 0.2 m on the table
FLOOR = box((-3, -1, -0.1), (3, 5, 0.0))
WALL = box((-3, 3.0, 0), (3, 3.1, 2.6))


def room_with_crate() -> Scene:
    hits = raycast(NYU, [FLOOR, WALL, TABLE, CRATE], WORLD_FROM_CAMERA)
    rgb = np.full((480, 640, 3), 128, np.uint8)
    down = np.linalg.inv(WORLD_FROM_CAMERA)[:3, :3] @ np.array([0.0, 0.0, -1.0])
    return Scene("crate", rgb, hits.depth_m, NYU, gravity=down)


def place(
    scene: Scene,
    assets: list[ObjectAsset],
    count: int,
    seed: int,
    params: PlacementParams = PlacementParams(),
) -> tuple[list[Placement], bool]:
    """Up to ``count`` placements on the scene's targets, and whether drawing ran out of free spots."""
    space = placement_space(scene, analyse_scene(scene).targets)
    rng = np.random.default_rng(seed)
    placed: list[Placement] = []
    while len(placed) < count:
        asset = assets[int(rng.integers(len(assets)))]
        placement = place_asset(space, asset, rng, params, tuple(placed))
        if placement is None:
            return placed, True
        placed.append(placement)
    return placed, False


def to_world(points_m: np.ndarray) -> np.ndarray:
    return points_m @ WORLD_FROM_CAMERA[:3, :3].T + WORLD_FROM_CAMERA[:3, 3]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cans_stand_on_the_table_or_the_crate_never_through_it(seed: int) -> None:
    """Never over the table's far edge either, where the crate hides the table behind it."""
    scene = room_with_crate()
    geometry = analyse_scene(scene)
    # the table top and the crate's top (0.12 m^2) are both support surfaces
    assert sorted(round(1.4 - s.camera_height_m, 2) for s in geometry.targets) == [0.75, 0.95]
    can = soda_can()
    placements, _ = place(scene, [can], 25, seed)
    assert len(placements) >= 15
    table, crate = shapely.box(-0.6, 1.0, 0.5, 1.8), shapely.box(-0.3, 1.2, 0.1, 1.5)
    heights = []
    for placement in placements:
        vertices = to_world(can.mesh.vertices @ placement.pose[:3, :3].T + placement.pose[:3, 3])
        lowest = vertices[:, 2].min()  # upright or lying, the can rests on the surface
        on_crate = abs(lowest - 0.95) < 0.002
        assert on_crate or abs(lowest - 0.75) < 0.002
        footprint = shapely.MultiPoint(vertices[:, :2]).convex_hull
        assert (crate if on_crate else table).contains(footprint)
        assert on_crate or not footprint.intersects(crate)
        heights.append(round(lowest, 2))
    assert heights.count(0.75) >= 10


def test_cells_left_out_for_obstacles_hold_no_free_spot() -> None:
    """Drawing by area leaves out a cell for an obstacle only where an obstacle blocks the
    footprint from every point of the cell (its corners and random points tried; over hidden
    support any obstacle blocks, see place_asset), and it does leave out the cells around and
    under the crate."""
    scene = room_with_crate()
    space = placement_space(scene, analyse_scene(scene).targets)
    params, can = PlacementParams(), soda_can()
    reach, top = can.footprint_radius_m + params.margin_m, can.height_m + params.margin_m
    gap = params.hidden_support_gap_m
    cells = space.supported_cells(gap)
    roomy = np.flatnonzero(
        (cells.clearances_m >= reach - SUPPORT_CELL_M) & (cells.see_through_m >= reach - CELL_REACH_M)
    )
    left_out = np.setdiff1d(roomy, space.cells_for(gap, reach, top))
    assert len(left_out) > 500
    half = 0.4999 * SUPPORT_CELL_M
    corners = [(-half, -half), (half, -half), (-half, half), (half, half)]
    rng = np.random.default_rng(0)
    for cell in left_out:
        owner = cells.owners[cell]
        for offset in [*corners, *rng.uniform(-half, half, (4, 2))]:
            uv = cells.centres_uv_m[cell] + np.asarray(offset)
            seen = space.support(owner, disc_points(uv, reach), gap) == "seen"
            assert space.obstacles[owner].blocks(uv, reach, top if seen else np.inf)
    # nor is a cell left out for being seen through unless every point of it is
    seen_past = np.flatnonzero(cells.see_through_m < reach - CELL_REACH_M)
    assert len(seen_past) > 0
    for cell in seen_past:
        for offset in corners:
            uv = cells.centres_uv_m[cell] + np.asarray(offset)
            assert space.seen_through(cells.owners[cell], uv, reach)
    # a taller object is blocked by more: no cell it may use is one the can may not
    assert set(space.cells_for(gap, reach, top + 0.5)) <= set(space.cells_for(gap, reach, top))


def test_a_full_table_runs_out_of_free_spots() -> None:
    placements, ran_out = place(room_with_crate(), [soda_can()], 400, 2)
    assert ran_out and 20 < len(placements) < 400


@pytest.mark.slow
def test_a_full_table_reports_its_shortfall(renderer) -> None:
    scene = room_with_crate()
    params = CompositeParams(placement=PlacementParams(positions="pixels"), blur_noise=False)
    composite = composite_on(
        scene, analyse_scene(scene), [soda_can()], 400, np.random.default_rng(2), renderer, params=params
    )
    assert 20 < len(composite.placements) < 400
    reason = composite.shortfall_reason
    assert reason.startswith(f"placed {len(composite.placements)} of 400: 20 candidates rejected (")
    counts = re.findall(r"(\d+) (no free spot for soda_can_0|under 10% visible)", reason)
    assert sum(int(n) for n, _ in counts) == 20 and "no free spot for soda_can_0" in reason


def test_nothing_to_place_on(renderer) -> None:
    scene = room_with_crate()
    geometry = replace(analyse_scene(scene), targets=())
    composite = composite_on(scene, geometry, [soda_can()], 3, np.random.default_rng(0), renderer)
    assert composite.shortfall_reason == "no support surface" and composite.placements == ()
    assert (
        composite_on(scene, geometry, [soda_can()], 0, np.random.default_rng(0), renderer).shortfall_reason
        is None
    )


def test_upright_pose_is_a_rotation_about_the_normal() -> None:
    geometry = analyse_scene(room_with_crate())
    surface = geometry.targets[0]
    first = upright_pose(surface, np.array([0.1, 0.2]), 0.0)
    turned = upright_pose(surface, np.array([0.1, 0.2]), np.pi / 2)
    for pose in (first, turned):
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)
        np.testing.assert_allclose(pose[:3, 2], surface.normal)
    np.testing.assert_allclose(turned[:3, 0], first[:3, 1], atol=1e-12)
    np.testing.assert_allclose(first[:3, 3], turned[:3, 3])


def test_sprites_face_the_camera() -> None:
    scene = room_with_crate()
    rgba = np.zeros((60, 40, 4), np.uint8)
    rgba[..., 3] = 255
    card = sprite_asset("card", "card", rgba, 0.15)
    placements, _ = place(scene, [card], 8, 4)
    assert len(placements) == 8
    for placement in placements:
        printed_side = -placement.pose[:3, 1]
        to_camera = -placement.pose[:3, 3]
        level = to_camera - (to_camera @ placement.pose[:3, 2]) * placement.pose[:3, 2]
        angle = np.degrees(np.arccos(printed_side @ level / np.linalg.norm(level)))
        assert angle <= 10.0 + 1e-6


def test_resting_poses_lie_on_z0_centred() -> None:
    box_asset = cereal_box(0)
    poses = box_asset.resting_poses
    assert np.array_equal(poses[0].transform, np.eye(4)) and len(poses) >= 4
    for rest in poses:
        vertices = box_asset.mesh.vertices @ rest.transform[:3, :3].T + rest.transform[:3, 3]
        assert vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        np.testing.assert_allclose((low[:2] + high[:2]) / 2, 0.0, atol=1e-9)
        assert rest.height_m == pytest.approx(high[2])
    # lying flat on its back, the box is as tall as it is deep (0.07 m)
    assert min(rest.height_m for rest in poses) == pytest.approx(0.07, abs=0.002)


@pytest.mark.parametrize(("upright", "expect_upright"), [(1.0, True), (0.0, False)])
def test_upright_probability(upright: float, expect_upright: bool) -> None:
    scene = room_with_crate()
    geometry = analyse_scene(scene)
    params = PlacementParams(upright=upright)
    placements, _ = place(scene, [cereal_box(1)], 6, 3, params)
    assert placements
    for placement in placements:
        surface = geometry.targets[placement.surface_index]
        assert (placement.pose[:3, 2] @ surface.normal > 0.999) == expect_upright
