"""Rendering objects at a scene's camera: the renderer interface and its pyrender backend.

Each object is rendered alone, so its full (amodal) silhouette and depth are known
before any occlusion; the compose stage z-tests these against the scene and each
other. Poses are 4x4 camera-from-object transforms in the OpenCV camera frame,
metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.compose import Layer
from scene3d.masks import Silhouette, canvas_part, silhouette
from scene3d.objects import ObjectAsset
from scene3d.placement import Placement

OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""Right-multiplying a camera pose by this turns an OpenCV camera into an OpenGL one."""

PYRENDER_PRINCIPAL_SHIFT_PX = {False: (0.5, 0.5), True: (0.5 - 0.125, 0.5 + 0.375)}
"""Added to (cx, cy) for pyrender so that its depth is sampled at OpenCV pixel centres, without
and with anti-aliasing.

+0.5: pyrender puts pixel centres at half-integers, OpenCV at integers. A single-sampled
framebuffer then samples each pixel at its centre. A 4x multisampled one is resolved for depth
from one sample, which Mesa places 0.125 px left of and 0.375 px above the centre; shifting by
that much more makes depth and masks exact at pixel centres there too (measured: 0.01 mm median
on a 50-degree slanted plane, against 0.6-2 mm without). The anti-aliased colour moves by the
same fraction of a pixel.
"""


def canvas_window(intrinsics: Intrinsics, vertices_m: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, width, height) in image pixels of the smallest canvas that holds the projection
    of camera-frame vertices (N, 3) with a 2-pixel margin. The projection is taken within the
    image's size beyond each border (an object reaching behind the camera is cut there)."""
    uv = intrinsics.project(vertices_m[vertices_m[:, 2] > 1e-3])
    size = np.array([intrinsics.width, intrinsics.height])
    low = np.clip(np.floor(uv.min(axis=0)) - 2, -size, 2 * size - 1).astype(int)
    high = np.clip(np.ceil(uv.max(axis=0)) + 2, low, 2 * size - 1).astype(int)
    width, height = high - low + 1
    return int(low[0]), int(low[1]), int(width), int(height)


@dataclass(frozen=True, eq=False)
class ObjectRender:
    """One object rendered alone on a canvas.

    Attributes:
        rgb: float32 (H, W, 3) in [0, 1], straight (not premultiplied) colour.
        alpha: float32 (H, W) coverage in [0, 1] (anti-aliased, or 0/1 per pixel centre).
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


RenderJob = tuple[Intrinsics, ObjectAsset, np.ndarray]
"""What to render: the canvas's camera, the object, and its 4x4 camera-from-object pose
(metres, OpenCV frame)."""


class Renderer(Protocol):
    """Renders objects, each alone, seen by pinhole cameras. Depth and masks are those at pixel
    centres; ``antialias`` asks for colour and coverage (alpha) anti-aliased over each pixel
    rather than taken at its centre."""

    def render(
        self,
        intrinsics: Intrinsics,
        asset: ObjectAsset,
        pose: np.ndarray,
        lighting: Lighting,
        antialias: bool = False,
    ) -> ObjectRender: ...

    def render_batch(
        self, jobs: list[RenderJob], lighting: Lighting, antialias: bool = False
    ) -> list[ObjectRender]:
        """Each job rendered alone, as ``render`` would; a backend may share work between them."""
        ...


def look_along(direction: np.ndarray) -> np.ndarray:
    """A 4x4 pose whose -z axis points along ``direction`` (how pyrender aims lights and OpenGL
    cameras look)."""
    z = -direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return pose


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded colour in [0, 1] as linear light (the IEC 61966-2-1 curve, the one pyrender's
    shader applies to texels)."""
    srgb = np.asarray(srgb, np.float64)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


VERTEX_COLOUR_MATERIAL = {
    "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
    "metallicFactor": 0.0,
    "roughnessFactor": 0.6,
}
"""The material of a mesh coloured per vertex or face: white, matte, opaque, as
scene3d.objects.white_material is for a textured one."""


def pyrender_mesh(pyrender, mesh):
    """``mesh`` (trimesh) as a pyrender Mesh that shows its colours as they are written.

    A textured mesh is taken as it is (its texels are sRGB and the shader linearises them).
    A mesh coloured per vertex or face stores sRGB bytes too (PLY, GLB as scene3d saves them),
    but pyrender multiplies those into the linear light before the shader's 1/2.2 output
    encoding, which lifts every channel towards white (the LM-O ape's red (150, 55, 56)
    rendered as (141, 90, 91)). Its colours are linearised here, made opaque, and given
    VERTEX_COLOUR_MATERIAL instead of pyrender's translucent, partly metallic default.
    """
    kind = getattr(mesh.visual, "kind", None)
    if kind not in ("vertex", "face"):
        return pyrender.Mesh.from_trimesh(mesh, smooth=True)
    built = pyrender.Mesh.from_trimesh(mesh, smooth=kind == "vertex")  # a material here drops the colours
    for primitive in built.primitives:
        primitive.material = pyrender.MetallicRoughnessMaterial(alphaMode="OPAQUE", **VERTEX_COLOUR_MATERIAL)
        if primitive.color_0 is not None:
            colour = np.ones_like(primitive.color_0)
            colour[:, :3] = srgb_to_linear(primitive.color_0[:, :3])
            primitive.color_0 = colour
    return built


LLVMPIPE_THREADS = 0
"""Mesa's software rasteriser (llvmpipe) draws in the calling thread: its helper threads cost more
in hand-offs than they win on canvases this small (measured: 12-16% less CPU time per composite,
and a 2-worker job no slower), and the worker processes are the parallelism. ``LP_NUM_THREADS``
set by the user is kept; GPU drivers ignore it."""

MAX_PASS_WIDTH_PX = 4096
"""Canvases rendered in one pass sit side by side in a framebuffer at most this wide."""


def pass_groups(widths_px: list[int], max_width_px: int = MAX_PASS_WIDTH_PX) -> list[list[int]]:
    """Indices of canvases split, in order, into runs whose widths add up to at most
    ``max_width_px`` (a canvas wider than that alone)."""
    groups: list[list[int]] = []
    used = max_width_px
    for index, width in enumerate(widths_px):
        if used + width > max_width_px:
            groups.append([])
            used = 0
        groups[-1].append(index)
        used += width
    return groups


class PyrenderRenderer:
    """Offscreen OpenGL rendering with pyrender's shaders (EGL by default, software llvmpipe here).

    One instance per process: the GL context, one pyrender scene and every mesh uploaded so
    far are kept. A batch of objects is drawn in one pass: each on its own canvas, the canvases
    side by side in one framebuffer (each canvas its own viewport and projection, so a canvas
    holds exactly what rendering it alone would), then read back once. Colour, depth and the
    silhouette are those at each pixel's centre (see ``PYRENDER_PRINCIPAL_SHIFT_PX``); with
    ``antialias``, colour and alpha are 4x multisampled, which costs Mesa's software renderer
    (llvmpipe) about three times the drawing time, and depth and silhouette still come from
    one sample per pixel, aligned to its centre.
    """

    def __init__(self) -> None:
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        os.environ.setdefault("LP_NUM_THREADS", str(LLVMPIPE_THREADS))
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
        self._context_stale = True
        """Whether meshes were added or removed since the GL context last took the scene's."""

    def _node(self, asset: ObjectAsset):
        """The scene node of ``asset``'s mesh, added on first use."""
        entry = self._nodes.get(id(asset))
        if entry is None or entry[0] is not asset:
            if entry is not None:
                self._scene.remove_node(entry[1])
            entry = (asset, self._scene.add(pyrender_mesh(self._pyrender, asset.mesh)))
            self._nodes[id(asset)] = entry
            self._context_stale = True
        return entry[1]

    def _gl_renderer(self, width: int, height: int):
        """pyrender's GL renderer with its context current and a framebuffer of at least this
        size (grown to powers of two, never shrunk, so a new size is rarely needed)."""
        if self._viewer is None:
            self._viewer = self._pyrender.OffscreenRenderer(1, 1)
        self._viewer._platform.make_current()
        renderer = self._viewer._renderer
        renderer.viewport_width = max(renderer.viewport_width, 1 << (width - 1).bit_length())
        renderer.viewport_height = max(renderer.viewport_height, 1 << (height - 1).bit_length())
        return renderer

    def render(
        self,
        intrinsics: Intrinsics,
        asset: ObjectAsset,
        pose: np.ndarray,
        lighting: Lighting,
        antialias: bool = False,
    ) -> ObjectRender:
        """Render ``asset`` at camera-from-object ``pose`` (4x4, metres, OpenCV frame)."""
        return self.render_batch([(intrinsics, asset, pose)], lighting, antialias)[0]

    def render_batch(
        self, jobs: list[RenderJob], lighting: Lighting, antialias: bool = False
    ) -> list[ObjectRender]:
        """Each job rendered alone on its own canvas, in as few passes as MAX_PASS_WIDTH_PX allows."""
        self._scene.ambient_light = np.full(3, lighting.ambient)
        self._key_light.light.intensity = lighting.key_intensity
        self._scene.set_pose(self._key_light, look_along(np.array(lighting.key_direction)))
        self._head_light.light.intensity = lighting.head_intensity
        renders: list[ObjectRender] = []
        for group in pass_groups([k.width for k, _, _ in jobs]):
            renders += self._render_pass([jobs[i] for i in group], antialias)
        return renders

    def _render_pass(self, jobs: list[RenderJob], antialias: bool) -> list[ObjectRender]:
        """The jobs' canvases left to right along the bottom of the framebuffer, drawn (into the
        multisampled framebuffer if ``antialias``, else straight into the single-sampled one)
        and read back once (only the region they cover is cleared and read)."""
        from OpenGL import GL
        from pyrender.constants import ProgramFlags, RenderFlags

        lefts = np.cumsum([0] + [k.width for k, _, _ in jobs])
        width, height = int(lefts[-1]), max(k.height for k, _, _ in jobs)
        nodes = [self._node(asset) for _, asset, _ in jobs]
        renderer = self._gl_renderer(width, height)
        flags = RenderFlags.RGBA | RenderFlags.OFFSCREEN
        if self._context_stale:
            renderer._update_context(self._scene, flags)
            self._context_stale = False
        renderer._configure_main_framebuffer()
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, renderer._main_fb_ms if antialias else renderer._main_fb)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthMask(GL.GL_TRUE)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glDepthRange(0.0, 1.0)
        GL.glClearColor(*self._scene.bg_color)
        GL.glEnable(GL.GL_SCISSOR_TEST)
        GL.glScissor(0, 0, width, height)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glDisable(GL.GL_SCISSOR_TEST)
        (GL.glEnable if antialias else GL.glDisable)(GL.GL_MULTISAMPLE)
        view = np.linalg.inv(OPENCV_TO_OPENGL)
        shift_u, shift_v = PYRENDER_PRINCIPAL_SHIFT_PX[antialias]
        camera = self._camera
        program = None
        lit: set[int] = set()  # programs given this pass's view and lights (uniforms persist)
        for (k, _, pose), node, left in zip(jobs, nodes, lefts, strict=False):
            camera.fx, camera.fy, camera.cx, camera.cy = k.fx, k.fy, k.cx + shift_u, k.cy + shift_v
            projection = camera.get_projection_matrix(k.width, k.height)
            GL.glViewport(int(left), 0, k.width, k.height)
            for primitive in node.mesh.primitives:
                program = renderer._get_primitive_program(primitive, flags, ProgramFlags.USE_MATERIAL)
                program._bind()
                if id(program) not in lit:
                    program.set_uniform("V", view)
                    program.set_uniform("cam_pos", np.zeros(3))
                    renderer._bind_lighting(self._scene, program, node, flags)
                    lit.add(id(program))
                program.set_uniform("P", projection)
                renderer._bind_and_draw_primitive(primitive, np.asarray(pose, np.float64), program, flags)
                renderer._reset_active_textures()
        if program is not None:
            program._unbind()
        colour, depth = self._read_back(renderer, width, height, antialias)
        return [
            _object_render(
                colour[-k.height :, left : left + k.width], depth[-k.height :, left : left + k.width]
            )
            for (k, _, _), left in zip(jobs, lefts, strict=False)
        ]

    def _read_back(self, renderer, width: int, height: int, resolve: bool) -> tuple[np.ndarray, np.ndarray]:
        """The framebuffer's bottom-left ``width`` x ``height`` pixels (first resolved from the
        multisampled one if ``resolve``), top row first: premultiplied RGBA uint8 (height,
        width, 4) and z-depth float32 (height, width) in metres, 0 where nothing was drawn."""
        from OpenGL import GL

        if resolve:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, renderer._main_fb)
            for buffer in (GL.GL_COLOR_BUFFER_BIT, GL.GL_DEPTH_BUFFER_BIT):
                GL.glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, buffer, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, renderer._main_fb)
        window = np.frombuffer(
            GL.glReadPixels(0, 0, width, height, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT), np.float32
        )
        window = window.reshape(height, width)[::-1]
        colour = np.frombuffer(
            GL.glReadPixels(0, 0, width, height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE), np.uint8
        )
        near, far = self._camera.znear, self._camera.zfar
        ndc = 2.0 * window - 1.0
        depth = np.where(window < 1.0, (2.0 * near * far) / (far + near - ndc * (far - near)), 0.0)
        return colour.reshape(height, width, 4)[::-1], depth.astype(np.float32)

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
        self._context_stale = True


def _object_render(color: np.ndarray, depth_m: np.ndarray) -> ObjectRender:
    """An ObjectRender of a canvas read back: RGBA uint8 (h, w, 4) premultiplied by its
    coverage, and z-depth (h, w) in metres."""
    alpha = color[..., 3].astype(np.float32) / 255.0
    rgb = np.divide(
        color[..., :3].astype(np.float32) / 255.0,
        alpha[..., None],
        out=np.zeros((*alpha.shape, 3), dtype=np.float32),
        where=alpha[..., None] > 0,
    )
    return ObjectRender(np.clip(rgb, 0.0, 1.0), alpha, depth_m.astype(np.float32))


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
    """The canvas (x0, y0, width, height) a placement is rendered on (see canvas_window): that of
    its convex hull's vertices, the same as all its vertices' when the hull is in front of the
    camera (a projection's extremes are hull vertices there)."""
    hull = placement.hull_vertices_m
    return canvas_window(intrinsics, hull if np.all(hull[:, 2] > 1e-3) else placement.vertices_m)


def render_objects(
    intrinsics: Intrinsics,
    placements: list[Placement],
    renderer: Renderer,
    lighting: Lighting,
    antialias: bool = False,
) -> list[RenderedObject]:
    """Each placement rendered alone on a canvas around its projection (see render_window),
    all in one batch."""
    windows = [render_window(intrinsics, p) for p in placements]
    jobs = [(intrinsics.window(*w), p.asset, p.pose) for w, p in zip(windows, placements, strict=True)]
    renders = renderer.render_batch(jobs, lighting, antialias)
    return [
        _rendered_object(intrinsics, p, w, r) for p, w, r in zip(placements, windows, renders, strict=True)
    ]


def _rendered_object(
    intrinsics: Intrinsics, placement: Placement, window: tuple[int, int, int, int], render: ObjectRender
) -> RenderedObject:
    """The RenderedObject of a placement's render on the canvas ``window`` (x0, y0, width, height)."""
    x0, y0, width, height = window
    (rows, cols), inside = canvas_part((x0, y0), (height, width), (intrinsics.height, intrinsics.width))
    return RenderedObject(
        placement,
        Layer(render.rgb[inside], render.alpha[inside], (cols.start, rows.start)),
        render.depth_m[inside],
        silhouette(render.mask, (x0, y0), (intrinsics.height, intrinsics.width)),
    )
