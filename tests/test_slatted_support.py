"""Supports with gaps: a slatted bench top is one support objects stand on across the gaps, and a
surface's area is what its pixels cover, not a far extrapolation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import shapely

from scene3d.geometry import analyse_scene
from scene3d.library import cereal_box, mug, soda_can
from scene3d.placement import Placement, PlacementParams, place_asset, placement_space
from scene3d.scene import Scene
from scene3d.support_surfaces import covered_area_m2

from raycast import box, raycast
from scenes import NYU, Bench, Truth, camera_pose, slatted_bench_frame

COVER_FACTOR = 2.0
"""A surface covers at most this many times what its pixels cover (PlaneParams.max_cover_ratio)."""


def visible_on_bench(scene: Scene, truth: Truth, bench: Bench) -> tuple[float, float]:
    """The true areas (m^2) of the slats' tops and of the top's outline inside the image."""
    world_from_camera = np.linalg.inv(truth.camera_from_world)
    k = scene.intrinsics
    corners = k.rays_through(
        np.array(
            [[-0.5, -0.5], [k.width - 0.5, -0.5], [k.width - 0.5, k.height - 0.5], [-0.5, k.height - 0.5]]
        )
    )
    rays = corners @ world_from_camera[:3, :3].T
    origin = world_from_camera[:3, 3]
    hits = origin + rays * ((bench.height_m - origin[2]) / rays[:, 2])[:, None]
    view = shapely.Polygon(hits[:, :2])
    slats = shapely.union_all([shapely.box(lo[0], lo[1], hi[0], hi[1]) for lo, hi in bench.slats()])
    outline = slats.envelope
    return slats.intersection(view).area, outline.intersection(view).area


def bench_support(scene: Scene, truth: Truth):
    geometry = analyse_scene(scene)
    offset = truth.planes["bench"][1]
    return geometry, [s for s in geometry.surfaces if abs(s.offset_m - offset) <= 0.01]


@pytest.mark.parametrize(("gap_m", "noise"), [(0.025, False), (0.02, True), (0.03, False)])
def test_a_slatted_bench_top_is_one_support_at_its_height(gap_m: float, noise: bool) -> None:
    bench = Bench(gap_m=gap_m)
    scene, truth = slatted_bench_frame(bench, noise=noise)
    geometry, found = bench_support(scene, truth)
    assert len(found) == 1, [round(s.area_m2, 3) for s in found]
    top = found[0]
    assert abs(top.height_above_floor_m - bench.height_m) <= 0.01
    assert top.gaps_uv_m and top.gap_bridge_m > 0
    assert [s for s in geometry.targets] == [top]
    # the rule yields the outline (objects may stand across the gaps), not the slats alone
    slats_m2, outline_m2 = visible_on_bench(scene, truth, bench)
    assert abs(top.area_m2 - outline_m2) <= 0.15 * outline_m2, (top.area_m2, outline_m2, slats_m2)
    for surface in geometry.surfaces:
        assert surface.area_m2 <= COVER_FACTOR * covered_area_m2(surface, scene)


@pytest.mark.parametrize("seed", [0, 1])
def test_objects_stand_on_the_slats_across_the_gaps(seed: int) -> None:
    scene, truth = slatted_bench_frame()
    geometry = analyse_scene(scene)
    space = placement_space(scene, geometry.targets)
    rng = np.random.default_rng(seed)
    placed: list[Placement] = []
    assets = [soda_can(), mug(), cereal_box()]
    for asset in assets * 2:
        placement = place_asset(space, asset, rng, PlacementParams(), tuple(placed))
        if placement is not None:
            placed.append(placement)
    assert {p.asset.name.split("_0")[0] for p in placed} >= {"soda_can", "mug", "cereal_box"}
    world_from_camera = np.linalg.inv(truth.camera_from_world)
    for placement in placed:
        vertices = placement.vertices_m @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]
        assert abs(vertices[:, 2].min() - Bench().height_m) <= 0.01


def test_a_small_base_does_not_stand_in_a_gap() -> None:
    scene, _ = slatted_bench_frame()
    space = placement_space(scene, analyse_scene(scene).targets)
    gaps = space.gaps[0]
    centre = np.array(gaps.representative_point().coords[0])
    disc = centre + 0.005 * np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert not space.bridges(0, disc, 0.005)
    assert space.bridges(0, disc, space.gap_bridge_m[0])


def test_sparse_far_pixels_make_no_huge_surface() -> None:
    """A low deck 4-12 m away seen through sparse far readings (and the far floor, whose noise fits
    the deck's plane) would outline a 118 m^2 surface, twice what its pixels cover: it is cut down to
    its cells."""
    world_from_camera = camera_pose((0.0, 0.0, 0.9), 12.0)
    meshes = [box((-6, -1, -0.1), (6, 30, 0.0)), box((-3, 4.0, 0.0), (3, 12.0, 0.36))]
    hits = raycast(NYU, meshes, world_from_camera)
    depth = hits.depth_m.astype(np.float64)
    rng = np.random.default_rng(0)
    blobs = cv2.GaussianBlur(rng.random(depth.shape).astype(np.float32), (0, 0), 3)
    far = depth > 3.5
    depth[far & (blobs > np.quantile(blobs[far], 0.3))] = 0.0
    depth[hits.mesh_index < 0] = 0.0
    down = np.linalg.inv(world_from_camera)[:3, :3] @ np.array([0.0, 0.0, -1.0])
    scene = Scene(
        "far_deck", np.full((480, 640, 3), 128, np.uint8), depth.astype(np.float32), NYU, gravity=down
    )
    for surface in analyse_scene(scene).surfaces:
        assert surface.area_m2 <= COVER_FACTOR * covered_area_m2(surface, scene)
        assert surface.area_m2 < 10.0
