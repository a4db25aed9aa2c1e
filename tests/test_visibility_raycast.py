"""Whole composites against an independent Open3D ray cast of the same geometry.

A noise-free room whose table runs off the bottom of the image and carries two boxes,
so objects are hidden by the scene, by each other, and cut by the image border. Pixels
whose centre lies within 0.01 px of a silhouette (the ray cast answers differently 0.01 px
away) have no single true answer: masks are compared without them, and each box must hold
every pixel surely inside it and none surely outside.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from scene3d.camera import Intrinsics
from scene3d.geometry import analyse_scene
from scene3d.library import bottle, cereal_box, mug, soda_can
from scene3d.pipeline import CompositeParams
from scene3d.scene import Scene

from raycast import box, raycast
from scenes import NYU, camera_pose
from tests_support import composite_on

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)

WORLD_FROM_CAMERA = camera_pose((0.0, -0.2, 1.3), 40.0)
ROOM = [
    box((-3, -1, -0.1), (3, 5, 0.0)),  # floor
    box((-3, 3.0, 0), (3, 3.1, 2.6)),  # wall
    box((-1.5, 0.35, 0.0), (1.5, 1.6, 0.75)),  # table, its near edge below the image
    box((-0.2, 0.9, 0.75), (0.15, 1.05, 0.95)),  # boxes standing on it
    box((0.3, 0.6, 0.75), (0.5, 0.75, 0.82)),
]
ASSETS = [soda_can(0), mug(0), cereal_box(0), bottle(0)]
PAD_PX = 150


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def box_iou(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    w = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    h = max(0, min(ay + ah, by + bh) - max(ay, by))
    return w * h / (aw * ah + bw * bh - w * h)


def tight(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1] - cols[0] + 1), int(rows[-1] - rows[0] + 1)


def cast(intrinsics: Intrinsics, meshes: list) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first mesh hit per pixel (-1: none), and where that changes 0.01 px away."""
    first_hit = raycast(intrinsics, meshes, WORLD_FROM_CAMERA).mesh_index
    ambiguous = np.zeros(first_hit.shape, bool)
    for axis, step in (("cx", 0.01), ("cx", -0.01), ("cy", 0.01), ("cy", -0.01)):
        shifted = replace(intrinsics, **{axis: getattr(intrinsics, axis) + step})
        ambiguous |= raycast(shifted, meshes, WORLD_FROM_CAMERA).mesh_index != first_hit
    return first_hit, ambiguous


def within(box: tuple[int, int, int, int], inner: np.ndarray, outer: np.ndarray) -> bool:
    """Whether ``box`` holds the tight box of ``inner`` and lies inside that of ``outer``."""
    (x, y, w, h), (ix, iy, iw, ih), (ox, oy, ow, oh) = box, tight(inner), tight(outer)
    return ox <= x <= ix and oy <= y <= iy and ix + iw <= x + w <= ox + ow and iy + ih <= y + h <= oy + oh


def test_visibility_and_boxes_match_a_ray_cast_over_seeds(renderer) -> None:
    hits = raycast(NYU, ROOM, WORLD_FROM_CAMERA)
    down = np.linalg.inv(WORLD_FROM_CAMERA)[:3, :3] @ np.array([0.0, 0.0, -1.0])
    scene = Scene("raycast_room", np.full((480, 640, 3), 128, np.uint8), hits.depth_m, NYU, gravity=down)
    geometry = analyse_scene(scene)
    params = CompositeParams(blur_noise=False)
    truncated = occluded = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        composite = composite_on(scene, geometry, ASSETS, 6, rng, renderer, params=params)
        placed = []
        for placement in composite.placements:
            mesh = placement.asset.mesh.copy()
            mesh.apply_transform(WORLD_FROM_CAMERA @ placement.pose)
            placed.append(mesh)
        first_hit, ambiguous = cast(NYU, ROOM + placed)
        assert len(composite.annotations) == len(placed)
        for annotation, mesh in zip(composite.annotations, placed, strict=True):
            visible = first_hit == len(ROOM) + annotation.instance_id - 1
            hit_alone, ambiguous_alone = cast(NYU.padded(PAD_PX), [mesh])
            alone = hit_alone == 0
            assert not (alone[0].any() or alone[-1].any() or alone[:, 0].any() or alone[:, -1].any())
            total = int(alone.sum())
            in_image = int(alone[PAD_PX:-PAD_PX, PAD_PX:-PAD_PX].sum())
            assert abs(annotation.visib_fract - visible.sum() / total) <= 0.01
            assert abs(annotation.truncation - (1 - in_image / total)) <= 0.01
            clear = ~ambiguous
            assert iou(annotation.mask & clear, visible & clear) >= 0.99
            # each box holds every pixel surely inside, and no pixel surely outside
            assert within(annotation.bbox_xywh, visible & clear, visible | ambiguous)
            x, y, w, h = annotation.amodal_bbox_xywh
            amodal = (x + PAD_PX, y + PAD_PX, w, h)
            assert within(amodal, alone & ~ambiguous_alone, alone | ambiguous_alone)
            truncated += annotation.truncation > 0.05
            occluded += annotation.visib_fract < 1 - annotation.truncation - 0.05
    # the seeds exercise both kinds of hiding
    assert truncated >= 3 and occluded >= 3
