"""Textured meshes for the built-in object library: solids of revolution from (radius, z)
profiles, tubes swept along a path, boxes textured from a net atlas, and texture atlases.

Object frame: metres, z up, base on z = 0, centred on the z axis (see scene3d.objects). UVs
have v = 0 at a texture image's last row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image


def _grid_faces(rows: int, cols: int) -> np.ndarray:
    """Two triangles per cell of a row-major (rows, cols) vertex grid, shape (2 (rows-1) (cols-1), 3).

    Triangles wind counter-clockwise seen from the side that (d column) x (d row) points to.
    """
    index = np.arange(rows * cols).reshape(rows, cols)
    a, b = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
    c, d = index[1:, :-1].ravel(), index[1:, 1:].ravel()
    return np.concatenate([np.stack([a, b, d], axis=1), np.stack([a, d, c], axis=1)])


def profile_v(profile_rz_m: np.ndarray) -> np.ndarray:
    """Arc-length fraction along a (N, 2) polyline at each of its points, shape (N,): 0 first, 1 last."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(profile_rz_m, axis=0), axis=1))])
    return arc / arc[-1]


def revolve_surface(profile_rz_m: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (N, 3), faces (F, 3) and UVs (N, 2) of :func:`revolve`, degenerate faces included."""
    profile = np.asarray(profile_rz_m, dtype=np.float64)
    v = profile_v(profile)
    theta = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    radius, height = profile[:, 0], profile[:, 1]
    rows, cols = len(profile), segments + 1
    vertices = np.stack(
        [
            np.outer(radius, np.cos(theta)).ravel(),
            np.outer(radius, np.sin(theta)).ravel(),
            np.repeat(height, cols),
        ],
        axis=1,
    )
    uv = np.stack([np.tile(theta / (2.0 * np.pi), rows), np.repeat(v, cols)], axis=1)
    return vertices, _grid_faces(rows, cols), uv


def textured_mesh(
    vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, texture_rgb: np.ndarray
) -> trimesh.Trimesh:
    """A mesh with one base-colour texture (white factor: pyrender would dim it), zero-area faces dropped.

    ``vertices`` (N, 3) metres, ``faces`` (F, 3), ``uv`` (N, 2) with v = 0 at the image's last row.
    """
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(texture_rgb),
        baseColorFactor=[255, 255, 255, 255],
        metallicFactor=0.0,
        roughnessFactor=0.6,
    )
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.update_faces(mesh.area_faces > 1e-12)
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    return mesh


def revolve(profile_rz_m: np.ndarray, texture_rgb: np.ndarray, segments: int = 64) -> trimesh.Trimesh:
    """A textured solid of revolution about the z axis.

    ``profile_rz_m`` (N, 2) lists (radius, z) from the bottom centre (radius 0) to the
    top centre (radius 0). The texture's u runs once around, counter-clockwise seen
    from above, so the image reads left to right from outside (a seam column is
    duplicated); v runs along the profile's arc
    length, bottom (v = 0, the image's last row) to top (v = 1, its first row).
    A profile that turns back down (over a rim, down an inner wall to an inner floor)
    makes a hollow vessel whose inner faces face the cavity.
    """
    return textured_mesh(*revolve_surface(profile_rz_m, segments), texture_rgb)


@dataclass(frozen=True, eq=False)
class RevolveProfile:
    """A revolve profile made of named parts.

    Attributes:
        points: (N, 2) (radius, z) in metres, bottom centre to top centre (see :func:`revolve`).
        spans: each part's (start, end) arc-length fraction v; parts tile [0, 1] in order.
    """

    points: np.ndarray
    spans: dict[str, tuple[float, float]]

    @classmethod
    def join(cls, parts: dict[str, list[tuple[float, float]] | np.ndarray]) -> RevolveProfile:
        """Concatenate named runs of (radius, z) points; a part spans from the previous part's last point."""
        runs = [np.asarray(points, dtype=np.float64).reshape(-1, 2) for points in parts.values()]
        points = np.concatenate(runs)
        v = profile_v(points)
        ends = np.cumsum([len(run) for run in runs]) - 1
        starts = np.concatenate([[0], ends[:-1]])
        spans = {name: (float(v[s]), float(v[e])) for name, s, e in zip(parts, starts, ends, strict=True)}
        return cls(points, spans)

    def wrap_shape(self, radius_m: float, width_px: int) -> tuple[int, int]:
        """(height, width) px of a wrap texture whose pixels are square on the surface at ``radius_m``."""
        length = np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum()
        return round(width_px * length / (2.0 * np.pi * radius_m)), width_px

    def rows(self, part: str, height_px: int) -> tuple[int, int]:
        """Image rows [top, bottom) that part ``part`` covers in a wrap texture ``height_px`` tall."""
        v0, v1 = self.spans[part]
        return round((1.0 - v1) * height_px), round((1.0 - v0) * height_px)


def elliptical_arc(
    centre_rz: tuple[float, float], radii_rz: tuple[float, float], degrees: tuple[float, float], steps: int
) -> np.ndarray:
    """(steps, 2) points centre + radii * (cos t, sin t) for t stepping from ``degrees[0]`` (excluded)
    to ``degrees[1]`` (included): an elliptical arc continuing a profile from its start point."""
    t = np.radians(np.linspace(degrees[0], degrees[1], steps + 1)[1:])
    return np.stack([centre_rz[0] + radii_rz[0] * np.cos(t), centre_rz[1] + radii_rz[1] * np.sin(t)], axis=1)


def half_round_rim(outer_r_m: float, inner_r_m: float, top_z_m: float, steps: int = 8) -> np.ndarray:
    """(steps, 2) half-round rim from the outer wall's top (outer_r, top - t/2), excluded, over the top
    (z = top_z) to the inner wall's top (inner_r, top - t/2), for wall thickness t = outer_r - inner_r."""
    half = (outer_r_m - inner_r_m) / 2.0
    return elliptical_arc((inner_r_m + half, top_z_m - half), (half, half), (0.0, 180.0), steps)


def sweep_tube(
    path_m: np.ndarray, half_axes_m: tuple[float, float], across: np.ndarray, sides: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An open tube of elliptical section swept along a planar path, outward-facing.

    ``path_m`` (N, 3) is the centreline, in a plane perpendicular to the unit vector
    ``across``; the section's half-axes are ``half_axes_m`` = (in the plane, along
    ``across``). Returns vertices (N (sides + 1), 3), faces and UVs (u around the
    section, v along the path, both in [0, 1]). The ends are left open.
    """
    tangent = np.gradient(path_m, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.cross(across, tangent)
    phi = np.linspace(0.0, 2.0 * np.pi, sides + 1)
    offsets = (
        half_axes_m[0] * np.cos(phi)[None, :, None] * normal[:, None, :]
        + half_axes_m[1] * np.sin(phi)[None, :, None] * np.asarray(across)[None, None, :]
    )
    vertices = (path_m[:, None, :] + offsets).reshape(-1, 3)
    rows, cols = len(path_m), sides + 1
    uv = np.stack([np.tile(phi / (2.0 * np.pi), rows), np.repeat(np.linspace(0.0, 1.0, rows), cols)], axis=1)
    return vertices, _grid_faces(rows, cols), uv


def box_net_px(size_m: tuple[float, float, float], px_per_m: float) -> dict[str, tuple[int, int, int, int]]:
    """Pixel rectangles (x0, y0, x1, y1) of a box's faces in its cross-shaped net texture.

    ``size_m`` = (width, depth, height) along x, y, z. The middle band holds the left
    (-x), front (-y), right (+x) and back (+y) faces side by side, each upright as seen
    from outside; the top (+z) sits above the front and the bottom (-z) below it, so
    neighbouring rectangles share the box's edges. The net is (2 d + h) x (2 w + 2 d) px.
    """
    w, d, h = (round(side * px_per_m) for side in size_m)
    return {
        "top": (d, 0, d + w, d),
        "left": (0, d, d, d + h),
        "front": (d, d, d + w, d + h),
        "right": (d + w, d, 2 * d + w, d + h),
        "back": (2 * d + w, d, 2 * d + 2 * w, d + h),
        "bottom": (d, d + h, d + w, 2 * d + h),
    }


def _box_face_frames(size_m: tuple[float, float, float]) -> dict[str, tuple[tuple[float, ...], ...]]:
    """Each face of a (w, d, h) box on z = 0 as (origin, u edge, v edge) in metres: its image's bottom-left
    corner and the edges along the image's rows and columns; u edge x v edge points outward."""
    w, d, h = size_m
    x, y = w / 2.0, d / 2.0
    return {
        "top": ((-x, -y, h), (w, 0.0, 0.0), (0.0, d, 0.0)),
        "left": ((-x, y, 0.0), (0.0, -d, 0.0), (0.0, 0.0, h)),
        "front": ((-x, -y, 0.0), (w, 0.0, 0.0), (0.0, 0.0, h)),
        "right": ((x, -y, 0.0), (0.0, d, 0.0), (0.0, 0.0, h)),
        "back": ((x, y, 0.0), (-w, 0.0, 0.0), (0.0, 0.0, h)),
        "bottom": ((-x, y, 0.0), (w, 0.0, 0.0), (0.0, -d, 0.0)),
    }


def atlas_box(
    size_m: tuple[float, float, float], texture_rgb: np.ndarray, px_per_m: float
) -> trimesh.Trimesh:
    """A box (w, d, h along x, y, z, metres; base on z = 0, centred) textured from a net atlas.

    ``texture_rgb`` is laid out as :func:`box_net_px` (size_m, px_per_m) says. Each face
    has its own four vertices (24 in all), so the UV seams between faces are exact.
    """
    height, width = texture_rgb.shape[:2]
    net = box_net_px(size_m, px_per_m)
    vertices, uv, faces = [], [], []
    for index, (face, frame) in enumerate(_box_face_frames(size_m).items()):
        origin, u_edge, v_edge = (np.asarray(vector) for vector in frame)
        vertices += [origin, origin + u_edge, origin + u_edge + v_edge, origin + v_edge]
        x0, y0, x1, y1 = net[face]
        u0, u1, v0, v1 = x0 / width, x1 / width, 1.0 - y1 / height, 1.0 - y0 / height
        uv += [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
        first = 4 * index
        faces += [(first, first + 1, first + 2), (first, first + 2, first + 3)]
    return textured_mesh(np.array(vertices), np.array(faces), np.array(uv), texture_rgb)


def stack_atlas(
    images: list[np.ndarray], pad_px: int = 32
) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
    """Stack equally wide RGB images top to bottom into one atlas; returns it and each image's UV
    rectangle (u0, v0, u1, v1) in it (v = 0 at the atlas's last row).

    Each image is padded above and below with ``pad_px`` copies of its edge rows: near a
    revolve's axis, u changes fast, so the GPU samples coarse mipmap levels there, which
    would otherwise mix in the neighbouring image (or, wrapping, the atlas's far edge).
    """
    padded = [np.pad(image, ((pad_px, pad_px), (0, 0), (0, 0)), mode="edge") for image in images]
    atlas = np.concatenate(padded)
    bottoms = len(atlas) - np.cumsum([len(image) for image in padded]) + pad_px
    return atlas, [
        (0.0, bottom / len(atlas), 1.0, (bottom + len(image)) / len(atlas))
        for bottom, image in zip(bottoms, images, strict=True)
    ]


def revolve_wrapped(profile_rz_m: np.ndarray, wrap_rgb: np.ndarray, segments: int) -> trimesh.Trimesh:
    """:func:`revolve` with its texture ``wrap_rgb`` padded against mipmap bleeding (see stack_atlas)."""
    atlas, (rect,) = stack_atlas([wrap_rgb])
    vertices, faces, uv = revolve_surface(profile_rz_m, segments)
    return textured_mesh(vertices, faces, into_rect(uv, rect), atlas)


def into_rect(uv: np.ndarray, rect: tuple[float, float, float, float]) -> np.ndarray:
    """UVs (N, 2) in [0, 1] mapped into the atlas rectangle ``rect`` = (u0, v0, u1, v1)."""
    u0, v0, u1, v1 = rect
    return np.asarray(uv) * [u1 - u0, v1 - v0] + [u0, v0]
