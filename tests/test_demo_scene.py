"""The committed demo kitchen is what scene3d.synth.demo_rooms (tools/make_demo_scene.py) makes,
on any x86-64 CPU (see docs/testing.md, "Determinism"): labels exact, colour and depth within a
rounding step on a tiny share of pixels."""

from __future__ import annotations

import numpy as np
import pytest

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_scene
from scene3d.scene import Scene
from scene3d.synth.demo_rooms import make_scene

ROUNDING_SHARE = 0.0005
"""The most pixels (a share: 154 of 640x480) whose colour or depth may differ by a rounding step
between CPUs (numpy's, Embree's and OpenCV's SIMD paths); one CPU gives the same bytes."""
MAX_LEVELS = 2
"""The most a colour channel may differ (levels of 255) on those pixels."""
MAX_DEPTH_STEP_M = 0.002 + 1e-6
"""The most a depth reading may differ (the depth is quantised to 1 mm) on those pixels."""
MAX_HOLE_FLIPS = 0.0001
"""The most pixels (a share: 30 of 640x480) that may be a hole in one and a reading in the other."""


def assert_same_scene_within_rounding(made: Scene, committed: Scene) -> None:
    """``made`` is ``committed`` up to the rounding steps another CPU may take: the same labels
    and camera exactly, colour and depth exact but on a tiny share of pixels, which differ by a
    rounding step (a few levels, a few mm), and holes where they were but on a few pixels."""
    assert made.rgb.shape == committed.rgb.shape and made.depth_m.shape == committed.depth_m.shape
    assert made.intrinsics == committed.intrinsics
    np.testing.assert_array_equal(made.labels, committed.labels)
    np.testing.assert_allclose(made.gravity, committed.gravity, atol=1e-9)
    pixels = made.rgb.shape[0] * made.rgb.shape[1]
    colour = np.abs(made.rgb.astype(np.int16) - committed.rgb.astype(np.int16)).max(axis=2)
    assert colour.max() <= MAX_LEVELS, f"a colour differs by {colour.max()} levels"
    assert np.count_nonzero(colour) <= ROUNDING_SHARE * pixels, f"{np.count_nonzero(colour)} colours differ"
    made_holes, committed_holes = made.depth_m == 0, committed.depth_m == 0
    flips = np.count_nonzero(made_holes != committed_holes)
    assert flips <= MAX_HOLE_FLIPS * pixels, f"{flips} pixels are a hole in one and a reading in the other"
    both = ~made_holes & ~committed_holes
    depth = np.abs(made.depth_m.astype(np.float64) - committed.depth_m.astype(np.float64))[both]
    assert depth.max() <= MAX_DEPTH_STEP_M, f"a depth differs by {depth.max() * 1000:.1f} mm"
    assert np.count_nonzero(depth > 1e-6) <= ROUNDING_SHARE * pixels, (
        f"{np.count_nonzero(depth > 1e-6)} depths differ"
    )


@pytest.mark.slow
def test_generator_reproduces_the_committed_scene() -> None:
    assert_same_scene_within_rounding(make_scene(), load_scene("demo_kitchen_0001"))


def test_demo_kitchen_has_labelled_support_surfaces_at_counter_height() -> None:
    scene = load_scene("demo_kitchen_0001")
    assert scene.gravity is not None
    assert 0.03 < (~scene.valid_depth).mean() < 0.1
    geometry = analyse_scene(scene)
    floor_height = max(s.camera_height_m for s in geometry.surfaces)
    tops = [s for s in geometry.targets if s.area_m2 > 0.5]
    assert {s.label for s in tops} == {"counter", "table"}
    for surface in tops:
        assert abs((floor_height - surface.camera_height_m) - 0.90) < 0.01
