import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pycocotools import mask as mask_utils

from scene3d.annotate import MIN_VISIB_FRACT, annotate, visibility_fraction
from scene3d.masks import paste_window, silhouette, tight_box
from scene3d.writers.coco import coco_annotation, encode_rle


@given(hnp.arrays(bool, (9, 13)))
def test_tight_box_agrees_with_pycocotools(mask: np.ndarray) -> None:
    if not mask.any():
        return
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    assert list(tight_box(mask)) == mask_utils.toBbox(rle).astype(int).tolist()
    decoded = mask_utils.decode({"size": [9, 13], "counts": encode_rle(mask)["counts"].encode()})
    np.testing.assert_array_equal(decoded.astype(bool), mask)
    # given the mask's box (tight, or any larger one, even past the border), the same RLE
    x, y, w, h = tight_box(mask)
    for box in [(x, y, w, h), (x - 3, y - 2, w + 5, h + 9), (-1, -1, 20, 20)]:
        assert encode_rle(mask, box) == encode_rle(mask)


def test_amodal_box_counts_the_off_image_part() -> None:
    instances = np.zeros((4, 6), np.int32)
    instances[1:3, 0:2] = 1
    amodal = np.zeros((4 + 4, 6 + 4), bool)  # padded by 2 pixels per side
    amodal[3:5, 0:4] = True  # image columns -2..1: half of it is off the image
    (annotation,) = annotate(
        instances, [silhouette(amodal, (-2, -2), (4, 6))], [("can_0", "can")], [np.eye(4)]
    )
    assert annotation.bbox_xywh == (0, 1, 2, 2)
    assert annotation.amodal_bbox_xywh == (-2, 1, 4, 2)
    assert annotation.px_count_all == 8
    assert annotation.visib_fract == 0.5
    assert annotation.truncation == 0.5
    np.testing.assert_array_equal(annotation.amodal_mask, amodal[2:6, 2:8])


def test_fully_hidden_objects_get_no_annotation() -> None:
    instances = np.zeros((4, 6), np.int32)
    amodal = np.ones((4, 6), bool)
    assert annotate(instances, [silhouette(amodal, (0, 0), (4, 6))], [("can_0", "can")], [np.eye(4)]) == []
    assert visibility_fraction(0, 0) == 0.0


def test_barely_visible_objects_are_flagged_ignore_in_coco() -> None:
    instances = np.zeros((10, 10), np.int32)
    instances[0, 0] = 1
    instances[5:9, 5:9] = 2
    amodal_small, amodal_full = np.zeros((10, 10), bool), np.zeros((10, 10), bool)
    amodal_small[0:5, 0:5] = True  # 1 of 25 pixels visible
    amodal_full[5:9, 5:9] = True
    names = [("a", "thing"), ("b", "thing")]
    hidden, seen = annotate(
        instances,
        [silhouette(amodal_small, (0, 0), (10, 10)), silhouette(amodal_full, (0, 0), (10, 10))],
        names,
        [np.eye(4)] * 2,
    )
    low = coco_annotation(hidden, 1, 0, 1, MIN_VISIB_FRACT)
    high = coco_annotation(seen, 2, 0, 1, MIN_VISIB_FRACT)
    assert (low["ignore"], low["iscrowd"], low["visib_fract"]) == (True, 1, 0.04)
    assert (high["ignore"], high["iscrowd"], high["truncation"]) == (False, 0, 0.0)


@given(
    hnp.arrays(np.int16, st.tuples(st.integers(1, 9), st.integers(1, 9))),
    st.integers(-12, 12),
    st.integers(-12, 12),
)
def test_paste_window_is_a_crop_of_the_canvas_placed_on_a_large_sheet(
    canvas: np.ndarray, x0: int, y0: int
) -> None:
    sheet = np.zeros((40, 40), canvas.dtype)  # image pixel (0, 0) at sheet pixel (15, 15)
    sheet[15 + y0 : 15 + y0 + canvas.shape[0], 15 + x0 : 15 + x0 + canvas.shape[1]] = canvas
    np.testing.assert_array_equal(paste_window(canvas, (x0, y0), (5, 7)), sheet[15:20, 15:22])
