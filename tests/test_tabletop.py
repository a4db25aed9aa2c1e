"""Tabletop test views: cameras where the protocol puts them, objects stood by an independent
sampler, ray traced into the room and annotated exactly."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from scene3d.io.catalog import load_objects
from scene3d.masks import tight_box
from scene3d.synth.demo_rooms import SCENES
from scene3d.synth.tabletop import (
    TabletopParams,
    stand_objects,
    surface_rects,
    tabletop_view,
    trace_view,
    world_from_camera,
)

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)

ROOMS = {scene_id.split("_")[1]: maker for scene_id, maker in SCENES.items()}


def test_the_test_set_sampler_imports_nothing_of_the_compositors_placement() -> None:
    code = "import sys, scene3d.synth.tabletop; print(sorted(m for m in sys.modules if 'placement' in m))"
    printed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert printed.strip() == "[]"


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_tabletop_cameras_stand_at_the_protocol_distance_and_height(room: str) -> None:
    spec = ROOMS[room]()
    params = TabletopParams()
    rng = np.random.default_rng(3)
    for index in range(6):
        view = tabletop_view(spec, rng, f"t_{index}")
        camera = np.array(view.spec.camera.position)
        horizontal = np.hypot(*(camera - view.target_m)[:2])
        assert params.distance_m[0] - 1e-3 <= horizontal <= params.distance_m[1] + 1e-3
        assert params.height_m[0] - 1e-3 <= camera[2] - view.surface.top_m <= params.height_m[1] + 1e-3
        rect = view.surface
        assert rect in surface_rects(spec)
        assert (
            rect.lo_xy[0] < view.target_m[0] < rect.hi_xy[0]
            and rect.lo_xy[1] < view.target_m[1] < rect.hi_xy[1]
        )
        # the optical axis passes through the point looked at
        axis = world_from_camera(view.spec.camera)[:3, 2]
        towards = (view.target_m - camera) / np.linalg.norm(view.target_m - camera)
        assert axis @ towards > np.cos(np.radians(0.1))
        assert view.spec.scene_id == f"t_{index}" and view.spec.seed != spec.seed


@pytest.mark.parametrize("lying", [False, True])
def test_objects_stand_on_the_surface_apart_and_are_annotated_from_the_ray_cast(lying: bool) -> None:
    rng = np.random.default_rng(11)
    view = tabletop_view(ROOMS["office"](), rng, "t_office")
    assets = load_objects(["soda_can_0", "mug_0", "bottle_0"])
    objects = stand_objects(view, assets, 5, rng, lying)
    assert len(objects) == 5
    rect = view.surface
    for standing in objects:
        vertices = standing.mesh_world.vertices
        assert vertices[:, 2].min() == pytest.approx(rect.top_m, abs=1e-6)  # resting on the top
        assert np.all(vertices[:, :2] >= np.array(rect.lo_xy) - 1e-6)
        assert np.all(vertices[:, :2] <= np.array(rect.hi_xy) + 1e-6)
        upright = standing.world_from_object[:3, 2] @ [0.0, 0.0, 1.0]
        assert (upright < 0.99) if lying else upright == pytest.approx(1.0)
    composite = trace_view(view.spec, objects)
    assert len(composite.annotations) >= 3
    seen = np.zeros(composite.instances.shape, int)
    for annotation in composite.annotations:
        np.testing.assert_array_equal(annotation.mask, composite.instances == annotation.instance_id)
        assert annotation.bbox_xywh == tight_box(annotation.mask)
        assert not np.any(annotation.mask & ~annotation.amodal_mask)  # visible pixels are the object's
        assert 0 < annotation.visib_fract <= 1 - annotation.truncation + 1e-9
        seen += annotation.mask
        assert composite.rgb[annotation.mask].std(axis=0).max() > 3  # textured, not the empty desk
    assert seen.max() == 1
    # the depth sees the objects: where one is visible, the depth is its distance, not the desk's
    for annotation in composite.annotations:
        depth = composite.depth_m[annotation.mask]
        readings = depth[depth > 0]
        if readings.size > 20:
            assert abs(np.median(readings) - annotation.translation_m[2]) < 0.15
