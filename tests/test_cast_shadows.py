"""Cast shadows under a known light, against an independent ray cast (scene3d.light).

A level camera 0.3 m above a floor; a cereal box stands on it 1.2 m ahead. The shadow region the
compositor darkens must be the floor whose ray towards the light meets the box (Open3D's ray
caster, not the renderer), and must point away from the light.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from scene3d.compose import OcclusionParams, composite_depth, occlusion_reference
from scene3d.geometry import Gravity, SceneGeometry
from scene3d.library import cereal_box, soda_can
from scene3d.light import (
    SceneLight,
    angles_of,
    cast_shadow_light,
    estimate_light,
    parse_light,
    travel_from_angles,
)
from scene3d.pipeline import visible_instance_map
from scene3d.placement import Placement
from scene3d.render import Lighting, render_objects
from scene3d.scene import Scene

from raycast import box, raycast
from tests_support import NYU, upright_at

FLOOR = box((-3, 0.3, 0.0), (3, 0.4, 6.0))  # camera frame: y down, the floor 0.3 m below
DOWN = np.array([0.0, 1.0, 0.0])
DARKNESS = 0.5


def _placed(asset, base_m):
    pose = upright_at(base_m)
    return Placement(asset, pose, 0, np.zeros(2), 0.0, asset.footprint_radius_m, asset.height_m)


def _mesh_at(placement):
    mesh = placement.asset.mesh.copy()
    mesh.apply_transform(placement.pose)
    return mesh


def _light_hits(points: np.ndarray, travel: np.ndarray, meshes) -> np.ndarray:
    """Which points (N, 3) see one of ``meshes`` on their ray towards the light (from 1 mm on)."""
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
        )
    towards = np.broadcast_to(-travel, points.shape)
    rays = np.concatenate([points + 1e-3 * towards, towards], axis=1).astype(np.float32)
    return np.isfinite(scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy())


def _shadow_of(renderer, placements, azimuth_deg, elevation_deg, scene_meshes=(FLOOR,)):
    """(light factors (H, W), instances, travel, the scene depth) for ``placements`` on the floor."""
    hits = raycast(NYU, list(scene_meshes))
    travel = travel_from_angles(DOWN, azimuth_deg, elevation_deg)
    light = SceneLight("directional", tuple(travel), DARKNESS, "test")
    objects = render_objects(NYU, placements, renderer, Lighting(key_direction=tuple(travel)))
    occlusion = occlusion_reference(hits.depth_m, OcclusionParams())
    instances = visible_instance_map(occlusion, objects)
    depth = composite_depth(
        hits.depth_m, instances, [o.depth_m for o in objects], [o.layer.origin_xy for o in objects]
    )
    factors = cast_shadow_light(NYU, (hits.depth_m, depth), instances, objects, light, renderer)
    return factors, instances, travel, hits.depth_m


@pytest.mark.parametrize(("azimuth_deg", "elevation_deg"), [(150.0, 40.0), (30.0, 55.0), (260.0, 35.0)])
def test_a_box_shadow_falls_where_a_ray_towards_the_light_meets_the_box(
    renderer, azimuth_deg: float, elevation_deg: float
) -> None:
    placement = _placed(cereal_box(), (0.0, 0.3, 1.2))
    factors, instances, travel, floor_depth = _shadow_of(renderer, [placement], azimuth_deg, elevation_deg)
    floor = (floor_depth > 0) & (instances == 0)
    rows, cols = np.nonzero(floor)
    z = floor_depth[rows, cols].astype(np.float64)
    points = np.stack([(cols - NYU.cx) / NYU.fx * z, (rows - NYU.cy) / NYU.fy * z, z], axis=1)
    truth = np.zeros(floor.shape, bool)
    truth[rows, cols] = _light_hits(points, travel, [_mesh_at(placement)])
    ours = floor & (factors < 1.0 - DARKNESS / 2)

    assert truth.sum() > 500, "the shadow must be large enough to measure"
    iou = (ours & truth).sum() / (ours | truth).sum()
    assert iou >= 0.8
    # it points away from the light (from the box's base, along the light's level travel), as
    # the true shadow does (a box's shadow is no thin line: its centroid leans with the box)
    level = travel - (travel @ DOWN) * DOWN
    level /= np.linalg.norm(level)
    directions = []
    for region in (ours, truth):
        away = points[region[rows, cols]].mean(axis=0) - np.array([0.0, 0.3, 1.2])
        away -= (away @ DOWN) * DOWN
        directions.append(away / np.linalg.norm(away))
    assert directions[0] @ level > math.cos(math.radians(25.0))
    assert directions[0] @ directions[1] > math.cos(math.radians(3.0))
    assert np.allclose(factors[ours].min(), 1.0 - DARKNESS, atol=0.02)  # the core is as dark as asked
    assert np.all(factors[~floor & (instances == 0)] == 1.0)  # beyond the floor nothing to shadow


def test_a_box_shadows_a_can_standing_in_its_shadow_but_not_itself(renderer) -> None:
    box_placement = _placed(cereal_box(), (0.0, 0.3, 1.2))
    can = _placed(soda_can(), (-0.22, 0.3, 1.2))  # left of the box, the light at the right
    factors, instances, _, _ = _shadow_of(renderer, [box_placement, can], 90.0, 35.0)
    can_pixels = instances == 2
    box_pixels = instances == 1
    assert can_pixels.sum() > 50
    assert np.mean(factors[can_pixels] < 0.8) > 0.5, "the can stands in the box's shadow"
    assert np.mean(factors[box_pixels] < 0.8) < 0.02, "the box does not shadow its own faces"


def test_the_scene_own_shadow_is_not_darkened_again(renderer) -> None:
    """A wall between the light and the floor already shadows the floor: the box adds nothing."""
    wall = box((-3, -2.0, 1.0), (3, 0.3, 1.05))  # a wall 1 m ahead, up to the floor
    behind = _placed(cereal_box(), (0.0, 0.3, 1.5))
    factors, instances, _, _ = _shadow_of(renderer, [behind], 0.0, 30.0, (FLOOR, wall))
    # light ahead (azimuth 0): the box's shadow would fall towards the camera, onto the wall's
    # far side and the floor behind the wall the camera cannot see; the wall's front stays lit
    assert np.all(factors[instances == 0] >= 1.0 - 1e-6)


def test_light_angles_round_trip_and_bad_values_are_refused() -> None:
    down = np.array([0.1, 0.9, 0.3]) / np.linalg.norm([0.1, 0.9, 0.3])
    for azimuth, elevation in [(0.0, 45.0), (90.0, 30.0), (215.0, 70.0)]:
        travel = travel_from_angles(down, azimuth, elevation)
        assert np.isclose(np.linalg.norm(travel), 1.0)
        assert np.allclose(angles_of(down, travel), (azimuth, elevation), atol=1e-6)
    assert travel_from_angles(DOWN, 0.0, 90.0) == pytest.approx(DOWN)
    right = travel_from_angles(DOWN, 90.0, 0.0)  # a light at the right travels to the left
    assert right == pytest.approx([-1.0, 0.0, 0.0])
    assert parse_light(" 30,60 ").azimuth_deg == 30.0
    assert parse_light("-90,20").azimuth_deg == 270.0
    for bad in ("north", "30", "30,5", "30,91", "nan,40", "1,2,3", ""):
        with pytest.raises(ValueError):
            parse_light(bad)


def _shadowed_table_frame(
    renderer, azimuth_deg: float, elevation_deg: float | None
) -> tuple[Scene, SceneGeometry]:
    """A floor seen from 0.3 m with three boxes on it, coloured as a ray-traced light would leave
    it: the floor whose ray towards the light meets a box is at 40% (no shadow when
    ``elevation_deg`` is None)."""
    from scene3d.geometry import analyse_scene

    boxes = [box((-0.35, 0.12, 1.1), (-0.2, 0.3, 1.25)), box((0.1, 0.1, 1.3), (0.25, 0.3, 1.4)),
             box((-0.05, 0.15, 1.6), (0.05, 0.3, 1.7))]  # fmt: skip
    hits = raycast(NYU, [FLOOR, *boxes])
    rgb = np.full((*hits.depth_m.shape, 3), 170, np.uint8)
    rgb[hits.mesh_index > 0] = (90, 120, 160)
    if elevation_deg is not None:
        travel = travel_from_angles(DOWN, azimuth_deg, elevation_deg)
        rows, cols = np.nonzero(hits.mesh_index == 0)
        z = hits.depth_m[rows, cols].astype(np.float64)
        points = np.stack([(cols - NYU.cx) / NYU.fx * z, (rows - NYU.cy) / NYU.fy * z, z], axis=1)
        dark = _light_hits(points, travel, boxes)
        rgb[rows[dark], cols[dark]] = 68
    scene = Scene("shadowed_floor", rgb, hits.depth_m, NYU, gravity=DOWN)
    return scene, analyse_scene(scene)


@pytest.mark.parametrize(("azimuth_deg", "elevation_deg"), [(140.0, 40.0), (230.0, 50.0)])
def test_auto_finds_the_light_of_a_frame_with_hard_shadows(renderer, azimuth_deg, elevation_deg) -> None:
    scene, geometry = _shadowed_table_frame(renderer, azimuth_deg, elevation_deg)
    estimate = estimate_light(scene, geometry.targets, geometry.gravity.down)
    assert estimate.travel is not None, estimate.reason
    truth = travel_from_angles(DOWN, azimuth_deg, elevation_deg)
    angle = math.degrees(math.acos(float(np.clip(estimate.travel @ truth, -1, 1))))
    assert angle <= 12.0, estimate.reason
    assert 0.4 <= estimate.darkness <= 0.8


def test_auto_falls_back_to_overhead_without_shadows(renderer) -> None:
    scene, geometry = _shadowed_table_frame(renderer, 0.0, None)
    estimate = estimate_light(scene, geometry.targets, geometry.gravity.down)
    assert estimate.travel is None
    assert "no clear shadow direction" in estimate.reason
    assert isinstance(geometry.gravity, Gravity)
