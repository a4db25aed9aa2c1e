"""The committed demo kitchen is exactly what scene3d.synth.demo_rooms (tools/make_demo_scene.py) makes."""

from __future__ import annotations

import numpy as np
import pytest

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_scene
from scene3d.synth.demo_rooms import make_scene


@pytest.mark.slow
def test_generator_reproduces_the_committed_scene() -> None:
    made = make_scene()
    committed = load_scene("demo_kitchen_0001")
    np.testing.assert_array_equal(made.rgb, committed.rgb)
    np.testing.assert_allclose(made.depth_m, committed.depth_m, atol=0.0005 + 1e-6)
    np.testing.assert_array_equal(made.labels, committed.labels)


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
