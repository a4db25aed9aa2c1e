"""Making rendered objects look like they were photographed in the scene.

Three steps, each matched to the background image rather than set by hand:
colour (the light around each object), contact shadows (darkening of the support
surface under and around each object), and the camera's blur and noise. All work on
float images in [0, 1]; layers are in image coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scene3d.checks import is_number
from scene3d.compose import Layer, grown
from scene3d.masks import mask_region
from scene3d.placement import Placement, PlacementSpace


def colour_gains(
    background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray, strength: float, ring_px: int = 12
) -> list[np.ndarray | None]:
    """Per-channel gains (3,) float32 tinting each layer towards the scene's light around it.

    For each visible object, the per-channel mean of the background in a ring ``ring_px``
    wide around its visible pixels (other objects excluded) and the mean of its own visible
    colour give a gain ``(ring / object) ** strength`` per channel, clipped to [0.5, 2]: 0
    leaves objects as rendered, 1 would give them the surroundings' mean colour. None for an
    object with no visible pixel or no ring, or with strength 0.
    """
    if strength == 0:
        return [None] * len(layers)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * ring_px + 1, 2 * ring_px + 1))
    gains: list[np.ndarray | None] = []
    for index, layer in enumerate(layers):
        mine = instances[layer.box] == index + 1
        around_box = grown(layer.box, ring_px, instances.shape)
        mine_around = instances[around_box] == index + 1
        ring = (cv2.dilate(mine_around.astype(np.uint8), kernel) > 0) & (instances[around_box] == 0)
        if not mine.any() or not ring.any():
            gains.append(None)
            continue
        own = layer.rgb[mine].mean(axis=0) + 1e-3
        around = background_rgb[around_box][ring].astype(np.float32).mean(axis=0) / 255.0 + 1e-3
        gains.append(np.clip((around / own) ** strength, 0.5, 2.0).astype(np.float32))
    return gains


def apply_gains(layers: list[Layer], gains: list[np.ndarray | None]) -> list[Layer]:
    """Layers with their colour multiplied by their gain (unchanged where the gain is None)."""
    return [
        layer if gain is None else Layer(np.clip(layer.rgb * gain, 0.0, 1.0), layer.alpha, layer.origin_xy)
        for layer, gain in zip(layers, gains, strict=True)
    ]


@dataclass(frozen=True)
class ShadowParams:
    """A soft contact shadow: the surface is darkened by ``strength`` under the object's
    footprint, falling off as a Gaussian of the distance from it with a length of
    ``softness`` times the footprint radius (at least ``min_falloff_m``). 0 strength = off."""

    strength: float = 0.45
    softness: float = 0.35
    min_falloff_m: float = 0.005

    def falloff_m(self, footprint_radius_m: float) -> float:
        """The Gaussian length (metres) for an object of this footprint radius."""
        return max(self.min_falloff_m, self.softness * footprint_radius_m)


def distance_to_convex_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance (N,) of points (N, 2) to a convex polygon given by its vertices in order
    (M, 2), 0 inside it; M < 3 (a segment or a point) works too. One edge at a time, so the
    temporaries are (N,) and stay in cache."""
    px, py = points[:, 0], points[:, 1]
    closest = np.full(len(points), np.inf)
    left_of_all, right_of_all = np.ones(len(points), bool), np.ones(len(points), bool)
    for (ax, ay), (bx, by) in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        ex, ey = bx - ax, by - ay
        ox, oy = px - ax, py - ay  # from the edge's start to each point
        t = np.clip((ox * ex + oy * ey) / max(ex * ex + ey * ey, 1e-30), 0.0, 1.0)
        dx, dy = ox - t * ex, oy - t * ey
        np.minimum(closest, dx * dx + dy * dy, out=closest)
        cross = ex * oy - ey * ox
        left_of_all &= cross >= 0
        right_of_all &= cross <= 0
    distance = np.sqrt(closest)
    if len(polygon) >= 3:
        distance[left_of_all | right_of_all] = 0.0
    return distance


def shadow_factors(
    pixel_uv_m: np.ndarray,
    footprint_uv_m: np.ndarray,
    falloff_m: float,
    strength: float,
    by_u: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One object's contact shadow on a surface's pixels: which of them it darkens (indices
    into ``pixel_uv_m``, ascending) and their light factors in [1 - strength, 1) (float32).

    ``pixel_uv_m`` (N, 2) are the surface pixels' plane coordinates; ``footprint_uv_m``
    (M, 2) is the convex outline of the object seen from above, in the same coordinates.
    The shadow reaches three fall-off lengths beyond the outline. ``by_u`` (the pixels' order
    by u and their u in that order, see PlacementSpace.pixels_by_u) only makes it faster.
    """
    if strength <= 0 or len(pixel_uv_m) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.float32)
    low = footprint_uv_m.min(axis=0) - 3.0 * falloff_m
    high = footprint_uv_m.max(axis=0) + 3.0 * falloff_m
    if by_u is None:
        candidates = np.arange(len(pixel_uv_m))
    else:
        order, sorted_u = by_u
        candidates = order[
            np.searchsorted(sorted_u, low[0], "left") : np.searchsorted(sorted_u, high[0], "right")
        ]
    within = pixel_uv_m[candidates]
    near = np.sort(candidates[np.all((within >= low) & (within <= high), axis=1)])
    distance = distance_to_convex_polygon(
        pixel_uv_m[near].astype(np.float32), footprint_uv_m.astype(np.float32)
    )
    return near, (1.0 - strength * np.exp(-0.5 * (distance / falloff_m) ** 2)).astype(np.float32)


def estimate_noise_sigma(gray: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Standard deviation of white noise in a float gray image (H, W), in its own units.

    Immerkaer's (1996) Laplacian-difference estimator, averaged over the flatter 80%
    of pixels (strongest Sobel gradients left out, so texture counts less), within
    ``mask`` (H, W) if given.
    """
    response = np.abs(cv2.filter2D(gray, cv2.CV_32F, _NOISE_KERNEL, borderType=cv2.BORDER_REFLECT))
    gradient = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    inner = np.zeros(gray.shape, bool)
    inner[1:-1, 1:-1] = True
    if mask is not None:
        inner &= mask
    if inner.sum() < 16:
        return 0.0
    flat = inner & (gradient <= np.percentile(gradient[inner], 80))
    return float(np.sqrt(np.pi / 2.0) / 6.0 * response[flat].mean())


_NOISE_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)

_PRESMOOTH_SIGMA_PX = 0.8
_REBLUR_SIGMA_PX = 1.5


def _gradient_magnitude(image: np.ndarray) -> np.ndarray:
    return np.hypot(cv2.Sobel(image, cv2.CV_32F, 1, 0), cv2.Sobel(image, cv2.CV_32F, 0, 1))


def estimate_blur_sigma_px(gray: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Effective Gaussian blur (pixels) of the edges in a float gray image (H, W).

    Re-blur ratio: blurring an edge of width ``s`` by ``r`` lowers its gradient by
    ``s / sqrt(s^2 + r^2)``. The image is first smoothed by 0.8 px (so noise does not
    pass for sharpness; it is taken out again in quadrature), the ratio is taken over
    the strongest 5% of gradients (within ``mask`` if given) and solved for ``s``.
    A sharp render measures about 0.75 px (the sampling of an ideal edge).
    """
    smoothed = cv2.GaussianBlur(gray, (0, 0), _PRESMOOTH_SIGMA_PX, borderType=cv2.BORDER_REFLECT)
    sharp = _gradient_magnitude(smoothed)
    blurred = _gradient_magnitude(
        cv2.GaussianBlur(smoothed, (0, 0), _REBLUR_SIGMA_PX, borderType=cv2.BORDER_REFLECT)
    )
    region = np.ones(gray.shape, bool) if mask is None else mask
    if region.sum() < 16 or blurred[region].max() <= 1e-6:
        return 0.0
    edges = region & (blurred >= np.percentile(blurred[region], 95))
    ratio = float(np.clip(blurred[edges].sum() / max(sharp[edges].sum(), 1e-9), 1e-3, 0.999))
    width = _REBLUR_SIGMA_PX * ratio / np.sqrt(1.0 - ratio**2)
    return float(np.sqrt(max(0.0, width**2 - _PRESMOOTH_SIGMA_PX**2)))


def gray(rgb: np.ndarray) -> np.ndarray:
    """Float32 luminance (H, W) of an RGB image (H, W, 3) in [0, 1] or uint8 (then scaled to [0, 1])."""
    scale = 1.0 / 255.0 if rgb.dtype == np.uint8 else 1.0
    weights = np.array([0.299, 0.587, 0.114], np.float32) * scale
    return (rgb.astype(np.float32) @ weights).astype(np.float32)


@dataclass(frozen=True)
class BlurNoiseParams:
    """Optional camera effects on the rendered objects, matched to the background.

    blur: blur each object so its edges are as soft as the background's.
    noise: add white noise of the background's measured level to each object.
    """

    blur: bool = True
    noise: bool = True


@dataclass(frozen=True)
class BlurNoiseProfile:
    """What the background's camera does: blur (pixels) and noise (std in [0, 1] units)."""

    blur_sigma_px: float
    noise_sigma: float

    def plausible(self) -> bool:
        """Whether both are finite numbers, for one read back from the cache."""
        return is_number(self.blur_sigma_px) and is_number(self.noise_sigma)


def blur_noise_profile(background_rgb: np.ndarray) -> BlurNoiseProfile:
    """The blur and noise measured on a background image (H, W, 3) uint8."""
    luminance = gray(background_rgb)
    return BlurNoiseProfile(estimate_blur_sigma_px(luminance), estimate_noise_sigma(luminance))


def _blur_layer(
    values: np.ndarray, box: tuple[slice, slice], image_shape: tuple[int, int], sigma_px: float
) -> np.ndarray:
    """Gaussian blur of a layer's values (h, w, ...) covering ``box`` of the image: zeros
    beyond the layer's edges inside the image (nothing of the object lies there), mirrored
    beyond the image's border (as a blur of the whole image would)."""
    pad = int(np.ceil(4.0 * sigma_px)) + 1
    widths = [(pad, pad), (pad, pad)] + [(0, 0)] * (values.ndim - 2)
    padded = np.pad(values, widths, mode="reflect" if min(values.shape[:2]) > pad else "edge")
    rows, cols = box
    if rows.start > 0:
        padded[:pad] = 0
    if rows.stop < image_shape[0]:
        padded[-pad:] = 0
    if cols.start > 0:
        padded[:, :pad] = 0
    if cols.stop < image_shape[1]:
        padded[:, -pad:] = 0
    blurred = cv2.GaussianBlur(padded, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
    return blurred[pad:-pad, pad:-pad]


def match_blur_noise(
    layers: list[Layer],
    instances: np.ndarray,
    profile: BlurNoiseProfile,
    rng: np.random.Generator,
    params: BlurNoiseParams = BlurNoiseParams(),
) -> list[Layer]:
    """Layers blurred and noised to match ``profile``.

    An object rendered with blur ``b`` (measured on its visible pixels) is blurred by
    ``sqrt(profile.blur^2 - b^2)`` (premultiplied, so its outline softens as a
    photographed one does); then white luminance noise of ``profile.noise_sigma`` (the
    same in the three channels, as the background's was measured on luminance) is added
    over the box of its visible pixels. The noise comes from ``rng``.
    """
    matched = []
    for index, layer in enumerate(layers):
        mine = instances[layer.box] == index + 1
        if not mine.any():
            matched.append(layer)
            continue
        rgb, alpha = layer.rgb, layer.alpha
        if params.blur:
            own = estimate_blur_sigma_px(gray(rgb * alpha[..., None]), mine)
            extra = float(np.sqrt(max(0.0, profile.blur_sigma_px**2 - own**2)))
            if extra > 0.05:
                premultiplied = _blur_layer(rgb * alpha[..., None], layer.box, instances.shape, extra)
                alpha = _blur_layer(alpha, layer.box, instances.shape, extra)
                unpremultiplied = premultiplied / np.maximum(alpha, 1e-4)[..., None]
                rgb = np.clip(np.where(alpha[..., None] > 1e-4, unpremultiplied, rgb), 0.0, 1.0)
        if params.noise and profile.noise_sigma > 0:
            box = mask_region(mine)
            rgb = rgb.copy()
            noise = rng.normal(0.0, profile.noise_sigma, (*rgb[box].shape[:2], 1)).astype(np.float32)
            rgb[box] = np.clip(rgb[box] + noise, 0.0, 1.0)
        matched.append(Layer(rgb.astype(np.float32), alpha.astype(np.float32), layer.origin_xy))
    return matched


FOOTPRINT_OUTLINE_TOLERANCE_M = 0.002
"""Footprint outlines for contact shadows are simplified to this many metres."""


def footprint_outline(hull: np.ndarray, tolerance_m: float = FOOTPRINT_OUTLINE_TOLERANCE_M) -> np.ndarray:
    """Vertices (M, 2) float64 of a cv2 convex hull (M0, 1, 2) simplified to ``tolerance_m``."""
    return cv2.approxPolyDP(hull, tolerance_m, closed=True)[:, 0, :].astype(np.float64)


def contact_shadowed(
    background_rgb: np.ndarray, space: PlacementSpace, placements: list[Placement], params: ShadowParams
) -> np.ndarray:
    """The background (H, W, 3) uint8 darkened by the placed objects' contact shadows on the
    surfaces of the planes they stand on (every piece of the plane, so a shadow crosses their
    borders)."""
    light = np.ones(background_rgb.shape[0] * background_rgb.shape[1], np.float32)
    for placement in placements:
        home = space.surfaces[placement.surface_index]
        uv = home.to_plane_uv(placement.hull_vertices_m).astype(np.float32)
        outline_m = home.from_plane_uv(footprint_outline(cv2.convexHull(uv)))  # (M, 3) on the plane
        for index in space.same_plane[placement.surface_index]:
            near, factor = shadow_factors(
                space.pixel_uv_m[index],
                space.surfaces[index].to_plane_uv(outline_m),
                params.falloff_m(placement.footprint_radius_m),
                params.strength,
                space.pixels_by_u[index],
            )
            light[space.pixel_indices[index][near]] *= factor
    shaded = np.flatnonzero(light < 1.0)
    result = background_rgb.copy()
    flat = result.reshape(-1, 3)
    flat[shaded] = np.clip(np.round(flat[shaded] * light[shaded, None]), 0, 255)
    return result
