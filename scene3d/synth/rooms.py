"""Procedural RGB-D rooms: mesh primitives, procedural materials, a ray tracer and a Kinect-like sensor.

A room is a :class:`RoomSpec`: a list of labelled, textured :class:`Part` meshes, a camera pose and
ceiling lights. :func:`render_room` turns it into a :class:`scene3d.scene.Scene`.

World frame: metres, +z up, floor at z = 0; rooms put a side wall on the plane x = 0 and the back wall
on y = depth. Camera frame: OpenCV (x right, y down, z forward). Depth is exact z-depth by ray casting
through integer pixel centres, then passed through a Kinect-like noise and hole model; colour is
ray-traced with procedural textures, soft area lights, ambient occlusion, vignetting and sensor noise.
Everything random is drawn from one generator seeded by the spec, so the output bytes are the same on
every run.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from scene3d.camera import NYU_INTRINSICS, Intrinsics
from scene3d.scene import Scene
from scene3d.sensor import depth_noise_sigma_m

NYU_CLASSES = (
    "floor",
    "wall",
    "counter",
    "cabinet",
    "table",
    "object",
    "desk",
    "chair",
    "shelves",
    "bookshelf",
    "sofa",
    "ceiling",
    "door",
    "window",
)
"""NYU Depth v2 class names the generator may use; label id = position + 1."""
FLOOR, WALL, COUNTER, CABINET, TABLE, OBJECT, DESK, CHAIR, SHELVES, BOOKSHELF = range(1, 11)

# Light transport.
LIGHT_STRATA, AO_SAMPLES, AO_RADIUS_M = 2, 8, 0.4  # light samples per ray: LIGHT_STRATA ** 2

# Kinect-like depth sensor.
KINECT_BASELINE_M, MAX_RANGE_M, DISCONTINUITY_M = 0.075, 4.5, 0.1

Shape = tuple[np.ndarray, np.ndarray]
"""A triangle mesh: float32 vertices (N, 3) in world metres and uint32 triangles (M, 3)."""


@dataclass(frozen=True)
class Part:
    """One triangle mesh of a room, in world coordinates (metres), with its label id and material name."""

    name: str
    label: int
    material: str
    vertices: np.ndarray
    triangles: np.ndarray


@dataclass(frozen=True)
class AreaLight:
    """A downward-facing rectangular light on a horizontal plane (world metres)."""

    centre: tuple[float, float, float]
    size: tuple[float, float]
    power: float


@dataclass(frozen=True)
class CameraPose:
    """A hand-held camera: world position (metres) and yaw / pitch / roll (degrees).

    A level camera looks along world +y; positive yaw turns it left about world z, positive pitch
    tilts it down about the camera x axis, positive roll turns the image about the optical axis.
    """

    position: tuple[float, float, float]
    pitch_deg: float
    yaw_deg: float
    roll_deg: float


# ---------------------------------------------------------------------------------------------------
# Mesh primitives (world metres, +z up)


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> Shape:
    """Vertices (8, 3) and outward-facing triangles (12, 3) of an axis-aligned box from ``lo`` to ``hi``."""
    corners = np.array([[(lo, hi)[(i >> a) & 1][a] for a in range(3)] for i in range(8)], dtype=np.float32)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    triangles = [tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))]
    return corners, np.array(triangles, dtype=np.uint32)


def cylinder(centre: tuple[float, float], z0: float, radius: float, height: float) -> Shape:
    """Vertices and triangles of a closed vertical cylinder standing on z = ``z0`` (metres)."""
    mesh = o3d.geometry.TriangleMesh.create_cylinder(radius=radius, height=height, resolution=64, split=1)
    vertices = np.asarray(mesh.vertices) + np.array([centre[0], centre[1], z0 + height / 2])
    return vertices.astype(np.float32), np.asarray(mesh.triangles).astype(np.uint32)


def sphere(centre: tuple[float, float, float], radius: float) -> Shape:
    """Vertices and triangles of a sphere (metres)."""
    mesh = o3d.geometry.TriangleMesh.create_sphere(radius=radius, resolution=24)
    vertices = np.asarray(mesh.vertices) + np.asarray(centre)
    return vertices.astype(np.float32), np.asarray(mesh.triangles).astype(np.uint32)


def ellipsoid(centre: tuple[float, float, float], radii: tuple[float, float, float]) -> Shape:
    """An axis-aligned ellipsoid with semi-axes ``radii`` (metres) about ``centre``."""
    vertices, triangles = sphere((0.0, 0.0, 0.0), 1.0)
    return (vertices * np.asarray(radii) + np.asarray(centre)).astype(np.float32), triangles


def lathe(
    centre: tuple[float, float], z0: float, profile: Sequence[tuple[float, float]], segments: int = 48
) -> Shape:
    """A closed surface of revolution about the vertical line through ``centre`` (world x, y).

    ``profile`` lists (radius, height above ``z0``) pairs in metres, running from the axis back to the
    axis (first and last radius 0), e.g. the outline of a plate, bowl or vase.
    """
    angles = 2 * np.pi * np.arange(segments) / segments
    vertices: list[tuple[float, float, float]] = []
    rings: list[np.ndarray] = []
    for radius, dz in profile:
        start = len(vertices)
        if radius == 0:
            vertices.append((centre[0], centre[1], z0 + dz))
            rings.append(np.full(segments, start))
        else:
            vertices.extend(
                (centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), z0 + dz) for a in angles
            )
            rings.append(start + np.arange(segments))
    triangles = []
    for a, b in itertools.pairwise(rings):
        for k in range(segments):
            k2 = (k + 1) % segments
            for tri in ((a[k], a[k2], b[k2]), (a[k], b[k2], b[k])):
                if len(set(tri)) == 3:
                    triangles.append(tri)
    return np.array(vertices, dtype=np.float32), np.array(triangles, dtype=np.uint32)


def rotation(axis: int, angle_rad: float) -> np.ndarray:
    """3x3 right-handed rotation by ``angle_rad`` about coordinate axis 0, 1 or 2."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    i, j = [a for a in range(3) if a != axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def rotated(shape: Shape, axis: int, angle_deg: float, pivot: Sequence[float]) -> Shape:
    """``shape`` turned by ``angle_deg`` (right-handed) about world axis 0, 1 or 2 through ``pivot``."""
    vertices, triangles = shape
    r = rotation(axis, np.radians(angle_deg))
    turned = (vertices.astype(np.float64) - np.asarray(pivot)) @ r.T + np.asarray(pivot)
    return turned.astype(np.float32), triangles


def room_shell(
    width: float,
    depth: float,
    height: float,
    floor_material: str,
    wall_material: str,
    right_wall: bool = False,
) -> list[Part]:
    """Floor, side wall (x = 0), back wall (y = ``depth``) and optionally a right wall (x = ``width``).

    10 cm thick slabs (metres); the floor and back wall run 1 m past the right wall.
    """
    w, d, h = width, depth, height
    parts = [
        Part("floor", FLOOR, floor_material, *box((-0.1, -1.0, -0.1), (w + 1.0, d + 0.1, 0.0))),
        Part("side_wall", WALL, wall_material, *box((-0.1, -1.0, 0.0), (0.0, d + 0.1, h))),
        Part("back_wall", WALL, wall_material, *box((0.0, d, 0.0), (w + 1.0, d + 0.1, h))),
    ]
    if right_wall:
        parts.append(Part("right_wall", WALL, wall_material, *box((w, -1.0, 0.0), (w + 0.1, d, h))))
    return parts


# ---------------------------------------------------------------------------------------------------
# Procedural materials


class ValueNoise:
    """Smooth 2-D value noise on a periodic 256 x 256 lattice of seeded random values in [0, 1)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.lattice = rng.random((256, 256))

    def cell(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """The random value of integer lattice cell (i, j)."""
        return self.lattice[np.mod(i, 256).astype(np.int64), np.mod(j, 256).astype(np.int64)]

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Noise at real coordinates (x, y), smoothstep-interpolated between lattice cells."""
        i, j = np.floor(x), np.floor(y)
        fx, fy = x - i, y - j
        fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
        top = self.cell(i, j) * (1 - fx) + self.cell(i + 1, j) * fx
        bottom = self.cell(i, j + 1) * (1 - fx) + self.cell(i + 1, j + 1) * fx
        return top * (1 - fy) + bottom * fy

    def fbm(self, x: np.ndarray, y: np.ndarray, octaves: int = 4) -> np.ndarray:
        """Fractal sum of ``octaves`` noise layers, normalised to [0, 1]."""
        total, weight = np.zeros_like(x), 0.0
        for o in range(octaves):
            scale = 2.0**o
            total += self.sample(x * scale + 17.3 * o, y * scale - 31.7 * o) / scale
            weight += 1 / scale
        return total / weight


Material = Callable[[np.ndarray, np.ndarray, ValueNoise], np.ndarray]
"""Albedo (N, 3), linear RGB in [0, 1], from world hit points (N, 3) and unit normals (N, 3)."""
Colour = tuple[float, float, float]
"""Linear RGB in [0, 1]."""


def face_coords(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar texture coordinates (s, t) in metres for axis-aligned faces.

    (x, y) on horizontal faces, (x, z) on faces facing +-y and (y, z) on faces facing +-x.
    """
    axis = np.argmax(np.abs(normals), axis=1)
    s = np.where(axis == 0, points[:, 1], points[:, 0])
    t = np.where(axis == 2, points[:, 1], points[:, 2])
    return s, t


def grid_lines(s: np.ndarray, pitch: float, width: float) -> np.ndarray:
    """1 within ``width``/2 of a multiple of ``pitch`` (metres), fading to 0 over 1.5 mm, else 0."""
    distance = np.abs(s - pitch * np.round(s / pitch))
    return np.clip((width / 2 + 0.0015 - distance) / 0.0015, 0.0, 1.0)


def mix(a: np.ndarray, b: np.ndarray | tuple, weight: np.ndarray) -> np.ndarray:
    """Per-row blend of colours: ``a`` where weight = 0, ``b`` where weight = 1."""
    return np.asarray(a) * (1 - weight[:, None]) + np.asarray(b) * weight[:, None]


def tint(colour: Colour, shade: np.ndarray) -> np.ndarray:
    """Colour (N, 3): ``colour`` scaled by the per-point factor ``shade``."""
    return np.asarray(colour) * shade[:, None]


def floor_tiles(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """45 cm stone-look ceramic tiles with 5 mm grout, in world x, y."""
    x, y = p[:, 0], p[:, 1]
    tile = 0.45
    tone = 0.88 + 0.18 * noise.cell(np.floor(x / tile), np.floor(y / tile) + 100)
    mottle = 0.9 + 0.16 * noise.fbm(x * 7 + 3, y * 7, 5)
    base = tint((0.66, 0.60, 0.53), tone * mottle)
    grout = np.maximum(grid_lines(x, tile, 0.005), grid_lines(y, tile, 0.005))
    return mix(base, (0.36, 0.33, 0.30), grout)


def paint(p: np.ndarray, n: np.ndarray, noise: ValueNoise, colour: Colour) -> np.ndarray:
    """Matt wall paint of ``colour`` with faint roller mottling."""
    s, t = face_coords(p, n)
    return tint(colour, 0.97 + 0.05 * noise.fbm(s * 3, t * 3 + 50, 3))


def painted_wall(colour: Colour, skirting: Colour, skirting_m: float = 0.09) -> Material:
    """Painted wall with a skirting board of colour ``skirting`` below z = ``skirting_m`` (metres)."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        colour_out = paint(p, n, noise, colour)
        z = p[:, 2]
        board = tint(skirting, 0.96 + 0.04 * noise.fbm(p[:, 0] * 9 + p[:, 1] * 9, z * 9, 2))
        board = mix(board, np.asarray(skirting) * 0.7, np.clip(1 - z / 0.012, 0, 1))
        colour_out = np.where((z < skirting_m)[:, None], board, colour_out)
        lip = np.clip(1 - np.abs(z - skirting_m - 0.004) / 0.004, 0, 1) * 0.25
        return colour_out * (1 - lip)[:, None]

    return material


def stone(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Light quartz worktop with fine speckles and faint grey veins."""
    s, t = face_coords(p, n)
    veins = np.abs(np.sin((s * 2.1 + t * 1.3 + 2.5 * noise.fbm(s * 1.2 + 9, t * 1.2, 4)) * np.pi))
    base = tint((0.80, 0.78, 0.74), 0.95 + 0.05 * noise.fbm(s * 4 + 70, t * 4, 3))
    base = mix(base, (0.52, 0.51, 0.50), 0.5 * np.clip(1 - veins / 0.06, 0, 1))
    speckle = noise.sample(s * 260 + 11, t * 260 + 5)
    return mix(base, (0.45, 0.43, 0.41), np.clip((speckle - 0.88) * 5, 0, 0.5))


def wood_strips(colour: Colour, dark: Colour, strip_m: float, joint_m: float | None = None) -> Material:
    """Wood in ``strip_m`` wide strips (metres) with grain streaks and dark seams.

    Strips run along world x on horizontal and y-facing faces (along y on x-facing ones). With
    ``joint_m``, strips are boards of that length with staggered end joints (floorboards).
    """

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        strip = np.floor(t / strip_m)
        tone = 0.85 + 0.25 * noise.cell(strip + 7, strip * 3)
        if joint_m is not None:
            along = s + joint_m * noise.cell(strip + 31, strip + 3)
            tone = 0.85 + 0.25 * noise.cell(strip + 7, np.floor(along / joint_m) * 5 + strip * 3)
        grain = noise.fbm(s * 4 + strip * 13.1, t * 90, 4)
        rings = 0.5 + 0.5 * np.sin((s * 9 + 6 * grain + strip) * np.pi)
        base = tint(colour, tone * (0.88 + 0.14 * rings))
        seams = grid_lines(t, strip_m, 0.0015) * 0.6
        if joint_m is not None:
            seams = np.maximum(seams, grid_lines(along, joint_m, 0.0015) * 0.6)
        return mix(base, dark, seams)

    return material


def bamboo(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Pale bamboo: 2 cm strips along world x."""
    s, t = face_coords(p, n)
    strip = np.floor(t / 0.02)
    tone = 0.92 + 0.12 * noise.cell(strip + 50, strip)
    return tint((0.80, 0.64, 0.42), tone * (0.93 + 0.1 * noise.fbm(s * 6, t * 120 + 3, 3)))


def door_fronts(
    s: np.ndarray,
    z: np.ndarray,
    z0: float,
    z1: float,
    drawers: bool,
    door_width: float,
    drawer_height: float = 0.16,
) -> tuple[np.ndarray, ...]:
    """Masks of a shaker door run from z0 to z1 (metres): gaps, frame shading (-1..1) and handles.

    ``s`` runs along the run from its left end (metres); doors are ``door_width`` wide, and with
    ``drawers`` a row of ``drawer_height`` drawers sits above them.
    """
    column = np.floor(s / door_width)
    u = s - column * door_width
    split = z1 - drawer_height if drawers else z1
    in_drawer = z > split
    gap = np.maximum(grid_lines(s, door_width, 0.003), grid_lines(z - z0, 1e3, 0.006))
    gap = np.maximum(gap, np.maximum(grid_lines(z - split, 1e3, 0.003), grid_lines(z - z1, 1e3, 0.006)))
    bottom = np.where(in_drawer, split, z0)
    top = np.where(in_drawer, z1, split)
    inset = np.where(in_drawer, 0.03, 0.065)
    inner_u, inner_z = (u > inset) & (u < door_width - inset), (z > bottom + inset) & (z < top - inset)
    near_left_or_top = (np.abs(u - inset) < 0.006) | (np.abs(z - (top - inset)) < 0.006)
    near_right_or_bottom = (np.abs(u - door_width + inset) < 0.006) | (np.abs(z - bottom - inset) < 0.006)
    frame = np.where(inner_u & inner_z & near_left_or_top, -1.0, 0.0)
    frame = np.where(inner_u & inner_z & near_right_or_bottom, 1.0, frame)
    handle_u = np.where(np.mod(column, 2) == 0, door_width - 0.035, 0.035)
    door_handle_z = split - 0.10 if drawers else z0 + 0.09
    handle_z = np.where(in_drawer, (split + z1) / 2, door_handle_z)
    door_handle = (np.abs(u - handle_u) < 0.006) & (np.abs(z - handle_z) < 0.065) & ~in_drawer
    drawer_handle = in_drawer & (np.abs(u - door_width / 2) < 0.08) & (np.abs(z - handle_z) < 0.006)
    return gap, frame, door_handle | drawer_handle


def painted_doors(
    colour: Colour,
    z0: float,
    z1: float,
    drawers: bool,
    door_width: float,
    x0: float = 0.0,
    drawer_height: float = 0.16,
) -> Material:
    """Painted cabinet fronts (faces towards -y) with door gaps, shaker frames and steel handles.

    The run spans z0..z1 (metres) and starts at world x = ``x0``; see :func:`door_fronts`.
    """

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        base = tint(colour, 0.97 + 0.04 * noise.fbm(s * 5 + 20, t * 5, 3))
        front = n[:, 1] < -0.9
        gap, frame, handle = door_fronts(s - x0, p[:, 2], z0, z1, drawers, door_width, drawer_height)
        shaded = base * (1 + 0.18 * frame)[:, None]
        shaded = mix(shaded, (0.08, 0.08, 0.07), gap)
        shaded[handle] = (0.70, 0.70, 0.68)
        return np.where(front[:, None], shaded, base)

    return material


def flat(colour: Colour, variation: float) -> Material:
    """A material of one colour with low-frequency brightness variation of +-``variation``."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        return tint(colour, 1 + variation * (2 * noise.fbm(s * 8 + 5, t * 8 + 5, 3) - 1))

    return material


def brushed(colour: Colour) -> Material:
    """Brushed metal of ``colour``: fine streaks along the face's t coordinate."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        return tint(colour, 0.9 + 0.15 * noise.fbm(s * 3, t * 300, 3))

    return material


def fabric(colour: Colour, weave_m: float = 0.003) -> Material:
    """Woven upholstery: a fine two-way weave of pitch ``weave_m`` (metres) and soft mottling."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        weave = 0.5 + 0.25 * (np.sin(s * np.pi / weave_m) + np.sin(t * np.pi / weave_m))
        mottle = noise.fbm(s * 12 + 3, t * 12 - 7, 3)
        return tint(colour, 0.86 + 0.1 * weave + 0.12 * mottle)

    return material


def carpet(colour: Colour) -> Material:
    """Low-pile carpet in world x, y: 1 cm fibre tufts, a faint 50 cm tile grid and broad tonal drift."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        x, y = p[:, 0], p[:, 1]
        tufts = noise.sample(x * 110 + 5, y * 110 - 9)
        drift = noise.fbm(x * 1.5, y * 1.5 + 40, 3)
        seams = np.maximum(grid_lines(x, 0.5, 0.002), grid_lines(y, 0.5, 0.002))
        return tint(colour, (0.72 + 0.36 * tufts + 0.2 * drift) * (1 - 0.15 * seams))

    return material


def rug(lo: tuple[float, float], hi: tuple[float, float], field_colour: Colour, border: Colour) -> Material:
    """A woven rug spanning world (x, y) ``lo``..``hi`` (metres): a border band and a diamond lattice."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        x, y = p[:, 0], p[:, 1]
        edge = np.minimum(np.minimum(x - lo[0], hi[0] - x), np.minimum(y - lo[1], hi[1] - y))
        lattice = np.abs(np.mod(x + y, 0.3) - 0.15) + np.abs(np.mod(x - y, 0.3) - 0.15)
        motif = np.clip(1 - np.abs(lattice - 0.12) / 0.012, 0, 1)
        colour = mix(np.tile(np.asarray(field_colour), (len(p), 1)), border, 0.7 * motif)
        band = ((edge > 0.05) & (edge < 0.16)) | (edge < 0.025)
        colour[band] = border
        return colour * (0.85 + 0.2 * noise.sample(x * 500, y * 500) + 0.05 * noise.fbm(x, y, 2))[:, None]

    return material


def book(colour: Colour, standing: bool) -> Material:
    """A hardback: coloured cover, spine (facing -y) with two gilt bands, cream page edges.

    A ``standing`` book shows its pages on top; a lying one on its +-x sides.
    """

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        cover = tint(colour, 0.9 + 0.15 * noise.fbm(s * 30 + 1, t * 30, 3))
        pages = tint((0.86, 0.82, 0.70), 0.9 + 0.1 * noise.sample(s * 900, t * 900))
        page_face = np.abs(n[:, 2]) > 0.9 if standing else np.abs(n[:, 0]) > 0.9
        colour_out = np.where(page_face[:, None], pages, cover)
        spine = n[:, 1] < -0.9
        along = p[:, 2] if standing else p[:, 0]
        bands = (np.mod(along * 40 + 0.5 * noise.cell(np.floor(s * 50), 3), 4.0) < 0.35) & spine
        colour_out[bands] = (0.72, 0.60, 0.30)
        return colour_out

    return material


def cardboard(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Brown corrugated board with a paler tape strip along x on top."""
    s, t = face_coords(p, n)
    colour = tint((0.58, 0.42, 0.26), 0.9 + 0.12 * noise.fbm(s * 20, t * 20 + 9, 3))
    tape = (n[:, 2] > 0.9) & (np.abs(np.mod(p[:, 1] * 12.5, 1.0) - 0.5) < 0.12)
    colour[tape] = (0.70, 0.58, 0.42)
    return colour


def wicker(colour: Colour) -> Material:
    """A woven basket: basket-weave checker of 1.5 cm cells with strand shading."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        s, t = face_coords(p, n)
        cell = np.mod(np.floor(s / 0.015) + np.floor(t / 0.015), 2)
        strand = np.where(
            cell == 0, np.sin(np.mod(t, 0.015) / 0.015 * np.pi), np.sin(np.mod(s, 0.015) / 0.015 * np.pi)
        )
        return tint(colour, 0.7 + 0.35 * strand + 0.1 * noise.fbm(s * 20, t * 20, 2))

    return material


def foliage(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Leafy green in world coordinates: clumps of light and dark leaves."""
    leaves = noise.fbm(p[:, 0] * 60 + p[:, 2] * 40, p[:, 1] * 60 - p[:, 2] * 40, 3)
    dark, light = np.array([0.10, 0.25, 0.08]), np.array([0.30, 0.52, 0.18])
    return mix(np.tile(dark, (len(p), 1)), light, np.clip((leaves - 0.35) * 2.5, 0, 1))


def keyboard_keys(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """A dark keyboard: a grid of light-grey 1.9 cm keys on its top face."""
    colour = np.tile(np.array([0.08, 0.08, 0.09]), (len(p), 1))
    row = np.floor(p[:, 1] / 0.019)
    along = p[:, 0] + 0.006 * np.mod(row, 3)
    key = (grid_lines(along, 0.019, 0.004) + grid_lines(p[:, 1], 0.019, 0.004)) < 0.5
    colour[(n[:, 2] > 0.9) & key] = (0.55, 0.56, 0.57)
    return colour


def framed_art(lo: tuple[float, float], hi: tuple[float, float], palette: Sequence[Colour]) -> Material:
    """A framed abstract print on a -y facing face spanning world (x, z) ``lo``..``hi`` (metres).

    Black frame, white mat, then soft colour fields drawn from ``palette``.
    """

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        x, z = p[:, 0], p[:, 2]
        edge = np.minimum(np.minimum(x - lo[0], hi[0] - x), np.minimum(z - lo[1], hi[1] - z))
        fields = np.floor(3 * noise.fbm(x * 2.5 + 11, z * 2.5 - 4, 2) * len(palette)) % len(palette)
        colour = np.asarray(palette)[fields.astype(np.int64)]
        colour = colour * (0.9 + 0.15 * noise.fbm(x * 40, z * 40, 3))[:, None]
        colour[edge < 0.07] = (0.90, 0.89, 0.86)
        colour[(edge < 0.025) | (n[:, 1] > -0.9)] = (0.05, 0.05, 0.05)
        return colour

    return material


GENERIC_MATERIALS: dict[str, Material] = {
    "floor_tiles": floor_tiles,
    "stone": stone,
    "oak": wood_strips((0.70, 0.50, 0.31), (0.42, 0.28, 0.16), 0.04),
    "walnut": wood_strips((0.30, 0.18, 0.10), (0.14, 0.08, 0.04), 0.16),
    "birch": wood_strips((0.80, 0.67, 0.50), (0.55, 0.43, 0.30), 0.3),
    "floorboards": wood_strips((0.60, 0.43, 0.28), (0.25, 0.17, 0.10), 0.14, joint_m=1.3),
    "bamboo": bamboo,
    "plinth": flat((0.16, 0.16, 0.16), 0.05),
    "navy_paint": flat((0.15, 0.21, 0.32), 0.05),
    "white_laminate": flat((0.86, 0.85, 0.81), 0.03),
    "black_plastic": flat((0.05, 0.05, 0.05), 0.05),
    "grey_plastic": flat((0.35, 0.36, 0.37), 0.05),
    "steel_plain": brushed((0.60, 0.61, 0.63)),
    "brass": brushed((0.62, 0.48, 0.22)),
    "red_enamel": flat((0.62, 0.10, 0.08), 0.03),
    "apple_red": flat((0.55, 0.07, 0.06), 0.25),
    "apple_green": flat((0.45, 0.62, 0.15), 0.2),
    "orange_peel": flat((0.78, 0.36, 0.05), 0.15),
    "white_china": flat((0.90, 0.89, 0.86), 0.02),
    "teal_glaze": flat((0.12, 0.38, 0.42), 0.08),
    "terracotta": flat((0.62, 0.32, 0.20), 0.1),
    "lampshade": fabric((0.88, 0.83, 0.70), 0.002),
    "linen_seat": fabric((0.64, 0.60, 0.52)),
    "charcoal_fabric": fabric((0.16, 0.17, 0.19), 0.002),
    "screen": flat((0.03, 0.035, 0.045), 0.1),
    "keyboard": keyboard_keys,
    "cardboard": cardboard,
    "wicker": wicker((0.62, 0.48, 0.30)),
    "foliage": foliage,
    **{
        f"book_{i}{'' if standing else '_flat'}": book(colour, standing)
        for i, colour in enumerate(
            [
                (0.50, 0.08, 0.07),
                (0.10, 0.16, 0.36),
                (0.14, 0.32, 0.18),
                (0.80, 0.72, 0.55),
                (0.70, 0.45, 0.08),
                (0.12, 0.12, 0.12),
                (0.38, 0.22, 0.40),
                (0.55, 0.62, 0.64),
            ]
        )
        for standing in (True, False)
    },
}
"""Materials any room may use, by name."""
BOOK_COLOURS = 8
"""Book materials are ``book_0`` .. ``book_7`` (standing) and ``book_<i>_flat`` (lying)."""

GENERIC_SPECULAR: dict[str, tuple[float, float]] = {
    "red_enamel": (0.35, 60.0),
    "stone": (0.08, 30.0),
    "apple_red": (0.2, 30.0),
    "apple_green": (0.2, 30.0),
    "orange_peel": (0.15, 20.0),
    "floor_tiles": (0.05, 20.0),
    "white_china": (0.35, 80.0),
    "teal_glaze": (0.4, 80.0),
    "brass": (0.5, 40.0),
    "steel_plain": (0.5, 40.0),
    "screen": (0.3, 120.0),
    "floorboards": (0.06, 25.0),
    "walnut": (0.08, 30.0),
}
"""Material -> (Blinn-Phong strength, exponent) for glossy generic materials; others are matte."""


# ---------------------------------------------------------------------------------------------------
# Ray casting and shading


@dataclass(frozen=True)
class Hits:
    """First hits of N world rays.

    ``t`` is the ray parameter in ray-direction units (inf on a miss), ``part`` the index into the
    part list (-1 on a miss), ``points`` the world hit points (N, 3) in metres and ``normals`` the
    unit world normals (N, 3), turned to face the ray.
    """

    t: np.ndarray
    part: np.ndarray
    points: np.ndarray
    normals: np.ndarray


def build_raycaster(parts: list[Part]) -> o3d.t.geometry.RaycastingScene:
    """A ray-casting scene whose geometry ids are the indices into ``parts``."""
    raycaster = o3d.t.geometry.RaycastingScene()
    for i, part in enumerate(parts):
        gid = raycaster.add_triangles(o3d.core.Tensor(part.vertices), o3d.core.Tensor(part.triangles))
        assert gid == i
    return raycaster


def camera_to_world(pose: CameraPose) -> np.ndarray:
    """Rotation (3, 3) taking camera-frame (OpenCV) directions to world (+z up) directions.

    Level camera looks along world +y; then yaw left about world z, pitch down about camera x,
    roll about the optical axis.
    """
    level = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return (
        rotation(2, np.radians(pose.yaw_deg))
        @ level
        @ rotation(0, -np.radians(pose.pitch_deg))
        @ rotation(2, np.radians(pose.roll_deg))
    )


def world_from_camera(pose: CameraPose) -> np.ndarray:
    """4x4 world-from-camera transform (OpenCV camera axes) of a CameraPose."""
    transform = np.eye(4)
    transform[:3, :3] = camera_to_world(pose)
    transform[:3, 3] = pose.position
    return transform


def camera_path(start: CameraPose, end: CameraPose, frames: int) -> list[CameraPose]:
    """``frames`` camera poses from ``start`` to ``end``, position and angles evenly between."""
    return [
        CameraPose(
            tuple(float(v) for v in np.add(start.position, t * np.subtract(end.position, start.position))),
            start.pitch_deg + t * (end.pitch_deg - start.pitch_deg),
            start.yaw_deg + t * (end.yaw_deg - start.yaw_deg),
            start.roll_deg + t * (end.roll_deg - start.roll_deg),
        )
        for t in np.linspace(0.0, 1.0, frames)
    ]


def cast(raycaster: o3d.t.geometry.RaycastingScene, origin: np.ndarray, directions: np.ndarray) -> Hits:
    """Cast rays from one world ``origin`` along world ``directions`` (N, 3)."""
    rays = np.hstack([np.broadcast_to(origin, directions.shape), directions]).astype(np.float32)
    result = raycaster.cast_rays(o3d.core.Tensor(rays))
    t = result["t_hit"].numpy().astype(np.float64)
    ids = result["geometry_ids"].numpy().astype(np.int64)
    part = np.where(ids == o3d.t.geometry.RaycastingScene.INVALID_ID, -1, ids)
    normals = result["primitive_normals"].numpy().astype(np.float64)
    normals *= -np.sign(np.sum(normals * directions, axis=1, keepdims=True) + 1e-12)
    points = origin + np.where(np.isfinite(t), t, 0.0)[:, None] * directions
    return Hits(t, part, points, normals)


@dataclass(frozen=True)
class RoomSpec:
    """Everything that decides one rendered frame.

    Attributes:
        scene_id: folder name / scene id.
        seed: seeds every random draw of the render (noise lattice, light samples, sensor noise).
        parts: the room's meshes (world metres); geometry ids are their indices.
        camera: the hand-held camera pose.
        lights: ceiling area lights.
        materials: material name -> albedo function, for every material the parts use.
        specular: material name -> (Blinn-Phong strength, exponent); missing materials are matte.
        metadata: scene-specific metadata written after the common fields (generator, seed, camera).
        dropout_blobs: ragged sensor dropout blobs drawn into the depth image.
        supports: names of the box parts whose top faces objects may stand on (table tops,
            counter tops, shelf boards), for scenes with objects standing in them.
        interior_xy: ((x0, y0), (x1, y1)), the floor area (world metres) a camera may stand over.
    """

    scene_id: str
    seed: int
    parts: list[Part]
    camera: CameraPose
    lights: tuple[AreaLight, ...]
    materials: Mapping[str, Material]
    specular: Mapping[str, tuple[float, float]]
    metadata: dict = field(default_factory=dict)
    dropout_blobs: int = 12
    supports: tuple[str, ...] = ()
    interior_xy: tuple[tuple[float, float], tuple[float, float]] | None = None


def albedo(parts: list[Part], hits: Hits, noise: ValueNoise, materials: Mapping[str, Material]) -> np.ndarray:
    """Linear RGB albedo (N, 3) in [0, 1] of every hit, from its part's material; 0 for misses."""
    colours = np.zeros((len(hits.t), 3))
    for name, material in materials.items():
        ids = [i for i, part in enumerate(parts) if part.material == name]
        rows = np.flatnonzero(np.isin(hits.part, ids))
        if rows.size:
            colours[rows] = material(hits.points[rows], hits.normals[rows], noise)
    return colours


def light_sample(
    raycaster: o3d.t.geometry.RaycastingScene,
    light: AreaLight,
    stratum: tuple[int, int],
    hits: Hits,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Irradiance (N,) at the hits from one random point of ``light``, with a shadow ray.

    The point is drawn per hit inside cell ``stratum`` of a LIGHT_STRATA x LIGHT_STRATA grid on the
    light. Also returns the unit world direction (N, 3) from each hit towards its point.
    """
    cell = (np.asarray(stratum) + rng.random((len(hits.t), 2))) / LIGHT_STRATA
    offsets = (cell - 0.5) * light.size
    targets = np.asarray(light.centre) + np.column_stack([offsets, np.zeros(len(offsets))])
    to_light = targets - hits.points
    distance2 = np.sum(to_light**2, axis=1)
    direction = to_light / np.sqrt(distance2)[:, None]
    origins = hits.points + 1e-3 * hits.normals
    rays = o3d.core.Tensor(np.hstack([origins, to_light]).astype(np.float32))
    visible = ~raycaster.test_occlusions(rays, tnear=0.0, tfar=0.999).numpy()
    cos_surface = np.clip(np.sum(hits.normals * direction, axis=1), 0, None)
    cos_light = np.clip(direction[:, 2], 0, None)
    return light.power * cos_surface * cos_light / distance2 * visible, direction


def ambient_occlusion(
    raycaster: o3d.t.geometry.RaycastingScene, hits: Hits, rng: np.random.Generator
) -> np.ndarray:
    """Fraction (N,) of cosine-weighted random directions that leave each hit unblocked for AO_RADIUS_M."""
    origins = hits.points + 1e-3 * hits.normals
    open_fraction = np.zeros(len(hits.t))
    for _ in range(AO_SAMPLES):
        sphere_dirs = rng.normal(size=hits.normals.shape)
        sphere_dirs /= np.linalg.norm(sphere_dirs, axis=1, keepdims=True)
        directions = hits.normals + sphere_dirs
        directions /= np.linalg.norm(directions, axis=1, keepdims=True) + 1e-12
        rays = o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))
        open_fraction += ~raycaster.test_occlusions(rays, tnear=0.0, tfar=AO_RADIUS_M).numpy()
    return open_fraction / AO_SAMPLES


def shade(
    raycaster: o3d.t.geometry.RaycastingScene,
    spec: RoomSpec,
    origin: np.ndarray,
    directions: np.ndarray,
    noise: ValueNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    """Linear radiance (N, 3) seen along world rays from ``origin``.

    Lambertian albedo under an ambient term (with ambient occlusion) and the soft area lights, plus
    Blinn-Phong highlights on glossy materials.
    """
    parts = spec.parts
    hits = cast(raycaster, origin, directions)
    view = -directions / np.linalg.norm(directions, axis=1, keepdims=True)
    ks = np.zeros(len(hits.t))
    shininess = np.ones(len(hits.t))
    for i, part in enumerate(parts):
        ks[hits.part == i], shininess[hits.part == i] = spec.specular.get(part.material, (0.0, 1.0))
    irradiance = 0.22 * (0.8 + 0.2 * hits.normals[:, 2]) * ambient_occlusion(raycaster, hits, rng)
    highlight = np.zeros(len(hits.t))
    for light in spec.lights:
        for stratum in np.ndindex(LIGHT_STRATA, LIGHT_STRATA):
            energy, direction = light_sample(raycaster, light, stratum, hits, rng)
            energy /= LIGHT_STRATA**2
            half = direction + view
            half /= np.linalg.norm(half, axis=1, keepdims=True)
            irradiance = irradiance + energy
            highlight += ks * energy * np.clip(np.sum(hits.normals * half, axis=1), 0, None) ** shininess
    radiance = albedo(parts, hits, noise, spec.materials) * irradiance[:, None] + highlight[:, None]
    return np.where(hits.part[:, None] >= 0, radiance, 0.0)


def render_colour(
    raycaster: o3d.t.geometry.RaycastingScene,
    spec: RoomSpec,
    k: Intrinsics,
    r_wc: np.ndarray,
    noise: ValueNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    """Linear radiance image (H, W, 3), averaged over 2 x 2 sub-pixel rays per pixel."""
    origin = np.array(spec.camera.position)
    samples = []
    for du, dv in ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)):
        directions = k.pixel_rays((du, dv)).reshape(-1, 3) @ r_wc.T
        samples.append(shade(raycaster, spec, origin, directions, noise, rng))
    return np.mean(samples, axis=0).reshape(k.height, k.width, 3)


def develop(radiance: np.ndarray, k: Intrinsics, rng: np.random.Generator) -> np.ndarray:
    """uint8 RGB (H, W, 3) from linear radiance: exposure curve, vignetting, gamma and sensor noise."""
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    r2 = ((u - k.cx) ** 2 + (v - k.cy) ** 2) / (k.cx**2 + k.cy**2)
    exposed = (1 - np.exp(-1.6 * radiance)) * (1 - 0.3 * r2)[..., None]
    encoded = exposed ** (1 / 2.2)
    noisy = encoded + rng.normal(0.0, 1.0, encoded.shape) * (0.004 + 0.009 * np.sqrt(encoded))
    return np.clip(np.round(noisy * 255), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------------
# Kinect-like depth


def shadow_bands(z: np.ndarray, fx: float) -> np.ndarray:
    """Boolean (H, W) holes beside depth discontinuities (> DISCONTINUITY_M between neighbours).

    The projector sits beside the IR camera, so left of every near object there is a band of the
    background it cannot light, as wide as the parallax fx * b * (1 / z_near - 1 / z_far) (1-8 px).
    Block matching also loses one pixel on the far side of every discontinuity.
    """
    width = z.shape[1]
    holes = np.zeros(z.shape, dtype=bool)
    far_left = z[:, :-1] - z[:, 1:] > DISCONTINUITY_M
    parallax = fx * KINECT_BASELINE_M * (1 / z[:, 1:] - 1 / z[:, :-1])
    band = np.zeros(z.shape, dtype=np.int64)
    band[:, :-1] = np.where(far_left, np.clip(np.round(parallax), 1, 8), 0)
    for k in range(8):
        holes[:, : width - k] |= band[:, k:] > k
    holes[:, 1:] |= z[:, 1:] - z[:, :-1] > DISCONTINUITY_M
    holes[:-1, :] |= z[:-1, :] - z[1:, :] > DISCONTINUITY_M
    holes[1:, :] |= z[1:, :] - z[:-1, :] > DISCONTINUITY_M
    return holes


def dropout_blobs(
    shape: tuple[int, int], noise: ValueNoise, rng: np.random.Generator, count: int = 12
) -> np.ndarray:
    """Boolean (H, W): ``count`` ragged blobs where the sensor returned nothing (12: about 3 % of pixels)."""
    v, u = np.mgrid[: shape[0], : shape[1]].astype(np.float64)
    holes = np.zeros(shape, dtype=bool)
    for i in range(count):
        cu, cv = rng.uniform(0, shape[1]), rng.uniform(0, shape[0])
        radius, squash = rng.uniform(8, 24), rng.uniform(0.6, 1.4)
        distance = np.hypot((u - cu) / squash, (v - cv) * squash) / radius
        holes |= distance < 0.6 + 0.8 * noise.fbm(u / 7 + 40 * i, v / 7 + 200, 3)
    return holes


def kinect_depth(
    z_true: np.ndarray, k: Intrinsics, noise: ValueNoise, rng: np.random.Generator, blobs: int = 12
) -> np.ndarray:
    """Kinect-like float32 z-depth (metres, 0 = hole) from exact z-depth (metres, inf = no hit).

    Gaussian noise of :func:`scene3d.geometry.depth_noise_sigma_m`, 1 mm quantisation, shadow
    bands, ``blobs`` dropout blobs and no reading beyond MAX_RANGE_M.
    """
    hit = np.isfinite(z_true)
    z = np.where(hit, z_true, 0.0)
    measured = np.round((z + rng.normal(0.0, 1.0, z.shape) * depth_noise_sigma_m(z)) / 0.001) * 0.001
    holes = (
        ~hit
        | (z > MAX_RANGE_M)
        | shadow_bands(np.where(hit, z, 1e3), k.fx)
        | dropout_blobs(z.shape, noise, rng, blobs)
    )
    return np.where(holes, 0.0, measured).astype(np.float32)


def quick_frame(spec: RoomSpec, generator: str, k: Intrinsics = NYU_INTRINSICS, sensor: bool = True) -> Scene:
    """A fast frame of ``spec`` for videos and tests: exact ray-cast depth (through the Kinect-like
    noise and hole model with ``sensor``), colour the parts' albedo lit by a head light (no
    shadows, ambient occlusion or area lights), labels and true gravity."""
    rng = np.random.default_rng(spec.seed)
    noise = ValueNoise(rng)
    r_wc = camera_to_world(spec.camera)
    directions = k.pixel_rays().reshape(-1, 3) @ r_wc.T
    hits = cast(build_raycaster(spec.parts), np.array(spec.camera.position), directions)
    z_true = hits.t.reshape(k.height, k.width)
    view = -directions / np.linalg.norm(directions, axis=1, keepdims=True)
    shading = 0.35 + 0.65 * np.clip(np.sum(hits.normals * view, axis=1), 0.0, 1.0)
    radiance = albedo(spec.parts, hits, noise, spec.materials) * shading[:, None]
    rgb = np.clip(np.round(radiance.reshape(k.height, k.width, 3) ** (1 / 2.2) * 255), 0, 255).astype(
        np.uint8
    )
    depth = (
        kinect_depth(z_true, k, noise, rng, spec.dropout_blobs)
        if sensor
        else np.where(np.isfinite(z_true), z_true, 0.0)
    )
    return _room_scene(spec, generator, k, rgb, depth.astype(np.float32), hits)


def _room_scene(
    spec: RoomSpec, generator: str, k: Intrinsics, rgb: np.ndarray, depth: np.ndarray, hits: Hits
) -> Scene:
    """The Scene of a rendered room: its labels from the hit parts, true gravity, metadata."""
    r_wc = camera_to_world(spec.camera)
    part_labels = np.array([part.label for part in spec.parts])
    labels = np.where(hits.part >= 0, part_labels[hits.part], 0).reshape(k.height, k.width).astype(np.int32)
    gravity = r_wc.T @ np.array([0.0, 0.0, -1.0])
    metadata = {
        "source": "procedural",
        "generator": generator,
        "seed": spec.seed,
        "camera_height_m": float(spec.camera.position[2]),
        "camera_pitch_deg": spec.camera.pitch_deg,
        "camera_yaw_deg": spec.camera.yaw_deg,
        "camera_roll_deg": spec.camera.roll_deg,
        **spec.metadata,
    }
    label_names = {label: NYU_CLASSES[label - 1] for label in sorted({part.label for part in spec.parts})}
    return Scene(
        spec.scene_id, rgb, depth, k, labels, label_names, gravity / np.linalg.norm(gravity), metadata
    )


def render_room(spec: RoomSpec, generator: str, k: Intrinsics = NYU_INTRINSICS) -> Scene:
    """Render ``spec``: noisy Kinect-like depth, colour, NYU labels and true gravity (camera frame).

    ``generator`` is recorded in the metadata with the seed and camera pose, before ``spec.metadata``.
    """
    rng = np.random.default_rng(spec.seed)
    noise = ValueNoise(rng)
    raycaster = build_raycaster(spec.parts)
    r_wc = camera_to_world(spec.camera)
    hits = cast(raycaster, np.array(spec.camera.position), k.pixel_rays().reshape(-1, 3) @ r_wc.T)
    z_true = hits.t.reshape(k.height, k.width)  # camera rays have z = 1, so t is z-depth
    rgb = develop(render_colour(raycaster, spec, k, r_wc, noise, rng), k, rng)
    depth = kinect_depth(z_true, k, noise, rng, spec.dropout_blobs)
    return _room_scene(spec, generator, k, rgb, depth, hits)
