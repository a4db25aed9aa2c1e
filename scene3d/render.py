"""Rendering objects at a scene's camera: the renderer interface and its pyrender backend.

Each object is rendered alone, so its full (amodal) silhouette and depth are known
before any occlusion; the compose stage z-tests these against the scene and each
other. Poses are 4x4 camera-from-object transforms in the OpenCV camera frame,
metres.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from scene3d.annotate import Silhouette, silhouette
from scene3d.camera import Intrinsics
from scene3d.compose import Layer
from scene3d.objects import ObjectAsset
from scene3d.placement import Placement

OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""Right-multiplying a camera pose by this turns an OpenCV camera into an OpenGL one."""

PYRENDER_PRINCIPAL_SHIFT_PX = (0.5 - 0.125, 0.5 + 0.375)
"""Added to (cx, cy) for pyrender so that its depth is sampled at OpenCV pixel centres.

+0.5: pyrender puts pixel centres at half-integers, OpenCV at integers. Then pyrender
resolves its 4x multisampled depth from one sample, which Mesa places 0.125 px left
of and 0.375 px above the centre; shifting by that much makes depth and masks exact
at pixel centres (measured: 0.01 mm median on a 50-degree slanted plane, against
0.6-2 mm without). The anti-aliased colour moves by the same fraction of a pixel.
"""


MIN_RENDER_CANVAS_PX = 128
"""Render canvases are squares of this size times a power of two, so the few sizes in use
keep their GL framebuffers (a new size costs more than the render)."""


def canvas_window(intrinsics: Intrinsics, vertices_m: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) in image pixels of a square canvas that holds the projection of
    camera-frame vertices (N, 3) with a 2-pixel margin (see MIN_RENDER_CANVAS_PX). The
    projection is taken within the image's size beyond each border (an object reaching behind
    the camera is cut there)."""
    uv = intrinsics.project(vertices_m[vertices_m[:, 2] > 1e-3])
    size = np.array([intrinsics.width, intrinsics.height])
    low = np.clip(np.floor(uv.min(axis=0)) - 2, -size, 2 * size - 1).astype(int)
    high = np.clip(np.ceil(uv.max(axis=0)) + 2, low, 2 * size - 1).astype(int)
    extent = int((high - low + 1).max())
    side = MIN_RENDER_CANVAS_PX * 2 ** max(0, math.ceil(math.log2(extent / MIN_RENDER_CANVAS_PX)))
    return int(low[0]), int(low[1]), side, side


@dataclass(frozen=True, eq=False)
class ObjectRender:
    """One object rendered alone on a canvas.

    Attributes:
        rgb: float32 (H, W, 3) in [0, 1], straight (not premultiplied) colour.
        alpha: float32 (H, W) anti-aliased coverage in [0, 1].
        depth_m: float32 (H, W) z-depth in metres, 0 where the object is absent.
    """

    rgb: np.ndarray
    alpha: np.ndarray
    depth_m: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """Boolean (H, W): pixels whose centre sees the object (its amodal mask)."""
        return self.depth_m > 0


@dataclass(frozen=True)
class Lighting:
    """Lights in the camera frame: a key light travelling along ``key_direction``
    (unit, e.g. gravity for a ceiling light), a head light from the camera, ambient."""

    key_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    key_intensity: float = 2.5
    head_intensity: float = 1.5
    ambient: float = 0.35


class Renderer(Protocol):
    """Renders one object at a pose, seen by a pinhole camera."""

    def render(
        self, intrinsics: Intrinsics, asset: ObjectAsset, pose: np.ndarray, lighting: Lighting
    ) -> ObjectRender: ...


def _look_along(direction: np.ndarray) -> np.ndarray:
    """A 4x4 pose whose -z axis points along ``direction`` (how pyrender aims lights)."""
    z = -direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return pose


class PyrenderRenderer:
    """Offscreen OpenGL rendering through pyrender (EGL by default, software llvmpipe here).

    One instance per process: the GL context, one pyrender scene and every mesh
    uploaded so far are kept; a render moves the camera, the lights and the asked-for
    mesh and hides the others. Colour is 4x multisampled (anti-aliased alpha); depth
    and the silhouette come from one sample per pixel, aligned to the pixel centre
    (see ``PYRENDER_PRINCIPAL_SHIFT_PX``).
    """

    def __init__(self) -> None:
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        if not hasattr(np, "infty"):
            np.infty = np.inf  # pyrender 0.1.45 still uses the alias that numpy 2 removed
        import pyrender

        self._pyrender = pyrender
        self._viewer: pyrender.OffscreenRenderer | None = None
        self._scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0])
        self._camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0, znear=0.01, zfar=100.0)
        self._scene.add(self._camera, pose=OPENCV_TO_OPENGL)
        self._key_light = self._scene.add(pyrender.DirectionalLight())
        self._head_light = self._scene.add(pyrender.DirectionalLight(), pose=np.eye(4))
        self._nodes: dict[int, tuple[ObjectAsset, pyrender.Node]] = {}

    def _node(self, asset: ObjectAsset):
        """The scene node of ``asset``'s mesh, added (hidden) on first use."""
        entry = self._nodes.get(id(asset))
        if entry is None or entry[0] is not asset:
            if entry is not None:
                self._scene.remove_node(entry[1])
            mesh = self._pyrender.Mesh.from_trimesh(asset.mesh, smooth=True)
            mesh.is_visible = False
            entry = (asset, self._scene.add(mesh))
            self._nodes[id(asset)] = entry
        return entry[1]

    def _canvas(self, width: int, height: int):
        if self._viewer is None:
            self._viewer = self._pyrender.OffscreenRenderer(width, height)
        else:
            self._viewer.viewport_width, self._viewer.viewport_height = width, height
        return self._viewer

    def render(
        self, intrinsics: Intrinsics, asset: ObjectAsset, pose: np.ndarray, lighting: Lighting
    ) -> ObjectRender:
        """Render ``asset`` at camera-from-object ``pose`` (4x4, metres, OpenCV frame)."""
        k = intrinsics
        shift_u, shift_v = PYRENDER_PRINCIPAL_SHIFT_PX
        camera = self._camera
        camera.fx, camera.fy, camera.cx, camera.cy = k.fx, k.fy, k.cx + shift_u, k.cy + shift_v
        self._scene.ambient_light = np.full(3, lighting.ambient)
        self._key_light.light.intensity = lighting.key_intensity
        self._scene.set_pose(self._key_light, _look_along(np.array(lighting.key_direction)))
        self._head_light.light.intensity = lighting.head_intensity
        node = self._node(asset)
        self._scene.set_pose(node, np.asarray(pose, dtype=np.float64))
        node.mesh.is_visible = True
        try:
            color, depth = self._canvas(k.width, k.height).render(
                self._scene, flags=self._pyrender.RenderFlags.RGBA
            )
        finally:
            node.mesh.is_visible = False
        alpha = color[..., 3].astype(np.float32) / 255.0
        rgb = np.divide(
            color[..., :3].astype(np.float32) / 255.0,
            alpha[..., None],
            out=np.zeros((k.height, k.width, 3), dtype=np.float32),
            where=alpha[..., None] > 0,
        )
        return ObjectRender(np.clip(rgb, 0.0, 1.0), alpha, depth.astype(np.float32))

    def close(self) -> None:
        """Release this renderer's GL resources and context.

        pyrender's own ``delete`` also calls ``eglTerminate`` on the display, which EGL
        shares across the process, so it would end every other renderer's context too;
        here only this context is destroyed.
        """
        if self._viewer is None:
            return
        platform = self._viewer._platform
        platform.make_current()
        self._viewer._renderer.delete()
        if getattr(platform, "_egl_context", None) is not None:
            from OpenGL.EGL import eglDestroyContext

            eglDestroyContext(platform._egl_display, platform._egl_context)
            # forget the display too, or the viewer's __del__ would still terminate it
            platform._egl_context, platform._egl_display = None, None
        else:
            platform.delete_context()
        self._viewer = None
        for _, node in self._nodes.values():
            self._scene.remove_node(node)
        self._nodes.clear()


@dataclass(frozen=True, eq=False)
class RenderedObject:
    """A placement rendered alone, on the part of the image around it.

    Attributes:
        placement: what was rendered.
        layer: its colour and coverage over a region of the image (see Layer).
        depth_m: float32 (h, w) z-depth over the same region, 0 where absent.
        silhouette: its full projection, including any part beyond the image.
    """

    placement: Placement
    layer: Layer
    depth_m: np.ndarray
    silhouette: Silhouette


def render_window(intrinsics: Intrinsics, placement: Placement) -> tuple[int, int, int, int]:
    """The canvas (x0, y0, width, height) a placement is rendered on (see canvas_window)."""
    return canvas_window(intrinsics, placement.vertices_m)


def render_object(
    intrinsics: Intrinsics, placement: Placement, renderer: Renderer, lighting: Lighting
) -> RenderedObject:
    """A placement rendered alone on a canvas around its projection (see render_window)."""
    x0, y0, width, height = render_window(intrinsics, placement)
    window = intrinsics.window(x0, y0, width, height)
    render = renderer.render(window, placement.asset, placement.pose, lighting)
    left, top = min(max(x0, 0), intrinsics.width), min(max(y0, 0), intrinsics.height)
    right = max(left, min(x0 + width, intrinsics.width))
    bottom = max(top, min(y0 + height, intrinsics.height))
    inside = (slice(top - y0, bottom - y0), slice(left - x0, right - x0))
    return RenderedObject(
        placement,
        Layer(render.rgb[inside], render.alpha[inside], (left, top)),
        render.depth_m[inside],
        silhouette(render.mask, (x0, y0), (intrinsics.height, intrinsics.width)),
    )
