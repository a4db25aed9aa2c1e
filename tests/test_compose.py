"""Z-test rule, depth-hole policies and blending."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from scene3d.compose import (
    BLENDERS,
    FeatherBlender,
    HolePolicy,
    Layer,
    OcclusionParams,
    PoissonBlender,
    composite_depth,
)
from scene3d.sensor import fill_depth_holes

from tests_support import visible_instances


def test_tolerance_grows_with_depth() -> None:
    params = OcclusionParams()
    near, far = params.tolerance_m(np.array([0.5, 4.0]))
    assert near == pytest.approx(0.01)
    assert far == pytest.approx(3 * (0.0012 + 0.0019 * 3.6**2))


def test_object_in_front_is_visible_and_behind_is_hidden() -> None:
    scene = np.full((1, 4), 2.0, np.float32)
    obj = np.array([[1.5, 2.005, 2.02, 0.0]], np.float32)
    instances = visible_instances(scene, [obj], OcclusionParams())
    # in front; behind but within the 1 cm tolerance; 2 cm behind; absent
    assert instances.tolist() == [[1, 1, 0, 0]]


@pytest.mark.parametrize(
    ("policy", "expected"),
    [(HolePolicy.FILL, [[0, 1]]), (HolePolicy.TRANSPARENT, [[1, 1]]), (HolePolicy.OCCLUDING, [[0, 0]])],
)
def test_hole_policies(policy: HolePolicy, expected: list) -> None:
    # readings of 1 m and 3 m with two holes between them; an object at 2 m across all four pixels
    scene = np.array([[1.0, 0.0, 0.0, 3.0]], np.float32)
    got = visible_instances(scene, [np.full((1, 4), 2.0, np.float32)], OcclusionParams(hole_policy=policy))
    # FILL: hole 1's nearest reading is 1 m (hides the object), hole 2's is 3 m (reveals it)
    assert got[:, 1:3].tolist() == expected
    assert got[0, 0] == 0 and got[0, 3] == 1


def test_fill_takes_the_nearest_reading() -> None:
    depth = np.array([[1.0, 0.0, 0.0, 0.0, 3.0]], np.float32)
    np.testing.assert_array_equal(fill_depth_holes(depth), [[1.0, 1.0, 1.0, 3.0, 3.0]])


def test_nearer_object_wins_each_pixel() -> None:
    scene = np.full((2, 2), 5.0, np.float32)
    a = np.array([[1.0, 2.0], [0.0, 3.0]], np.float32)
    b = np.array([[1.5, 1.5], [2.0, 0.0]], np.float32)
    instances = visible_instances(scene, [a, b], OcclusionParams())
    assert instances.tolist() == [[1, 2], [2, 1]]
    np.testing.assert_array_equal(composite_depth(scene, instances, [a, b]), [[1.0, 1.5], [2.0, 3.0]])


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.float32, (12, 16), elements=st.sampled_from([0.0, 0.8, 1.5, 3.0])),
    st.lists(
        hnp.arrays(np.float32, (12, 16), elements=st.sampled_from([0.0, 0.7, 1.2, 2.9, 3.5])), max_size=4
    ),
    st.sampled_from(list(HolePolicy)),
)
def test_visibility_invariants(scene: np.ndarray, objects: list[np.ndarray], policy: HolePolicy) -> None:
    if not np.any(scene > 0):
        scene[0, 0] = 1.0
    params = OcclusionParams(hole_policy=policy)
    instances = visible_instances(scene, objects, params)
    tolerance = params.tolerance_m(scene)
    for index, depth in enumerate(objects):
        mine = instances == index + 1
        assert np.all(depth[mine] > 0)
        readings = mine & (scene > 0)
        assert np.all(depth[readings] <= scene[readings] + tolerance[readings])
        for other_index, other in enumerate(objects):
            if other_index != index:
                both = mine & (other > 0) & (instances != other_index + 1)
                assert np.all(depth[both] <= other[both])


def test_feather_blend_touches_only_visible_pixels() -> None:
    rng = np.random.default_rng(0)
    background = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
    instances = np.zeros((20, 30), np.int32)
    instances[5:15, 5:20] = 1
    layer = Layer(np.ones((20, 30, 3), np.float32), np.ones((20, 30), np.float32))
    out = FeatherBlender(feather_px=2.0).blend(background, [layer], instances)
    np.testing.assert_array_equal(out[instances == 0], background[instances == 0])
    # two pixels in, the object is opaque; on the outline it is half mixed
    assert np.all(out[7:13, 7:18] == 255)
    edge = out[5, 10].astype(int)
    assert np.all(np.abs(edge - (background[5, 10].astype(int) + 255) / 2) <= 1)


@pytest.mark.parametrize("name", sorted(BLENDERS))
def test_every_blender_changes_only_visible_pixels(name: str) -> None:
    rng = np.random.default_rng(1)
    background = cv2.GaussianBlur(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), (0, 0), 2)
    instances = np.zeros((60, 80), np.int32)
    cv2.circle(instances, (30, 30), 14, 1, -1)
    cv2.rectangle(instances, (50, 20), (79, 59), 2, -1)  # truncated by the image border
    stripes = (np.arange(80) // 4 % 2).astype(np.float32)[None, :, None] * np.ones((60, 1, 1), np.float32)
    red = np.concatenate([0.5 + 0.4 * stripes, 0.1 + 0 * stripes, 0.1 + 0 * stripes], axis=2)
    layers = [
        Layer(red, np.ones((60, 80), np.float32)),
        Layer(np.full((60, 80, 3), [0.1, 0.2, 0.9], np.float32), np.ones((60, 80), np.float32)),
    ]
    blender = BLENDERS[name]()
    out = blender.blend(background, layers, instances)
    assert out.dtype == np.uint8 and out.shape == background.shape
    np.testing.assert_array_equal(out[instances == 0], background[instances == 0])
    np.testing.assert_array_equal(out, blender.blend(background, layers, instances))
    # the disc's stripes survive every blending: Poisson keeps the gradients, the others the colour
    row = out[30, 22:38, 0].astype(int)
    assert row.max() - row.min() > 60
    if name != "poisson":
        assert out[30, 30, 0] > out[30, 30, 2] + 60


def test_poisson_cloning_of_the_background_itself_changes_nothing() -> None:
    background = np.tile(np.linspace(40, 200, 80, dtype=np.float32), (60, 1))
    background = np.dstack([background] * 3).astype(np.uint8)
    instances = np.zeros((60, 80), np.int32)
    instances[20:40, 20:50] = 1
    same = Layer(background.astype(np.float32) / 255.0, np.ones((60, 80), np.float32))
    out = PoissonBlender().blend(background, [same], instances)
    assert np.abs(out.astype(int) - background.astype(int)).max() <= 2
