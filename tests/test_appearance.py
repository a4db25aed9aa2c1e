"""Colour matching, contact shadows and sensor effects, against known images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from scene3d.appearance import (
    BlurNoiseParams,
    ShadowParams,
    apply_gains,
    blur_noise_profile,
    colour_gains,
    distance_to_convex_polygon,
    estimate_blur_sigma_px,
    estimate_noise_sigma,
    gray,
    match_blur_noise,
    shadow_factors,
)
from scene3d.compose import Layer


def test_colour_match_moves_an_object_towards_its_surroundings() -> None:
    background = np.zeros((40, 40, 3), np.uint8)
    background[...] = (200, 150, 100)
    instances = np.zeros((40, 40), np.int32)
    instances[10:30, 10:30] = 1
    grey = Layer(np.full((40, 40, 3), 0.5, np.float32), np.ones((40, 40), np.float32))

    def matched(strength: float) -> list[Layer]:  # as scene3d.pipeline matches the layers' colour
        return apply_gains([grey], colour_gains(background, [grey], instances, strength))

    (unchanged,) = matched(0.0)
    assert unchanged is grey
    (full,) = matched(1.0)
    np.testing.assert_allclose(full.rgb[20, 20], np.array([200, 150, 100]) / 255.0, atol=1e-3)
    (partial,) = matched(0.3)
    expected = 0.5 * ((np.array([200, 150, 100]) / 255.0 + 1e-3) / (0.5 + 1e-3)) ** 0.3
    np.testing.assert_allclose(partial.rgb[20, 20], expected, atol=1e-4)
    np.testing.assert_array_equal(partial.alpha, grey.alpha)


def test_contact_shadow_is_darkest_under_the_footprint_and_fades_with_distance() -> None:
    shape = (50, 60)
    indices = np.arange(shape[0] * shape[1])
    rows, cols = np.divmod(indices, shape[1])
    uv = np.stack([cols * 0.01, rows * 0.01], axis=1)  # 1 cm per pixel
    surface = indices[rows >= 10]  # the top 10 rows are not on the surface
    footprint = np.array(shapely.Point(0.3, 0.3).buffer(0.05, 64).exterior.coords)[:-1]

    def light(strength: float) -> np.ndarray:
        """The light factor image (H, W): 1 where the shadow does not reach."""
        image = np.ones(shape[0] * shape[1], np.float32)
        near, factor = shadow_factors(uv[surface], footprint, 0.02, strength)
        # the pixels' order by u (as PlacementSpace keeps it) gives the very same answer
        order = np.argsort(uv[surface][:, 0], kind="stable")
        fast = shadow_factors(uv[surface], footprint, 0.02, strength, (order, uv[surface][order, 0]))
        assert np.array_equal(fast[0], near) and np.array_equal(fast[1], factor)
        image[surface[near]] = factor
        return image.reshape(shape)

    shadow = light(0.5)
    assert shadow[30, 30] == pytest.approx(0.5)  # under the footprint: full strength
    # 3 cm outside the 5 cm disc: 1 - 0.5 exp(-0.5 (3 / 2)^2)
    assert shadow[30, 38] == pytest.approx(1 - 0.5 * np.exp(-0.5 * 1.5**2), abs=1e-4)
    assert np.all(shadow[:10] == 1.0)  # off the surface
    assert shadow[30, 0] == 1.0  # beyond three fall-off lengths
    assert np.all(np.diff(shadow[30, 35:45]) >= 0)
    assert np.all(light(0.0) == 1.0)


def test_shadow_falloff_scales_with_the_object() -> None:
    params = ShadowParams(softness=0.4, min_falloff_m=0.005)
    assert params.falloff_m(0.05) == pytest.approx(0.02)
    assert params.falloff_m(0.001) == pytest.approx(0.005)


def checkerboard(size: int = 160, square: int = 20) -> np.ndarray:
    rows, cols = np.indices((size, size))
    return (((rows // square + cols // square) % 2) * 0.6 + 0.2).astype(np.float32)


@pytest.mark.parametrize("sigma", [1.0, 1.5, 2.0])
def test_blur_estimate_recovers_a_known_blur(sigma: float) -> None:
    board = checkerboard()
    blurred = cv2.GaussianBlur(board, (0, 0), sigma)
    sharp_estimate = estimate_blur_sigma_px(board)
    assert 0.5 < sharp_estimate < 0.9
    # the estimate is the effective edge width: the applied blur plus the sampling of a sharp edge
    assert estimate_blur_sigma_px(blurred) == pytest.approx(np.hypot(sigma, sharp_estimate), rel=0.15)


@pytest.mark.parametrize("sigma", [0.01, 0.03])
def test_noise_estimate_recovers_known_noise_on_a_textured_image(sigma: float) -> None:
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(checkerboard(), (0, 0), 1.2)
    noisy = image + rng.normal(0.0, sigma, image.shape).astype(np.float32)
    assert estimate_noise_sigma(image) < 0.004
    assert estimate_noise_sigma(noisy) == pytest.approx(sigma, rel=0.2)


def test_sensor_matching_gives_objects_the_background_blur_and_noise() -> None:
    rng = np.random.default_rng(1)
    board = checkerboard()
    blur, noise = 1.6, 0.02
    noisy = cv2.GaussianBlur(board, (0, 0), blur) + rng.normal(0.0, noise, board.shape).astype(np.float32)
    background = np.clip(np.round(np.dstack([noisy] * 3) * 255), 0, 255).astype(np.uint8)
    instances = np.zeros(board.shape, np.int32)
    instances[40:120, 40:120] = 1
    sharp_object = Layer(np.dstack([board] * 3), np.ones(board.shape, np.float32))
    profile = blur_noise_profile(background)
    assert profile.blur_sigma_px == pytest.approx(np.hypot(blur, estimate_blur_sigma_px(board)), rel=0.15)
    assert profile.noise_sigma == pytest.approx(noise, rel=0.2)
    (matched,) = match_blur_noise([sharp_object], instances, profile, np.random.default_rng(2))
    inside = instances == 1
    composite = gray(matched.rgb)
    assert estimate_blur_sigma_px(composite, inside) == pytest.approx(profile.blur_sigma_px, rel=0.25)
    assert estimate_noise_sigma(composite, inside) == pytest.approx(noise, rel=0.25)
    # the noise is confined to the box of the visible pixels
    (blurred_only,) = match_blur_noise(
        [sharp_object], instances, profile, np.random.default_rng(2), BlurNoiseParams(noise=False)
    )
    outside = np.ones(board.shape, bool)
    outside[40:120, 40:120] = False
    np.testing.assert_array_equal(matched.rgb[outside], blurred_only.rgb[outside])
    assert not np.array_equal(matched.rgb[inside], blurred_only.rgb[inside])


CENTIMETRES = st.integers(-200, 200).map(lambda v: v / 100)  # shapely itself fails on subnormals


@pytest.mark.slow
@given(
    hnp.arrays(np.float64, (7, 2), elements=CENTIMETRES.filter(lambda v: abs(v) <= 1)),
    hnp.arrays(np.float64, (30, 2), elements=CENTIMETRES),
)
def test_distance_to_a_convex_polygon_agrees_with_shapely(corners: np.ndarray, points: np.ndarray) -> None:
    hull = shapely.MultiPoint(corners).convex_hull
    outline = (
        np.array(hull.exterior.coords)[:-1] if isinstance(hull, shapely.Polygon) else np.array(hull.coords)
    )
    expected = shapely.distance(hull, shapely.points(points))
    np.testing.assert_allclose(distance_to_convex_polygon(points, outline), expected, atol=1e-9)


def test_a_contact_shadow_crosses_onto_other_pieces_of_the_same_plane() -> None:
    from types import SimpleNamespace

    from scene3d.appearance import contact_shadowed

    shape = (40, 60)
    indices = np.arange(shape[0] * shape[1])
    rows, cols = np.divmod(indices, shape[1])
    uv = np.stack([cols * 0.01, rows * 0.01], axis=1)  # 1 cm per pixel, plane coordinates = (x, y)
    plane = SimpleNamespace(
        to_plane_uv=lambda points: points[:, :2], from_plane_uv=lambda uv: np.c_[uv, np.zeros(len(uv))]
    )
    left, right = indices[cols < 30], indices[cols >= 30]  # two pieces of one plane
    space = SimpleNamespace(
        surfaces=(plane, plane),
        same_plane=((0, 1), (0, 1)),
        pixel_indices=(left, right),
        pixel_uv_m=(uv[left], uv[right]),
        pixels_by_u=tuple(
            (np.argsort(p[:, 0], kind="stable"), np.sort(p[:, 0])) for p in (uv[left], uv[right])
        ),
    )
    angles = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    ring = np.stack([0.27 + 0.03 * np.cos(angles), 0.2 + 0.03 * np.sin(angles), np.zeros(32)], axis=1)
    standing = SimpleNamespace(
        placement=SimpleNamespace(hull_vertices_m=ring, surface_index=0, footprint_radius_m=0.03)
    )
    background = np.full((*shape, 3), 200, np.uint8)
    shadowed = contact_shadowed(background, space, [standing.placement], ShadowParams(strength=0.5))
    assert shadowed[20, 27, 0] == 100  # under the object, on its own piece
    assert shadowed[20, 31, 0] < 200  # across the border, on the other piece
    assert shadowed[20, 59, 0] == 200  # far away
    # the other piece with plane coordinates of its own (turned a quarter and moved): the same shadow
    turn, origin = np.array([[0.0, -1.0], [1.0, 0.0]]), np.array([0.4, -0.1])
    turned = SimpleNamespace(
        to_plane_uv=lambda points: (points[:, :2] - origin) @ turn.T,
        from_plane_uv=lambda uv: np.c_[uv @ turn + origin, np.zeros(len(uv))],
    )
    right_uv = (uv[right] - origin) @ turn.T
    space.surfaces = (plane, turned)
    space.pixel_uv_m = (uv[left], right_uv)
    space.pixels_by_u = (
        space.pixels_by_u[0],
        (np.argsort(right_uv[:, 0], kind="stable"), np.sort(right_uv[:, 0])),
    )
    again = contact_shadowed(background, space, [standing.placement], ShadowParams(strength=0.5))
    assert np.abs(again.astype(int) - shadowed).max() <= 1
