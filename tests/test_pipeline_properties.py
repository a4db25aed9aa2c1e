"""Invariants of whole composites, over many seeds, on a noisy synthetic room and the demo kitchen."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scene3d.compose import OcclusionParams
from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_scene
from scene3d.library import bottle, cereal_box, mug, soda_can
from scene3d.masks import overlap_share, tight_box
from scene3d.pipeline import CompositeParams, prepare_scene, rejection
from scene3d.placement import place_asset, placement_space
from scene3d.render import Lighting, render_objects
from scene3d.scene import Scene

from scenes import room_frame
from tests_support import composite_on

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)

ASSETS = [soda_can(v) for v in range(3)] + [mug(1), cereal_box(0), bottle(2)]
SCENES: dict[str, tuple[Scene, object]] = {}


def scene_and_geometry(name: str):
    if name not in SCENES:
        scene = room_frame(32, 4, noise=True, hole_fraction=0.08)[0] if name == "room" else load_scene(name)
        SCENES[name] = (scene, analyse_scene(scene))
    return SCENES[name]


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(1, 8),
    name=st.sampled_from(["room", "demo_kitchen_0001"]),
)
def test_composite_invariants(renderer, seed: int, count: int, name: str) -> None:
    scene, geometry = scene_and_geometry(name)
    # the exact object depth: what visibility is decided on (the sensor's readings are tested apart)
    params = CompositeParams(sensor_depth=False)
    composite = composite_on(
        scene, geometry, ASSETS, count, np.random.default_rng(seed), renderer, params=params
    )
    tolerance = OcclusionParams().tolerance_m(scene.depth_m)
    masks = [a.mask for a in composite.annotations]
    # visible masks are disjoint and each is exactly the instance map's pixels
    assert (np.sum(masks, axis=0) <= 1).all() if masks else True
    for annotation in composite.annotations:
        assert annotation.mask.sum() >= 1
        np.testing.assert_array_equal(annotation.mask, composite.instances == annotation.instance_id)
        assert annotation.bbox_xywh == tight_box(annotation.mask)
        assert 0 < annotation.visib_fract <= 1
        # no visible object pixel lies behind the scene surface beyond the tolerance
        readings = annotation.mask & scene.valid_depth
        object_depth = composite.depth_m[readings]
        assert np.all(object_depth <= scene.depth_m[readings] + tolerance[readings])
    # outside visible objects the background changes only on the support surfaces (contact
    # shadows), and only darker
    changed = np.any(composite.rgb != scene.rgb, axis=2) & (composite.instances == 0)
    surfaces = np.any([s.mask for s in geometry.targets], axis=0)
    assert not np.any(changed & ~surfaces)
    assert np.all(composite.rgb[changed] <= scene.rgb[changed])
    # every placed object is at least 10% visible, counting any part beyond the image as hidden
    assert len(composite.annotations) == len(composite.placements)
    assert all(a.visib_fract >= 0.1 for a in composite.annotations)
    # every placed object rests on its surface (its lowest point on the plane, nothing below it);
    # every point under it is on the surface's visible outline, or hidden from the camera
    # (something nearer in the depth), never where the camera sees past the plane; no two
    # objects' bounding cylinders (about the gravity axis through their base) intersect
    up = -geometry.gravity.down
    outline = placement_space(scene, geometry.targets).outline
    cylinders = []
    for placement in composite.placements:
        surface = geometry.targets[placement.surface_index]
        vertices = placement.asset.mesh.vertices @ placement.pose[:3, :3].T + placement.pose[:3, 3]
        heights = surface.height_m(vertices)
        assert abs(heights.min()) < 1e-6
        footprint = shapely.MultiPoint(surface.to_plane_uv(vertices)).convex_hull
        under = np.vstack([shapely.get_coordinates(footprint.segmentize(0.005)), placement.base_uv_m])
        off_outline = under[~shapely.contains_xy(outline[placement.surface_index], under[:, 0], under[:, 1])]
        plane_points = surface.from_plane_uv(off_outline)
        cols, rows = np.round(scene.intrinsics.project(plane_points)).astype(int).T
        seen = (cols >= 0) & (cols < scene.intrinsics.width) & (rows >= 0) & (rows < scene.intrinsics.height)
        depth = scene.depth_m[rows[seen], cols[seen]]
        assert np.all((depth == 0) | (depth < plane_points[seen, 2] + tolerance[rows[seen], cols[seen]]))
        base = surface.from_plane_uv(placement.base_uv_m)
        radial = vertices - base - np.outer((vertices - base) @ up, up)
        cylinders.append((base, np.linalg.norm(radial, axis=1).max(), (vertices - base) @ up))
    for i, (base_a, radius_a, rise_a) in enumerate(cylinders):
        for base_b, radius_b, rise_b in cylinders[:i]:
            offset = base_b - base_a
            apart = np.linalg.norm(offset - (offset @ up) * up) >= radius_a + radius_b
            lift = offset @ up
            stacked = lift + rise_b.min() >= rise_a.max() or lift + rise_b.max() <= rise_a.min()
            assert apart or stacked


@pytest.mark.parametrize("name", ["room", "demo_kitchen_0001"])
def test_same_seed_same_composite(renderer, name: str) -> None:
    scene, geometry = scene_and_geometry(name)
    first = composite_on(scene, geometry, ASSETS, 5, np.random.default_rng([7, 0]), renderer)
    second = composite_on(scene, geometry, ASSETS, 5, np.random.default_rng([7, 0]), renderer)
    np.testing.assert_array_equal(first.rgb, second.rgb)
    np.testing.assert_array_equal(first.instances, second.instances)
    third = composite_on(scene, geometry, ASSETS, 5, np.random.default_rng([7, 1]), renderer)
    assert not np.array_equal(first.instances, third.instances)


def pair_overlaps(composite) -> list[float]:
    masks = [a.amodal_mask for a in composite.annotations]
    return [overlap_share(a, b) for i, a in enumerate(masks) for b in masks[:i]]


def test_the_papers_overlap_cap_holds_between_every_pair(renderer) -> None:
    scene, geometry = scene_and_geometry("room")
    capped, uncapped = [], []
    for seed in range(3):
        for cap, found in ((0.4, capped), (None, uncapped)):
            params = CompositeParams(max_overlap=cap, blur_noise=False)
            composite = composite_on(
                scene, geometry, ASSETS, 8, np.random.default_rng([3, seed]), renderer, params=params
            )
            found.extend(pair_overlaps(composite))
    assert max(capped) <= 0.4
    assert max(uncapped) > 0.4, "without the cap some pairs overlap more, or the test shows nothing"


def test_a_high_visibility_floor_and_an_exhausted_budget(renderer) -> None:
    scene, geometry = scene_and_geometry("demo_kitchen_0001")
    strict = CompositeParams(min_visible=0.9, blur_noise=False)
    composite = composite_on(scene, geometry, ASSETS, 6, np.random.default_rng(5), renderer, params=strict)
    assert all(a.visib_fract >= 0.9 for a in composite.annotations)
    no_overlap = CompositeParams(max_overlap=0.0, rejection_budget=5, blur_noise=False)
    crowded = composite_on(scene, geometry, ASSETS, 40, np.random.default_rng(5), renderer, params=no_overlap)
    assert len(crowded.placements) < 40
    assert crowded.shortfall_reason.startswith(
        f"placed {len(crowded.placements)} of 40: 5 candidates rejected"
    )
    assert "overlapping another object by more than 0%" in crowded.shortfall_reason


def one_at_a_time(scene, geometry, count: int, seed: int, renderer, params: CompositeParams):
    """The placements of trying candidates strictly one after another (the definition the
    batched loop in make_composite must reproduce), the positions refused on the way, and how
    many candidates were rejected."""
    prepared = prepare_scene(scene, geometry, params)
    rng = np.random.default_rng(seed)
    lighting = Lighting(key_direction=tuple(geometry.gravity.down), key_intensity=params.lighting_intensity)
    accepted, rejected, refusals = [], 0, Counter()
    while len(accepted) < count and rejected < params.rejection_budget:
        asset = ASSETS[int(rng.integers(len(ASSETS)))]
        placed = tuple(o.placement for o in accepted)
        placement = place_asset(prepared.space, asset, rng, params.placement, placed, refusals)
        candidate = (
            None
            if placement is None
            else render_objects(scene.intrinsics, [placement], renderer, lighting)[0]
        )
        if candidate is not None and rejection([*accepted, candidate], prepared.occlusion, params) is None:
            accepted.append(candidate)
        else:
            rejected += 1
    return [o.placement for o in accepted], dict(sorted(refusals.items())), rejected


@pytest.mark.parametrize("seed", [3, 11])
def test_batched_candidates_give_what_trying_them_one_by_one_gives(renderer, seed: int) -> None:
    """Strict rules (99% visible, no overlap at all) reject many candidates, so the batched loop
    has to drop speculative placements and rewind the random generator many times."""
    scene, geometry = scene_and_geometry("demo_kitchen_0001")
    params = CompositeParams(min_visible=0.99, max_overlap=0.0)
    expected, refusals, rejected = one_at_a_time(scene, geometry, 14, seed, renderer, params)
    assert rejected >= 5
    rng = np.random.default_rng(seed)
    composite = composite_on(scene, geometry, ASSETS, 14, rng, renderer, params=params)
    assert [p.asset.name for p in composite.placements] == [p.asset.name for p in expected]
    for got, want in zip(composite.placements, expected, strict=True):
        assert np.array_equal(got.pose, want.pose)
    assert composite.placement_refusals == refusals
