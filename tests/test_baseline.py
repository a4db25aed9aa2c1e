"""The 2D baseline's rules, one by one, on scenes whose depth and support pixels are known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from scene3d.baseline.paste import (
    PAPER_VARIANTS,
    RANDOM_SCALES,
    VIEW_FOCAL_PX,
    ObjectView,
    PasteParams,
    ViewParams,
    object_views,
    parse_variant,
    paste_composite,
    support_pixels,
    window_median_depth,
)
from scene3d.errors import InputError
from scene3d.library import soda_can
from scene3d.masks import overlap_share, tight_box
from scene3d.objects import sprite_asset
from scene3d.scene import Scene

from scenes import NYU

RGBA = np.zeros((40, 20, 4), np.uint8)
RGBA[..., :3] = (200, 30, 30)
RGBA[..., 3] = 255
CARD = sprite_asset("card", "card", RGBA, 0.2)


def flat_scene(depth_m: float = 2.0) -> Scene:
    rgb = np.tile(np.linspace(40, 200, 640, dtype=np.uint8)[None, :, None], (480, 1, 3))
    return Scene("flat", rgb, np.full((480, 640), depth_m, np.float32), NYU)


def table_mask() -> np.ndarray:
    mask = np.zeros((480, 640), bool)
    mask[300:420, 150:500] = True
    return mask


def view(median_depth_m: float = 1.0) -> tuple[ObjectView, ...]:
    """The card's training views: one photograph."""
    return (ObjectView(CARD, RGBA, median_depth_m),)


def test_the_eight_paper_variants_and_ours_parse() -> None:
    assert len(PAPER_VARIANTS) == 8 and "RP-SI-RS" in PAPER_VARIANTS and "SP-BL-SS" in PAPER_VARIANTS
    variant = parse_variant("sp-bl-sf")
    assert (variant.position, variant.blend, variant.scale, variant.name) == ("SP", "BL", "SF", "SP-BL-SF")
    with pytest.raises(InputError, match="unknown 2D variant 'SP-XX-SS'"):
        parse_variant("SP-XX-SS")


@pytest.mark.parametrize(("scale", "expected"), [("SS", 0.5), ("SF", 0.5 * 519.1649 / VIEW_FOCAL_PX)])
def test_ss_scales_by_the_view_depth_over_the_scene_depth(scale: str, expected: float) -> None:
    scene = flat_scene(2.0)
    composite = paste_composite(
        scene,
        [table_mask()],
        ["elevated"],
        [view(1.0)],
        parse_variant(f"SP-SI-{scale}"),
        np.random.default_rng(0),
    )
    (paste,) = composite.placements
    assert paste.depth_m == 2.0
    focal = np.sqrt(NYU.fx * NYU.fy)
    factor = 0.5 * (focal / VIEW_FOCAL_PX if scale == "SF" else 1.0)
    assert paste.scale == pytest.approx(factor) and paste.scale == pytest.approx(expected, rel=1e-3)
    assert paste.box_xywh[2:] == (round(20 * factor), round(40 * factor))


def test_ss_takes_the_median_of_a_21_pixel_window() -> None:
    depth = np.full((50, 50), 3.0, np.float32)
    depth[:, 25:] = 1.0
    depth[20:30, 20:22] = 0.0  # holes do not count
    assert window_median_depth(depth, 24, 25, 21) == 3.0  # 11 of the 21 columns are at 3 m ...
    assert window_median_depth(depth, 27, 25, 21) == 1.0  # ... and here 13 at 1 m
    assert window_median_depth(np.zeros((5, 5), np.float32), 2, 2, 21) == 0.0


def test_rs_draws_the_nine_factors_from_0_2_to_1() -> None:
    scene = flat_scene()
    seen = set()
    for seed in range(60):
        composite = paste_composite(
            scene,
            [table_mask()],
            ["elevated"],
            [view()],
            parse_variant("RP-SI-RS"),
            np.random.default_rng(seed),
        )
        seen.update(p.scale for p in composite.placements)
    assert seen == set(RANDOM_SCALES)
    assert RANDOM_SCALES == (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def test_sp_puts_bottom_centres_on_support_pixels_only_and_rp_anywhere() -> None:
    scene = flat_scene()
    floor = np.zeros((480, 640), bool)
    floor[430:, :] = True
    table = table_mask()
    allowed = support_pixels([table, floor], ["elevated", "floor"])
    np.testing.assert_array_equal(allowed, np.flatnonzero(table))  # the floor is excluded
    sp, rp = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        for variant, bases in (("SP-SI-RS", sp), ("RP-SI-RS", rp)):
            composite = paste_composite(
                scene, [table, floor], ["elevated", "floor"], [view()] * 3, parse_variant(variant), rng
            )
            bases += [p.base_px for p in composite.placements]
    assert len(sp) == 60 and all(table[v, u] for u, v in sp)
    assert sum(not table[v, u] for u, v in rp) > 20


def test_no_two_pasted_masks_overlap_by_more_than_40_percent() -> None:
    scene = flat_scene(1.0)
    small_table = np.zeros((480, 640), bool)
    small_table[300:330, 300:340] = True  # crowded: most positions overlap
    overlaps = []
    for seed in range(10):
        composite = paste_composite(
            scene,
            [small_table],
            ["elevated"],
            [view(1.0)] * 6,
            parse_variant("SP-SI-SS"),
            np.random.default_rng(seed),
        )
        masks = [p.mask for p in composite.placements]
        overlaps += [overlap_share(a, b) for i, a in enumerate(masks) for b in masks[:i]]
    assert overlaps and max(overlaps) <= 0.4
    assert max(overlaps) > 0.1  # the rule, not chance, keeps them apart


@pytest.mark.parametrize("update_boxes", [False, True])
def test_boxes_are_the_pasted_masks_unless_updated(update_boxes: bool) -> None:
    scene = flat_scene(1.0)
    params = PasteParams(max_overlap=1.0, update_boxes=update_boxes)
    for seed in range(30):
        composite = paste_composite(
            scene,
            [table_mask()],
            ["elevated"],
            [view(1.0)] * 4,
            parse_variant("SP-SI-SS"),
            np.random.default_rng(seed),
            params,
        )
        for annotation in composite.annotations:
            paste = composite.placements[annotation.instance_id - 1]
            np.testing.assert_array_equal(annotation.amodal_mask, paste.mask)
            expected = tight_box(annotation.mask) if update_boxes else tight_box(paste.mask)
            assert annotation.bbox_xywh == expected
            if annotation.visib_fract < 1 and not update_boxes:
                return  # a box that holds a part covered by a later object, as the paper has it
    assert update_boxes, "some seed must cover part of an earlier object"


def test_si_pastes_the_crop_and_bl_changes_only_the_pasted_pixels() -> None:
    scene = flat_scene(1.0)
    for name in ("SP-SI-SS", "SP-BL-SS"):
        composite = paste_composite(
            scene, [table_mask()], ["elevated"], [view(1.0)], parse_variant(name), np.random.default_rng(1)
        )
        pasted = composite.instances > 0
        np.testing.assert_array_equal(composite.rgb[~pasted], scene.rgb[~pasted])
        if name == "SP-SI-SS":
            assert np.all(composite.rgb[pasted] == (200, 30, 30))
        else:  # seamless cloning keeps the crop's (flat) gradients and takes the boundary's colour
            assert not np.all(composite.rgb[pasted] == (200, 30, 30))


@pytest.mark.slow
def test_mesh_views_cover_the_turntable_and_elevations_at_their_median_depth(renderer) -> None:
    can = soda_can(0)
    views = object_views(can, renderer)
    params = ViewParams()
    assert len(views) == params.yaws * len(params.elevations_deg) == 72
    assert [(v.yaw_deg, v.elevation_deg) for v in views[:2]] == [(0.0, 10.0), (15.0, 10.0)]
    assert {v.elevation_deg for v in views} == {10.0, 30.0, 50.0}
    front = views[0]
    h, w = front.rgba.shape[:2]
    # 0.122 m tall and 0.066 m wide at about 0.7 m with a 1108.5 px focal length
    assert h == pytest.approx(VIEW_FOCAL_PX * 0.122 / 0.7, rel=0.2)
    assert w == pytest.approx(VIEW_FOCAL_PX * 0.066 / 0.7, rel=0.2)
    assert 0.6 < front.median_depth_m < 0.7  # the can's front, short of its axis at 0.7 m
    assert front.rgba[-1, :, 3].max() > 0 and front.rgba[0, :, 3].max() > 0

    def differ(a: ObjectView, b: ObjectView) -> float:
        size = (min(a.rgba.shape[1], b.rgba.shape[1]), min(a.rgba.shape[0], b.rgba.shape[0]))
        colour = [cv2.resize(v.rgba[..., :3], size).astype(int) for v in (a, b)]
        return float(np.abs(colour[0] - colour[1]).mean())

    # turning the can shows another part of its print; from higher up its lid shows
    assert differ(front, views[params.yaws // 4]) > 5
    assert differ(front, views[2 * params.yaws]) > 5
    assert differ(front, views[0]) == 0
    (sprite_view,) = object_views(CARD, renderer)
    assert sprite_view.median_depth_m == pytest.approx(VIEW_FOCAL_PX * 0.2 / 40)
