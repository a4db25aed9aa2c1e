"""Occlusion against the scene and between objects, and blending into the background.

Visibility rule (one tolerance, as in bop_toolkit): an object pixel is visible when
its depth ``z_obj`` satisfies ``z_obj <= z_scene + tolerance_m(z_scene)`` and no
other object is nearer at that pixel. The tolerance absorbs sensor noise, so the
base of an object standing on a surface is not cut away by the surface itself.
Depth holes (no reading) follow an explicit :class:`HolePolicy`.
"""

from __future__ import annotations

import enum
import functools
import itertools
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from scene3d.checks import is_array
from scene3d.masks import mask_region
from scene3d.scene import NO_READING
from scene3d.sensor import fill_depth_holes, reading_tolerance_m
from scene3d.settings import setting


class HolePolicy(enum.Enum):
    """What a pixel without a depth reading does to an object behind it.

    FILL: take the depth of the nearest pixel with a reading, then z-test as usual.
    TRANSPARENT: holes never occlude (a hole is treated as infinitely far).
    OCCLUDING: holes always occlude (a hole is treated as nearer than anything).
    """

    FILL = "fill"
    TRANSPARENT = "transparent"
    OCCLUDING = "occluding"


@dataclass(frozen=True)
class OcclusionParams:
    """Visibility tolerance ``max(min_tolerance_m, noise_sigmas * sigma(z))`` and hole policy;
    ``scene_occlusion`` False draws objects over the scene wherever they are (they still hide one
    another): the ablation of occlusion by the scene."""

    min_tolerance_m: float = setting(0.01, low=0.0, high=1.0)
    noise_sigmas: float = setting(3.0, low=0.0, high=100.0)
    hole_policy: HolePolicy = setting(
        HolePolicy.FILL, help="how depth holes occlude objects: fill (the nearest reading), transparent "
        "(never) or occluding (always)",
    )  # fmt: skip
    scene_occlusion: bool = setting(
        True, help="the scene hides objects behind its surfaces (off: objects are drawn over it wherever "
        "they stand and hide only one another)",
    )  # fmt: skip

    def tolerance_m(self, scene_depth_m: np.ndarray) -> np.ndarray:
        """Per-pixel tolerance (H, W) in metres for a scene depth image (H, W)."""
        return reading_tolerance_m(scene_depth_m, self.min_tolerance_m, self.noise_sigmas)


def occluding_depth(scene_depth_m: np.ndarray, params: OcclusionParams) -> np.ndarray:
    """The scene depth objects are tested against, with holes resolved by the policy.

    Holes become +inf (TRANSPARENT), 0 (OCCLUDING) or the nearest reading (FILL).
    """
    holes = scene_depth_m <= NO_READING
    if params.hole_policy is HolePolicy.FILL:
        return fill_depth_holes(scene_depth_m)
    replacement = np.inf if params.hole_policy is HolePolicy.TRANSPARENT else 0.0
    return np.where(holes, replacement, scene_depth_m).astype(np.float32)


@dataclass(frozen=True, eq=False)
class OcclusionReference:
    """What objects are z-tested against: the scene depth with holes resolved (H, W) and the
    per-pixel tolerance (H, W), both metres; computed once per scene and params."""

    surface_m: np.ndarray
    tolerance_m: np.ndarray

    @functools.cached_property
    def limit_m(self) -> np.ndarray:
        """(H, W) the farthest an object pixel may be and still be seen."""
        return self.surface_m + self.tolerance_m

    def plausible(self, image_shape: tuple[int, ...]) -> bool:
        """Whether both its images are float images of ``image_shape``, for one read back from
        the cache."""
        return all(is_array(a, "f", 2) and a.shape == image_shape for a in (self.surface_m, self.tolerance_m))


def occlusion_reference(scene_depth_m: np.ndarray, params: OcclusionParams) -> OcclusionReference:
    """The OcclusionReference of a scene depth image (H, W) under ``params``."""
    surface = occluding_depth(scene_depth_m, params)
    if not params.scene_occlusion:
        surface = np.full_like(surface, np.inf)
    return OcclusionReference(surface, params.tolerance_m(np.where(np.isfinite(surface), surface, 0.0)))


def region(origin_xy: tuple[int, int], shape: tuple[int, ...]) -> tuple[slice, slice]:
    """Image rows and columns of an array of ``shape`` (h, w, ...) whose top-left pixel is the
    image's pixel ``origin_xy`` (x, y)."""
    x, y = origin_xy
    return slice(y, y + shape[0]), slice(x, x + shape[1])


def grown(box: tuple[slice, slice], margin_px: int, shape: tuple[int, ...]) -> tuple[slice, slice]:
    """An image region grown by ``margin_px`` on every side, within an image of ``shape``."""
    rows, cols = box
    return (
        slice(max(0, rows.start - margin_px), min(shape[0], rows.stop + margin_px)),
        slice(max(0, cols.start - margin_px), min(shape[1], cols.stop + margin_px)),
    )


def visible_instances_against(
    reference: OcclusionReference,
    object_depths_m: list[np.ndarray],
    origins_xy: list[tuple[int, int]] | None = None,
) -> np.ndarray:
    """Exclusive instance map (H, W) int32: k + 1 where object k is visible, 0 elsewhere.

    ``object_depths_m`` are the objects' own z-depth renders, 0 where absent: whole-image
    (H, W) arrays, or with ``origins_xy`` crops (h, w) inside the image whose top-left
    pixels are the image's pixels ``origins_xy[k]``.
    """
    limit = reference.limit_m
    boxes = [region(origins_xy[k] if origins_xy else (0, 0), d.shape) for k, d in enumerate(object_depths_m)]
    nearest = np.empty(limit.shape, dtype=np.float32)  # only read inside the boxes
    for box in boxes:
        nearest[box] = np.inf
    instances = np.zeros(limit.shape, dtype=np.int32)
    for index, (depth, box) in enumerate(zip(object_depths_m, boxes, strict=True)):
        near, ids = nearest[box], instances[box]
        wins = (depth > 0) & (depth <= limit[box]) & (depth < near)
        near[wins] = depth[wins]
        ids[wins] = index + 1
    return instances


def composite_depth(
    scene_depth_m: np.ndarray,
    instances: np.ndarray,
    object_depths_m: list[np.ndarray],
    origins_xy: list[tuple[int, int]] | None = None,
) -> np.ndarray:
    """Scene depth (H, W) with each visible object pixel replaced by that object's depth
    (whole-image depths, or crops at ``origins_xy`` as in visible_instances_against)."""
    depth = scene_depth_m.copy()
    for index, object_depth in enumerate(object_depths_m):
        box = region(origins_xy[index] if origins_xy else (0, 0), object_depth.shape)
        mine = instances[box] == index + 1
        depth[box][mine] = object_depth[mine]
    return depth


@dataclass(frozen=True, eq=False)
class Layer:
    """An object's appearance over part of the image: straight RGB in [0, 1] (h, w, 3) and
    coverage (h, w), its top-left pixel at the image's pixel ``origin_xy`` (x, y), all of it
    inside the image. The default origin with (H, W) arrays is a whole-image layer."""

    rgb: np.ndarray
    alpha: np.ndarray
    origin_xy: tuple[int, int] = (0, 0)

    @property
    def box(self) -> tuple[slice, slice]:
        """The image rows and columns the layer covers."""
        return region(self.origin_xy, self.alpha.shape)


class Blender(Protocol):
    """Puts object layers into a background, touching only their visible pixels."""

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray: ...


def _paste(
    background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray, weight: np.ndarray | None = None
) -> np.ndarray:
    """Composite (H, W, 3) uint8: each layer over the background where it is visible, with
    alpha = ``weight`` (H, W; default 1) times the layer's coverage; unchanged elsewhere.
    Visible pixels are exclusive, so each is blended once, with the background."""
    result = background_rgb.copy()
    for index, layer in enumerate(layers):
        box = layer.box
        mine = instances[box] == index + 1
        alpha = layer.alpha[mine] if weight is None else layer.alpha[mine] * weight[box][mine]
        under = background_rgb[box][mine].astype(np.float32) / 255.0
        result[box][mine] = _to_uint8(alpha[:, None] * layer.rgb[mine] + (1.0 - alpha[:, None]) * under)
    return result


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)


def _inside_ramp(instances: np.ndarray, width_px: float) -> np.ndarray:
    """(H, W) ramp from ``1 / width_px`` on the outline of all visible objects to 1 at
    ``width_px`` pixels inside (the image border is not an outline); 0 outside. Computed on the
    objects' box grown by one pixel (within the image): a path from inside to any background
    pixel beyond it crosses background at the box's edge first, so the distances are those of
    the whole image."""
    ramp = np.zeros(instances.shape, np.float32)
    visible = instances > 0
    region = mask_region(visible)
    if region is not None:
        box = grown(region, 1, instances.shape)
        distance = cv2.distanceTransform(visible[box].astype(np.uint8), cv2.DIST_L2, 5)
        ramp[box] = np.clip(distance / width_px, 0.0, 1.0)
    return ramp


@dataclass(frozen=True)
class PasteBlender:
    """No blending: the visible object pixels replace the background (the paper's SI)."""

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray:
        """Composite (H, W, 3) uint8 of ``layers`` over ``background_rgb`` (H, W, 3) uint8."""
        opaque = [Layer(layer.rgb, np.ones_like(layer.alpha), layer.origin_xy) for layer in layers]
        return _paste(background_rgb, opaque, instances)


@dataclass(frozen=True)
class FeatherBlender:
    """Alpha blending with a feathered edge.

    Each visible pixel's alpha is the object's anti-aliased coverage times a ramp
    that rises from ``1 / feather_px`` on the outline of all visible objects to 1
    at ``feather_px`` pixels inside it (the image border is not an outline). Pixels
    outside every visible mask keep the background exactly.
    """

    feather_px: float = 2.0

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray:
        """Composite (H, W, 3) uint8 of ``layers`` over ``background_rgb`` (H, W, 3) uint8."""
        return _paste(background_rgb, layers, instances, _inside_ramp(instances, self.feather_px))


@dataclass(frozen=True)
class GaussianBlender:
    """Alpha from the visible mask blurred with a Gaussian of ``sigma_px``, kept inside the
    mask (so the background outside stays exact), times the object's coverage."""

    sigma_px: float = 1.5

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray:
        """Composite (H, W, 3) uint8 of ``layers`` over ``background_rgb`` (H, W, 3) uint8."""
        visible = (instances > 0).astype(np.float32)
        blurred = cv2.GaussianBlur(visible, (0, 0), self.sigma_px, borderType=cv2.BORDER_REPLICATE)
        weight = blurred * visible  # about 0.5 on the outline, 1 a few sigmas inside
        return _paste(background_rgb, layers, instances, weight)


@dataclass(frozen=True)
class PoissonBlender:
    """Poisson seamless cloning (``cv2.seamlessClone``, NORMAL_CLONE) of the pasted objects, as
    the RSS 2017 paper's BL: inside the visible masks the gradients are the objects', the
    boundary values the background's. Pixels outside the masks keep the background."""

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray:
        """Composite (H, W, 3) uint8 of ``layers`` over ``background_rgb`` (H, W, 3) uint8."""
        visible = instances > 0
        if not visible.any():
            return background_rgb.copy()
        pasted = _paste(background_rgb, layers, instances)
        pad = 2  # seamlessClone needs the mask clear of the image border
        source = cv2.copyMakeBorder(pasted, pad, pad, pad, pad, cv2.BORDER_REFLECT)
        target = cv2.copyMakeBorder(background_rgb, pad, pad, pad, pad, cv2.BORDER_REFLECT)
        mask = np.pad(visible, pad).astype(np.uint8) * 255
        x, y, w, h = cv2.boundingRect(mask)
        cloned = cv2.seamlessClone(source, target, mask, (x + w // 2, y + h // 2), cv2.NORMAL_CLONE)
        cloned = cloned[pad:-pad, pad:-pad]
        return np.where(visible[..., None], cloned, background_rgb)


@dataclass(frozen=True)
class LaplacianBlender:
    """Laplacian-pyramid blending (``levels`` levels) of the pasted objects into the background,
    weighted by a feathered mask; the result is kept inside the visible masks."""

    levels: int = 4
    feather_px: float = 3.0

    def blend(self, background_rgb: np.ndarray, layers: list[Layer], instances: np.ndarray) -> np.ndarray:
        """Composite (H, W, 3) uint8 of ``layers`` over ``background_rgb`` (H, W, 3) uint8."""
        pasted = _paste(background_rgb, layers, instances).astype(np.float32) / 255.0
        background = background_rgb.astype(np.float32) / 255.0
        weight = _inside_ramp(instances, self.feather_px).astype(np.float32)
        blended = _collapse(
            [
                w[..., None] * a + (1.0 - w[..., None]) * b
                for a, b, w in zip(
                    _laplacian_pyramid(pasted, self.levels),
                    _laplacian_pyramid(background, self.levels),
                    _gaussian_pyramid(weight, self.levels),
                    strict=True,
                )
            ]
        )
        visible = (instances > 0)[..., None]
        return np.where(visible, _to_uint8(blended), background_rgb)


def _gaussian_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    pyramid = [image]
    for _ in range(levels - 1):
        pyramid.append(cv2.pyrDown(pyramid[-1]))
    return pyramid


def _laplacian_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    gaussian = _gaussian_pyramid(image, levels)
    detail = [
        fine - cv2.pyrUp(coarse, dstsize=(fine.shape[1], fine.shape[0]))
        for fine, coarse in itertools.pairwise(gaussian)
    ]
    return [*detail, gaussian[-1]]


def _collapse(pyramid: list[np.ndarray]) -> np.ndarray:
    image = pyramid[-1]
    for detail in reversed(pyramid[:-1]):
        image = cv2.pyrUp(image, dstsize=(detail.shape[1], detail.shape[0])) + detail
    return image


BLENDERS: dict[str, type] = {
    "none": PasteBlender,
    "feather": FeatherBlender,
    "gaussian": GaussianBlender,
    "poisson": PoissonBlender,
    "laplacian": LaplacianBlender,
}
"""Blending modes by name, each a Blender made with its default parameters."""
