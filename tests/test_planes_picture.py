"""The planes picture: every surface's label readable, none covering another."""

from __future__ import annotations

import numpy as np

from scene3d.reports.planes import _label_box


def test_labels_of_surfaces_around_one_spot_do_not_cover_each_other() -> None:
    taken = [(0, 0, 300, 30)]  # the gravity line at the top left
    boxes = []
    for index in range(5):  # five surfaces whose pixels all lie around the same spot, room for three
        mask = np.zeros((240, 320), bool)
        mask[100 + index : 160, 60 + 10 * index : 260] = True
        box = _label_box(f"elevated 0.7{index} m 0.2{index} m2", mask, taken)
        x, y, w, h = box
        assert x >= 0 and y >= 0 and x + w <= 320 and y + h <= 240
        if index < 3:
            assert mask[y + h // 2, x + w // 2]  # centred on a pixel of its own surface
        for a, b, c, d in taken:
            assert x + w <= a or a + c <= x or y + h <= b or b + d <= y, (box, (a, b, c, d))
        taken.append(box)
        boxes.append(box)
    assert len(set(boxes)) == 5
