"""The pyrender backend against exact ray casting: pixel centres, depth, silhouettes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from scene3d.library import bowl, cereal_box, soda_can
from scene3d.objects import ObjectAsset
from scene3d.render import MAX_PASS_WIDTH_PX, Lighting, PyrenderRenderer, pass_groups

from raycast import raycast
from tests_support import NYU, upright_at

# a square facing the camera (-z) once rotated
ANGLED_PLANE = ObjectAsset.from_mesh(
    "plane",
    "plane",
    trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 2, 1], [0, 3, 2]]),
)


@pytest.mark.parametrize("antialias", [False, True])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0)])
def test_depth_matches_ray_casting_at_pixel_centres(renderer, axis, antialias) -> None:
    # a plane slanted along v, then along u: a sub-pixel shift shows up as depth error
    pose = trimesh.transformations.rotation_matrix(np.radians(50), axis)
    pose[:3, 3] = [0.0, 0.0, 1.5]
    out = renderer.render(NYU, ANGLED_PLANE, pose, Lighting(), antialias)
    mesh = ANGLED_PLANE.mesh.copy()
    mesh.apply_transform(pose)
    truth = raycast(NYU, [mesh]).depth_m
    both = (out.depth_m > 0) & (truth > 0)
    interior = both[1:-1, 1:-1] & both[:-2, 1:-1] & both[2:, 1:-1]
    errors = np.abs(out.depth_m - truth)[1:-1, 1:-1][interior]
    # 2.6 mm of depth per pixel here: a quarter-pixel misalignment would show as 0.6 mm
    assert np.median(errors) < 1e-4
    assert np.percentile(errors, 99) < 3e-4


@pytest.mark.parametrize("antialias", [False, True])
def test_can_silhouette_matches_ray_casting(renderer, antialias) -> None:
    can = soda_can()
    pose = upright_at((0.05, 0.2, 0.8))
    out = renderer.render(NYU, can, pose, Lighting(), antialias)
    mesh = can.mesh.copy()
    mesh.apply_transform(pose)
    truth = raycast(NYU, [mesh]).depth_m > 0
    iou = (out.mask & truth).sum() / (out.mask | truth).sum()
    assert iou > 0.995


@pytest.mark.parametrize("antialias", [False, True])
def test_colour_is_straight_alpha_and_lit(renderer, antialias) -> None:
    out = renderer.render(NYU, soda_can(), upright_at((0.0, 0.1, 0.6)), Lighting(), antialias)
    edge = (out.alpha > 0) & (out.alpha < 1)
    if antialias:  # coverage between 0 and 1 along the outline, on both sides of it
        assert edge[out.mask].any() and edge[~out.mask].any()
        assert out.alpha[out.mask].mean() > 0.95
    else:  # one sample per pixel: the coverage is the mask
        assert not edge.any()
        assert np.array_equal(out.alpha == 1, out.mask)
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


def test_pass_groups_keep_order_and_width() -> None:
    assert pass_groups([]) == []
    assert pass_groups([100, 200, 300], 300) == [[0, 1], [2]]
    assert pass_groups([500, 10, 10], 300) == [[0], [1, 2]]  # a canvas over the width goes alone
    widths = [37, 250, 120, 300, 1, 299]
    groups = pass_groups(widths, 300)
    assert [i for g in groups for i in g] == list(range(len(widths)))
    assert all(sum(widths[i] for i in g) <= 300 or len(g) == 1 for g in groups)


@pytest.mark.parametrize("antialias", [False, True])
def test_a_batch_renders_each_object_as_rendering_it_alone(renderer, antialias) -> None:
    """Canvases of different sizes side by side in one pass (the same asset twice, and enough
    width for a second pass) hold what each canvas rendered alone holds: the same silhouette,
    depth within the depth buffer's precision, colour within one level of 255."""
    can, box = soda_can(), cereal_box(1)
    wide = MAX_PASS_WIDTH_PX // 2 + 8
    jobs = [
        (NYU.window(250, 150, 140, 200), can, upright_at((0.0, 0.1, 0.8))),
        (NYU.window(300, 200, 60, 200), bowl(0), upright_at((0.02, 0.1, 1.4))),
        (NYU.window(230, 130, 140, 200), can, upright_at((0.01, 0.12, 0.9))),
        (NYU.window(-wide // 2, 0, wide, 480), box, upright_at((0.1, 0.15, 1.1))),
        (NYU.window(-wide // 2, 0, wide, 480), box, upright_at((-0.1, 0.15, 1.3))),
    ]
    batch = renderer.render_batch(jobs, Lighting(), antialias)
    for (k, asset, pose), together in zip(jobs, batch, strict=True):
        alone = renderer.render_batch([(k, asset, pose)], Lighting(), antialias)[0]
        assert together.depth_m.shape == (k.height, k.width)
        assert together.mask.any()
        assert np.array_equal(together.mask, alone.mask)
        assert np.abs(together.depth_m - alone.depth_m).max() < 1e-4
        differs = np.abs(together.rgb - alone.rgb).max(axis=2) > 1.5 / 255
        assert differs.mean() < 1e-3
