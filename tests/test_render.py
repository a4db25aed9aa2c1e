"""The pyrender backend against exact ray casting: pixel centres, depth, silhouettes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from scene3d.library import soda_can
from scene3d.objects import ObjectAsset
from scene3d.render import Lighting, PyrenderRenderer
from scene3d.synth.raycast import raycast

from tests_support import NYU, upright_at

# a square facing the camera (-z) once rotated
ANGLED_PLANE = ObjectAsset.from_mesh(
    "plane",
    "plane",
    trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 2, 1], [0, 3, 2]]),
)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0)])
def test_depth_matches_ray_casting_at_pixel_centres(renderer, axis) -> None:
    # a plane slanted along v, then along u: a sub-pixel shift shows up as depth error
    pose = trimesh.transformations.rotation_matrix(np.radians(50), axis)
    pose[:3, 3] = [0.0, 0.0, 1.5]
    out = renderer.render(NYU, ANGLED_PLANE, pose, Lighting())
    mesh = ANGLED_PLANE.mesh.copy()
    mesh.apply_transform(pose)
    truth = raycast(NYU, [mesh]).depth_m
    both = (out.depth_m > 0) & (truth > 0)
    interior = both[1:-1, 1:-1] & both[:-2, 1:-1] & both[2:, 1:-1]
    errors = np.abs(out.depth_m - truth)[1:-1, 1:-1][interior]
    # 2.6 mm of depth per pixel here: a quarter-pixel misalignment would show as 0.6 mm
    assert np.median(errors) < 1e-4
    assert np.percentile(errors, 99) < 3e-4


def test_can_silhouette_matches_ray_casting(renderer) -> None:
    can = soda_can()
    pose = upright_at((0.05, 0.2, 0.8))
    out = renderer.render(NYU, can, pose, Lighting())
    mesh = can.mesh.copy()
    mesh.apply_transform(pose)
    truth = raycast(NYU, [mesh]).depth_m > 0
    iou = (out.mask & truth).sum() / (out.mask | truth).sum()
    assert iou > 0.995


def test_colour_is_straight_alpha_and_lit(renderer) -> None:
    out = renderer.render(NYU, soda_can(), upright_at((0.0, 0.1, 0.6)), Lighting())
    assert out.alpha[~out.mask].max() < 1.0
    assert out.alpha[out.mask].mean() > 0.95
    # the red label renders red at full brightness (white material factor, not pyrender's 0.4 grey)
    label = out.rgb[out.mask & (out.alpha > 0.99)]
    assert label[:, 0].max() > 0.6
    assert np.all(out.rgb[out.alpha == 0] == 0)


def test_renderers_can_be_closed_in_any_order(renderer) -> None:
    # closing one renderer must not end another's context (EGL shares the display per process)
    other = PyrenderRenderer()
    first = other.render(NYU, soda_can(), upright_at((0.0, 0.1, 0.6)), Lighting())
    other.close()
    again = renderer.render(NYU, soda_can(), upright_at((0.0, 0.1, 0.6)), Lighting())
    np.testing.assert_array_equal(first.mask, again.mask)
    third = PyrenderRenderer()
    third.close()
