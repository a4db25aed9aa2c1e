"""The held-out test rooms: objects ray traced into a procedural room, annotated from the ray cast."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scene3d.annotate import tight_box
from scene3d.io.catalog import load_objects

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def test_objects_ray_traced_into_a_held_out_view_are_annotated_exactly(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(TOOLS))
    import heldout_rooms

    rng = np.random.default_rng(7)
    view = heldout_rooms.held_out_view(heldout_rooms.ROOMS["office"](), rng, "test_office")
    original = heldout_rooms.ROOMS["office"]().camera
    assert view.camera != original and abs(view.camera.yaw_deg - original.yaw_deg) <= 10
    composite = heldout_rooms.room_with_objects(view, load_objects(["soda_can_2", "mug_3"]), 4, rng)
    assert len(composite.placements) == 4 and len(composite.annotations) >= 3
    seen = np.zeros(composite.instances.shape, int)
    for annotation in composite.annotations:
        np.testing.assert_array_equal(annotation.mask, composite.instances == annotation.instance_id)
        assert annotation.bbox_xywh == tight_box(annotation.mask)
        assert not np.any(annotation.mask & ~annotation.amodal_mask)  # visible pixels are the object's
        assert 0 < annotation.visib_fract <= 1 - annotation.truncation + 1e-9
        assert annotation.category in {"can", "mug"}
        seen += annotation.mask
        # the object is in the picture: its pixels are not the empty room's wall-and-desk colours
        assert composite.rgb[annotation.mask].std(axis=0).max() > 3
    assert seen.max() == 1
    # the depth sees the objects too: where one is visible, the depth is its distance, not the desk's
    for annotation in composite.annotations:
        placement = composite.placements[annotation.instance_id - 1]
        depth = composite.depth_m[annotation.mask]
        readings = depth[depth > 0]
        if readings.size > 20:
            assert abs(np.median(readings) - placement.pose[2, 3]) < 0.15
