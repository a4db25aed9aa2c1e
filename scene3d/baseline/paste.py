"""The 2D baseline: the cut-and-paste method of Georgakis et al., RSS 2017, in its eight variants.

A variant is named ``POSITION-BLEND-SCALE``:

- position ``SP``: the object's bottom centre on a random support-surface pixel (the
  gravity-aligned planes of scene3d.geometry, intersected with the table/counter/desk
  labels when the scene has labels, floor excluded); ``RP``: on a random pixel anywhere.
- blend ``BL``: Poisson seamless cloning of the masked object (``cv2.seamlessClone``);
  ``SI``: a plain paste of the masked object.
- scale ``SS``: the object view's size times ``z_view / z``, with ``z_view`` the median depth
  of the object in its training view and ``z`` the median depth in a 21x21 window at the
  position (as the released code has it); ``RS``: a random factor 0.2-1.0 in steps of 0.1.
  ``SF`` (ours, not the paper's) is SS times ``f_scene / f_view``, so that the two cameras'
  focal lengths no longer bias the size.

Objects are pasted in order, each over the earlier ones; a position is refused when the
new mask overlaps an earlier one by more than 40% of the smaller (``|A & B| / min(|A|,
|B|)``). Boxes are the tight boxes of the pasted masks, as the paper has them, even where a
later object covers part of one (``update_boxes``, ours, boxes only what stays visible).
Each pasted object is one of its training views, drawn at random: meshes enter through 72 views
rendered from them (24 turns at 10, 30 and 50 degrees of elevation, standing in for BigBird's
turntable photographs; see ``object_views``), sprites through their own photograph.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import cv2
import numpy as np

from scene3d.annotate import Annotation
from scene3d.camera import Intrinsics
from scene3d.compose import BLENDERS, Layer
from scene3d.composite import Composite
from scene3d.errors import InputError
from scene3d.masks import overlap_share, tight_box
from scene3d.objects import ObjectAsset
from scene3d.render import Lighting, Renderer, canvas_window
from scene3d.scene import Scene
from scene3d.settings import setting
from scene3d.timing import stage

POSITIONS_2D = ("RP", "SP")
BLENDS_2D = {"SI": "none", "BL": "poisson"}
PAPER_VARIANTS = tuple(f"{p}-{b}-{s}" for p in POSITIONS_2D for b in ("SI", "BL") for s in ("RS", "SS"))
"""The paper's eight variants, RP-SI-RS ... SP-BL-SS."""

RANDOM_SCALES = tuple(round(0.2 + 0.1 * i, 1) for i in range(9))
"""The RS factors: 0.2, 0.3, ..., 1.0."""


@dataclass(frozen=True)
class Variant:
    """One baseline variant (see the module docstring for the codes)."""

    position: str
    blend: str
    scale: str

    @property
    def name(self) -> str:
        return f"{self.position}-{self.blend}-{self.scale}"


def parse_variant(name: str) -> Variant:
    """The Variant named like ``SP-BL-SS``; InputError for anything else."""
    match = re.fullmatch(r"(RP|SP)-(SI|BL)-(RS|SS|SF)", name.strip().upper())
    if match is None:
        raise InputError(
            "--variant", f"unknown 2D variant {name!r} (POSITION-BLEND-SCALE: RP|SP, SI|BL, RS|SS|SF)"
        )
    return Variant(*match.groups())


VIEW_FOCAL_PX = 1108.5
"""Focal length of the training views we render from meshes and assume for photographed
sprites: a 1280 x 1024 camera with a 60 degree horizontal field of view (our choice)."""


@dataclass(frozen=True, eq=False)
class ObjectView:
    """An object as the 2D method knows it: one photograph (or render) of it.

    Attributes:
        asset: the object.
        rgba: straight-alpha crop (h, w, 4) uint8, the object's bottom on the last row.
        median_depth_m: median depth of the object in the view (the paper's z-bar).
        focal_px: the view camera's focal length.
        yaw_deg, elevation_deg: where the view camera stood (0, 0: facing the object's -y side,
            level with its centre; a sprite's photograph counts as that).
    """

    asset: ObjectAsset
    rgba: np.ndarray
    median_depth_m: float
    focal_px: float = VIEW_FOCAL_PX
    yaw_deg: float = 0.0
    elevation_deg: float = 0.0


@dataclass(frozen=True)
class ViewParams:
    """The training views rendered from a mesh, standing in for BigBird's turntable photographs:
    a VIEW_FOCAL_PX camera ``distance_m`` from the object's centre, at ``yaws`` equally spaced
    turns about it at each of ``elevations_deg`` above it."""

    yaws: int = 24
    elevations_deg: tuple[float, ...] = (10.0, 30.0, 50.0)
    distance_m: float = 0.7


VIEW_CAMERA = Intrinsics(VIEW_FOCAL_PX, VIEW_FOCAL_PX, 639.5, 511.5, 1280, 1024)
"""The camera of the training views: 1280 x 1024 pixels, a 60 degree horizontal field of view."""


def _crop_to_alpha(rgba: np.ndarray) -> tuple[np.ndarray, tuple[slice, slice]]:
    x, y, w, h = tight_box(rgba[..., 3] > 0)
    window = (slice(y, y + h), slice(x, x + w))
    return rgba[window], window


def _rendered_view(
    asset: ObjectAsset, renderer: Renderer, distance_m: float, yaw_deg: float, elevation_deg: float
) -> ObjectView:
    """The asset rendered upright, seen from ``distance_m`` at ``yaw_deg`` about it and
    ``elevation_deg`` above its centre by the VIEW_CAMERA, cropped to the object."""
    centre = np.array([0.0, 0.0, asset.height_m / 2.0])
    yaw, elevation = np.radians(yaw_deg), np.radians(elevation_deg)
    direction = np.array(
        [np.sin(yaw) * np.cos(elevation), -np.cos(yaw) * np.cos(elevation), np.sin(elevation)]
    )
    eye = centre + distance_m * direction
    forward = (centre - eye) / np.linalg.norm(centre - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    object_from_camera = np.eye(4)
    object_from_camera[:3, :3] = np.stack([right, np.cross(forward, right), forward], axis=1)
    object_from_camera[:3, 3] = eye
    pose = np.linalg.inv(object_from_camera)
    vertices = asset.mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    x0, y0, width, height = canvas_window(VIEW_CAMERA, vertices)
    render = renderer.render(
        VIEW_CAMERA.window(x0, y0, width, height), asset, pose, Lighting(), antialias=True
    )
    colour = np.clip(np.round(render.rgb * 255.0), 0, 255).astype(np.uint8)
    alpha = np.clip(np.round(render.alpha * 255.0), 0, 255).astype(np.uint8)
    rgba, window = _crop_to_alpha(np.dstack([colour, alpha]))
    depth = render.depth_m[window]
    return ObjectView(
        asset, rgba, float(np.median(depth[depth > 0])), VIEW_FOCAL_PX, float(yaw_deg), float(elevation_deg)
    )


def object_views(
    asset: ObjectAsset, renderer: Renderer, params: ViewParams = ViewParams()
) -> tuple[ObjectView, ...]:
    """The training views of an asset; the 2D method pastes one of them, drawn per object.

    A sprite is its own photograph (one view; a multi-view sprite each of its photographs, its
    lowest setting the distance); taken with VIEW_FOCAL_PX, its median depth is the distance at
    which its real height spans its pixel height. A mesh is rendered upright from every yaw and
    elevation of ``params`` (see ViewParams) and cropped; a view's median depth is that of its
    pixels.
    """
    if asset.sprite_rgba is not None:
        lowest, _ = _crop_to_alpha(asset.sprite_rgba)
        distance = VIEW_FOCAL_PX * asset.height_m / lowest.shape[0]
        photographs = [(v.asset, v.elevation_deg, v.azimuth_deg) for v in asset.views] or [(asset, 0.0, 0.0)]
        return tuple(
            ObjectView(view, _crop_to_alpha(view.sprite_rgba)[0], distance, VIEW_FOCAL_PX, azimuth, elevation)
            for view, elevation, azimuth in photographs
        )
    return tuple(
        _rendered_view(asset, renderer, params.distance_m, 360.0 * turn / params.yaws, elevation)
        for elevation in params.elevations_deg
        for turn in range(params.yaws)
    )


@dataclass(frozen=True)
class PasteParams:
    """Tuning of the 2D method.

    Attributes:
        max_overlap: the occlusion cap between two pasted masks (the paper's 0.4).
        depth_window_px: side of the window whose median depth is the SS ``z`` (21).
        attempts_per_object: positions tried before an object is given up.
        update_boxes: box only what later objects leave visible (ours; the paper does not).
        min_size_px: a resized view smaller than this on a side is refused.
    """

    max_overlap: float = setting(
        0.4, low=0.0, high=1.0, help="the 2D method's occlusion cap between two pasted masks, as a share "
        "of the smaller (the paper's 0.4)",
    )  # fmt: skip
    depth_window_px: int = setting(21, low=1, high=1001)
    attempts_per_object: int = setting(100, low=1, high=100_000)
    update_boxes: bool = False
    min_size_px: int = setting(4, low=1, high=10_000)


@dataclass(frozen=True, eq=False)
class Paste:
    """One pasted object.

    Attributes:
        view: what was pasted.
        base_px: (u, v) pixel of its bottom centre.
        depth_m: the depth it is taken to be at: the window median at ``base_px`` (0 if none).
        scale: factor applied to the view's size.
        box_xywh: where its resized crop went.
        mask: boolean (H, W) pasted pixels (before later objects cover any).
    """

    view: ObjectView
    base_px: tuple[int, int]
    depth_m: float
    scale: float
    box_xywh: tuple[int, int, int, int]
    mask: np.ndarray = field(repr=False)


def window_median_depth(depth_m: np.ndarray, u: int, v: int, window_px: int) -> float:
    """Median of the readings in the ``window_px`` square centred on (u, v); 0 if none."""
    half = window_px // 2
    patch = depth_m[max(0, v - half) : v + half + 1, max(0, u - half) : u + half + 1]
    readings = patch[patch > 0]
    return float(np.median(readings)) if readings.size else 0.0


def base_point_m(intrinsics: Intrinsics, paste: Paste) -> np.ndarray:
    """Camera-frame point (3,) of a paste's bottom centre at its depth (the origin if it has none)."""
    return intrinsics.rays_through(np.array([paste.base_px]))[0] * paste.depth_m


def support_pixels(surface_masks: list[np.ndarray], kinds: list[str]) -> np.ndarray:
    """Flat indices of the SP candidate pixels: every non-floor support surface's mask."""
    masks = [m for m, kind in zip(surface_masks, kinds, strict=True) if kind != "floor"]
    if not masks:
        return np.zeros(0, np.int64)
    return np.flatnonzero(np.any(masks, axis=0))


def _scale(
    variant: Variant, view: ObjectView, depth_m: float, scene_focal_px: float, rng: np.random.Generator
) -> float:
    if variant.scale == "RS":
        return float(rng.choice(RANDOM_SCALES))
    if depth_m <= 0:
        return 0.0
    scale = view.median_depth_m / depth_m
    return scale * scene_focal_px / view.focal_px if variant.scale == "SF" else scale


def _paste_one(
    scene: Scene,
    views: tuple[ObjectView, ...],
    variant: Variant,
    candidates: np.ndarray,
    rng: np.random.Generator,
    params: PasteParams,
    earlier: list[Paste],
) -> Paste | None:
    height, width = scene.depth_m.shape
    focal = float(np.sqrt(scene.intrinsics.fx * scene.intrinsics.fy))
    view = views[int(rng.integers(len(views)))]
    for _ in range(params.attempts_per_object):
        flat = (
            int(candidates[rng.integers(len(candidates))])
            if variant.position == "SP"
            else int(rng.integers(height * width))
        )
        v, u = divmod(flat, width)
        depth = window_median_depth(scene.depth_m, u, v, params.depth_window_px)
        scale = _scale(variant, view, depth, focal, rng)
        h, w = round(view.rgba.shape[0] * scale), round(view.rgba.shape[1] * scale)
        if min(h, w) < params.min_size_px:
            continue
        x, y = u - w // 2, v - h + 1
        if x < 0 or y < 0 or x + w > width or y + h > height:
            continue
        mask = np.zeros((height, width), bool)
        resized = cv2.resize(
            view.rgba, (w, h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        )
        mask[y : y + h, x : x + w] = resized[..., 3] >= 128
        if not mask.any() or any(overlap_share(mask, p.mask) > params.max_overlap for p in earlier):
            continue
        return Paste(view, (u, v), depth, scale, (x, y, w, h), mask)
    return None


def _layer(paste: Paste) -> Layer:
    """The pasted object's colour and coverage over its box."""
    x, y, w, h = paste.box_xywh
    resized = cv2.resize(
        paste.view.rgba, (w, h), interpolation=cv2.INTER_AREA if paste.scale < 1 else cv2.INTER_LINEAR
    )
    return Layer(
        resized[..., :3].astype(np.float32) / 255.0, resized[..., 3].astype(np.float32) / 255.0, (x, y)
    )


def paste_composite(
    scene: Scene,
    surface_masks: list[np.ndarray],
    surface_kinds: list[str],
    views: list[tuple[ObjectView, ...]],
    variant: Variant,
    rng: np.random.Generator,
    params: PasteParams = PasteParams(),
) -> Composite:
    """Paste one object per entry of ``views`` (each object's training views, one drawn for it)
    in order into the scene as ``variant`` does (see the module docstring)."""
    candidates = support_pixels(surface_masks, surface_kinds)
    pastes: list[Paste] = []
    reason = None
    if variant.position == "SP" and len(candidates) == 0:
        reason = "no support-surface pixels (floor excluded)"
    for own_views in views if reason is None else []:
        with stage("placement"):
            paste = _paste_one(scene, own_views, variant, candidates, rng, params, pastes)
        if paste is None:
            reason = (
                f"placed {len(pastes)} of {len(views)}: no position for {own_views[0].asset.name} after "
                f"{params.attempts_per_object} attempts"
            )
            break
        pastes.append(paste)
    with stage("render"):
        layers = [_layer(p) for p in pastes]
    with stage("compose"):
        return _composite(scene, pastes, layers, variant, params, reason)


def _composite(
    scene: Scene,
    pastes: list[Paste],
    layers: list[Layer],
    variant: Variant,
    params: PasteParams,
    reason: str | None,
) -> Composite:
    """The composite of pasted objects: later pastes cover earlier ones."""
    instances = np.zeros(scene.depth_m.shape, np.int32)
    depth = scene.depth_m.copy()
    for index, paste in enumerate(pastes):
        instances[paste.mask] = index + 1
        depth[paste.mask] = paste.depth_m
    rgb = BLENDERS[BLENDS_2D[variant.blend]]().blend(scene.rgb, layers, instances)
    annotations = []
    for index, paste in enumerate(pastes):
        visible = instances == index + 1
        if not visible.any():
            continue
        translation = base_point_m(scene.intrinsics, paste)
        annotations.append(
            Annotation(
                instance_id=index + 1,
                asset_name=paste.view.asset.name,
                category=paste.view.asset.category,
                mask=visible,
                amodal_mask=paste.mask,
                bbox_xywh=tight_box(visible if params.update_boxes else paste.mask),
                amodal_bbox_xywh=tight_box(paste.mask),
                px_count_visib=int(visible.sum()),
                px_count_all=int(paste.mask.sum()),
                visib_fract=float(visible.sum() / paste.mask.sum()),
                truncation=0.0,
                rotation=np.eye(3),
                translation_m=translation,
            )
        )
    return Composite(
        scene.scene_id, scene.intrinsics, rgb, instances, depth, tuple(pastes), tuple(annotations), reason
    )
