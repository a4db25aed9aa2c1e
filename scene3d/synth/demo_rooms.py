"""The four procedural demo rooms: kitchen, dining room, office and shelf, as RoomSpecs.

Each room is a list of :class:`scene3d.synth.rooms.Part` meshes built from shared furniture
makers, a hand-held camera pose, ceiling lights, and the rectangles of its support surfaces;
:func:`scene3d.synth.rooms.render_room` ray-casts exact depth, a Kinect-like noise and hole
model, ray-traced colour, NYU labels and true gravity. ``tools/make_demo_scene.py`` writes them
to ``assets/scenes``.

World frame: metres, +z up, floor at z = 0, the side wall is the plane x = 0 and the back wall the
plane y = room depth. Output is deterministic: the same bytes on every run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from scene3d.scene import Scene
from scene3d.synth.rooms import (
    BOOK_COLOURS,
    BOOKSHELF,
    CABINET,
    CHAIR,
    COUNTER,
    DESK,
    FLOOR,
    GENERIC_MATERIALS,
    GENERIC_SPECULAR,
    OBJECT,
    SHELVES,
    TABLE,
    AreaLight,
    CameraPose,
    Colour,
    Material,
    Part,
    RoomSpec,
    ValueNoise,
    box,
    carpet,
    cylinder,
    ellipsoid,
    face_coords,
    framed_art,
    grid_lines,
    lathe,
    mix,
    paint,
    painted_doors,
    painted_wall,
    render_room,
    room_shell,
    rotated,
    rug,
    sphere,
    tint,
    wood_strips,
)

GENERATOR = "tools/make_demo_scene.py"
"""Recorded in the demo scenes' metadata as what made them."""

# ---------------------------------------------------------------------------------------------------
# Furniture makers (world metres). Each returns the parts of one piece, in a fixed order.


@dataclass(frozen=True)
class TableSpec:
    """What :func:`legged_table` builds: a top slab on four square legs, an apron and an optional shelf.

    Attributes:
        centre: the top's centre (world x, y), metres.
        size: the top's (x, y) extent, metres.
        top_z: height of the top surface, metres.
        label: NYU label id of every part.
        top_material: material of the top slab and the shelf.
        frame_material: material of the legs and the apron.
        top_thickness: thickness of the top slab, metres.
        leg: side of the square legs, metres.
        inset: how far the legs stand in from the top's corners, metres.
        apron: depth of the apron box under the top, metres.
        shelf: (bottom, top) heights of a low shelf between the legs, metres; None for no shelf.
    """

    centre: tuple[float, float]
    size: tuple[float, float]
    top_z: float
    label: int
    top_material: str
    frame_material: str
    top_thickness: float = 0.045
    leg: float = 0.06
    inset: float = 0.05
    apron: float = 0.12
    shelf: tuple[float, float] | None = None


def legged_table(name: str, spec: TableSpec) -> list[Part]:
    """A table as ``spec`` describes it: top slab, four legs, apron box and the optional shelf.

    Parts are named ``{name}_top``, ``{name}_leg_0`` .. ``_3``, ``{name}_apron`` and ``{name}_shelf``.
    """
    (cx, cy), (sx, sy), leg, inset = spec.centre, spec.size, spec.leg, spec.inset
    x0, x1, y0, y1 = cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2
    top_bottom = spec.top_z - spec.top_thickness
    top = box((x0, y0, top_bottom), (x1, y1, spec.top_z))
    parts = [Part(f"{name}_top", spec.label, spec.top_material, *top)]
    for i, (lx, ly) in enumerate(
        [
            (x0 + inset, y0 + inset),
            (x1 - inset - leg, y0 + inset),
            (x0 + inset, y1 - inset - leg),
            (x1 - inset - leg, y1 - inset - leg),
        ]
    ):
        parts.append(
            Part(
                f"{name}_leg_{i}",
                spec.label,
                spec.frame_material,
                *box((lx, ly, 0.0), (lx + leg, ly + leg, top_bottom)),
            )
        )
    apron_box = (
        (x0 + inset + 0.01, y0 + inset + 0.01, top_bottom - spec.apron),
        (x1 - inset - 0.01, y1 - inset - 0.01, top_bottom),
    )
    parts.append(Part(f"{name}_apron", spec.label, spec.frame_material, *box(*apron_box)))
    if spec.shelf is not None:
        shelf_box = (
            (x0 + inset + 0.01, y0 + inset + 0.01, spec.shelf[0]),
            (x1 - inset - 0.01, y1 - inset - 0.01, spec.shelf[1]),
        )
        parts.append(Part(f"{name}_shelf", spec.label, spec.top_material, *box(*shelf_box)))
    return parts


@dataclass(frozen=True)
class CabinetRun:
    """What :func:`base_run` builds: a run of base cabinets against the wall y = ``back_y``.

    Attributes:
        x_range: (x0, x1) extent of the run along the wall, metres.
        back_y: the wall's plane y, metres.
        depth: depth of the top slab from the wall, metres.
        top_z: height of the top surface, metres.
        top_thickness: thickness of the top slab, metres.
        body_material: material of the door carcass.
        top_material: material of the top slab.
        top_label: NYU label id of the top slab (plinth and carcass are CABINET).
        setback: how far the carcass front stands behind the slab front, metres.
        plinth: (height, setback behind the slab front) of the plinth, metres.
    """

    x_range: tuple[float, float]
    back_y: float
    depth: float
    top_z: float
    top_thickness: float
    body_material: str
    top_material: str
    top_label: int
    setback: float = 0.025
    plinth: tuple[float, float] = (0.10, 0.06)


def base_run(name: str, run: CabinetRun) -> list[Part]:
    """The cabinet run ``run`` describes: ``{name}_plinth``, ``{name}_cabinets`` (doors), ``{name}_top``."""
    (x0, x1), back_y = run.x_range, run.back_y
    front, slab_bottom = back_y - run.depth, run.top_z - run.top_thickness
    plinth_height, plinth_setback = run.plinth
    return [
        Part(
            f"{name}_plinth",
            CABINET,
            "plinth",
            *box((x0, front + plinth_setback, 0.0), (x1, back_y, plinth_height)),
        ),
        Part(
            f"{name}_cabinets",
            CABINET,
            run.body_material,
            *box((x0, front + run.setback, plinth_height), (x1, back_y, slab_bottom)),
        ),
        Part(
            f"{name}_top",
            run.top_label,
            run.top_material,
            *box((x0, front, slab_bottom), (x1, back_y, run.top_z)),
        ),
    ]


def turned(parts: list[Part], yaw_deg: float, pivot: tuple[float, float]) -> list[Part]:
    """``parts`` turned by ``yaw_deg`` (positive = anticlockwise seen from above) about a vertical axis."""
    return [
        Part(p.name, p.label, p.material, *rotated((p.vertices, p.triangles), 2, yaw_deg, (*pivot, 0.0)))
        for p in parts
    ]


def dining_chair(
    name: str,
    centre: tuple[float, float],
    yaw_deg: float,
    frame_material: str,
    seat_material: str,
    seat_z: float = 0.47,
    back_top: float = 0.92,
) -> list[Part]:
    """A wooden dining chair with a padded seat, seat centre ``centre`` (world x, y).

    At yaw 0 the sitter faces +y and the back is on the -y side; ``seat_z`` is the top of the pad and
    ``back_top`` the top of the back (metres).
    """
    cx, cy = centre
    hw, hd, leg = 0.22, 0.22, 0.035
    x0, x1, y0, y1 = cx - hw, cx + hw, cy - hd, cy + hd
    frame_z = seat_z - 0.03
    pieces = {
        "leg_front_left": ((x0, y1 - leg, 0.0), (x0 + leg, y1, frame_z)),
        "leg_front_right": ((x1 - leg, y1 - leg, 0.0), (x1, y1, frame_z)),
        "post_left": ((x0, y0, 0.0), (x0 + leg, y0 + leg, back_top)),
        "post_right": ((x1 - leg, y0, 0.0), (x1, y0 + leg, back_top)),
        "seat_frame": ((x0, y0, frame_z - 0.04), (x1, y1, frame_z)),
        "top_rail": ((x0 + leg, y0 + 0.005, back_top - 0.11), (x1 - leg, y0 + 0.03, back_top - 0.01)),
        "mid_rail": ((x0 + leg, y0 + 0.005, seat_z + 0.12), (x1 - leg, y0 + 0.03, seat_z + 0.16)),
        "stretcher_left": ((x0 + 0.005, y0 + leg, 0.14), (x0 + 0.03, y1 - leg, 0.17)),
        "stretcher_right": ((x1 - 0.03, y0 + leg, 0.14), (x1 - 0.005, y1 - leg, 0.17)),
    }
    for i, sx in enumerate((cx - 0.07, cx + 0.04)):
        pieces[f"slat_{i}"] = ((sx, y0 + 0.01, seat_z + 0.16), (sx + 0.03, y0 + 0.025, back_top - 0.11))
    parts = [
        Part(f"{name}_{piece}", CHAIR, frame_material, *box(*corners)) for piece, corners in pieces.items()
    ]
    pad = ((x0 + 0.01, y0 + 0.04, frame_z), (x1 - 0.01, y1 - 0.005, seat_z))
    parts.append(Part(f"{name}_pad", CHAIR, seat_material, *box(*pad)))
    return turned(parts, yaw_deg, centre)


def office_chair(name: str, centre: tuple[float, float], yaw_deg: float) -> list[Part]:
    """A swivel office chair: five-star base on casters, gas lift, padded seat, tilted back and arms.

    ``centre`` is the column's world (x, y); at yaw 0 the sitter faces +y (back on the -y side).
    """
    cx, cy = centre
    parts = []
    for i in range(5):
        spoke = rotated(
            box((cx - 0.022, cy, 0.055), (cx + 0.022, cy + 0.31, 0.09)), 2, 72.0 * i + 36.0, (cx, cy, 0)
        )
        parts.append(Part(f"{name}_spoke_{i}", CHAIR, "black_plastic", *spoke))
        angle = np.radians(72.0 * i + 36.0)
        wheel = (cx - 0.29 * np.sin(angle), cy + 0.29 * np.cos(angle), 0.028)
        parts.append(Part(f"{name}_caster_{i}", CHAIR, "black_plastic", *sphere(wheel, 0.028)))
    parts += [
        Part(f"{name}_hub", CHAIR, "black_plastic", *cylinder((cx, cy), 0.05, 0.05, 0.06)),
        Part(f"{name}_column", CHAIR, "steel_plain", *cylinder((cx, cy), 0.11, 0.025, 0.30)),
        Part(
            f"{name}_mechanism",
            CHAIR,
            "black_plastic",
            *box((cx - 0.1, cy - 0.1, 0.41), (cx + 0.1, cy + 0.1, 0.45)),
        ),
        Part(
            f"{name}_seat",
            CHAIR,
            "charcoal_fabric",
            *box((cx - 0.25, cy - 0.22, 0.45), (cx + 0.25, cy + 0.25, 0.53)),
        ),
        Part(
            f"{name}_spine",
            CHAIR,
            "black_plastic",
            *box((cx - 0.03, cy - 0.29, 0.43), (cx + 0.03, cy - 0.24, 0.66)),
        ),
    ]
    pivot = (cx, cy - 0.29, 0.6)
    cushion = rotated(box((cx - 0.23, cy - 0.31, 0.60), (cx + 0.23, cy - 0.26, 1.08)), 0, 9.0, pivot)
    shell = rotated(box((cx - 0.215, cy - 0.33, 0.62), (cx + 0.215, cy - 0.305, 1.06)), 0, 9.0, pivot)
    parts.append(Part(f"{name}_back", CHAIR, "charcoal_fabric", *cushion))
    parts.append(Part(f"{name}_back_shell", CHAIR, "black_plastic", *shell))
    for side, sx in (("left", cx - 0.27), ("right", cx + 0.27)):
        parts.append(
            Part(
                f"{name}_arm_{side}",
                CHAIR,
                "black_plastic",
                *box((sx - 0.015, cy - 0.06, 0.47), (sx + 0.015, cy - 0.02, 0.68)),
            )
        )
        parts.append(
            Part(
                f"{name}_pad_{side}",
                CHAIR,
                "black_plastic",
                *box((sx - 0.035, cy - 0.17, 0.68), (sx + 0.035, cy + 0.12, 0.705)),
            )
        )
    return turned(parts, yaw_deg, centre)


@dataclass(frozen=True)
class ShelvingSpec:
    """What :func:`shelving_unit` builds: a bookcase against the wall y = ``back_y``.

    Attributes:
        x_range: (x0, x1) outer extent of the unit along the wall, metres.
        back_y: the wall's plane y, metres.
        depth: depth of the unit from the wall, metres.
        board_tops: heights of the boards' top faces between the sides, bottom first, metres.
        height: height of the top panel's top face, metres.
        frame_label: NYU label id of the sides, back panel and kick plate.
        board_label: NYU label id of the boards and the top panel.
        material: material of every panel.
        thickness: thickness of the sides, boards and top panel, metres.
    """

    x_range: tuple[float, float]
    back_y: float
    depth: float
    board_tops: tuple[float, ...]
    height: float
    frame_label: int
    board_label: int
    material: str
    thickness: float = 0.025


def shelving_unit(name: str, unit: ShelvingSpec) -> list[Part]:
    """The bookcase ``unit`` describes: two sides, back panel, kick plate, top and boards, in that order.

    Boards are named ``{name}_board_0`` (lowest) upwards.
    """
    (x0, x1), back_y, t = unit.x_range, unit.back_y, unit.thickness
    front, height, board_tops = back_y - unit.depth, unit.height, unit.board_tops
    frame_label, board_label, material = unit.frame_label, unit.board_label, unit.material
    parts = [
        Part(f"{name}_side_left", frame_label, material, *box((x0, front, 0.0), (x0 + t, back_y, height))),
        Part(f"{name}_side_right", frame_label, material, *box((x1 - t, front, 0.0), (x1, back_y, height))),
        Part(
            f"{name}_back",
            frame_label,
            material,
            *box((x0 + t, back_y - 0.01, 0.0), (x1 - t, back_y, height)),
        ),
        Part(
            f"{name}_kick",
            frame_label,
            material,
            *box((x0 + t, front + 0.01, 0.0), (x1 - t, front + 0.03, board_tops[0])),
        ),
        Part(f"{name}_top", board_label, material, *box((x0, front, height - t), (x1, back_y, height))),
    ]
    for i, z in enumerate(board_tops):
        parts.append(
            Part(
                f"{name}_board_{i}",
                board_label,
                material,
                *box((x0 + t, front, z - t), (x1 - t, back_y - 0.01, z)),
            )
        )
    return parts


def book_row(
    name: str,
    rng: np.random.Generator,
    x_range: tuple[float, float],
    front_y: float,
    base_z: float,
    max_height: float,
) -> list[Part]:
    """Upright hardbacks from x_range[0] with spines 2 cm behind ``front_y``, the last one leaning left.

    Sizes and colours are drawn from ``rng``; books stop before x_range[1] and are at most ``max_height``
    tall (metres).
    """
    parts, x = [], x_range[0]
    while True:
        thick, depth = rng.uniform(0.018, 0.045), rng.uniform(0.14, 0.21)
        height, colour = rng.uniform(0.7, 1.0) * max_height, int(rng.integers(BOOK_COLOURS))
        if x + thick + 0.3 * height > x_range[1]:  # leave room for the leaning book
            break
        corners = (x, front_y + 0.02, base_z), (x + thick, front_y + 0.02 + depth, base_z + height)
        parts.append(Part(f"{name}_{len(parts)}", OBJECT, f"book_{colour}", *box(*corners)))
        x += thick + rng.uniform(0.0, 0.004)
    lean = np.radians(16.0)
    right = x + thick * np.cos(lean) + height * np.sin(lean) + 0.002
    corners = (right - thick, front_y + 0.02, base_z), (right, front_y + 0.02 + depth, base_z + height)
    leaning = rotated(box(*corners), 1, 16.0, (right, 0.0, base_z))
    parts.append(Part(f"{name}_{len(parts)}", OBJECT, f"book_{colour}", *leaning))
    return parts


def book_stack(
    name: str, corner: tuple[float, float, float], sizes: list[tuple[float, float, float]], colours: list[int]
) -> list[Part]:
    """Books lying flat, spines facing -y, stacked from ``corner`` (x, y, z of the bottom book's min corner).

    ``sizes`` are each book's (width along x, depth along y, thickness) in metres, bottom first.
    """
    parts, (x, y, z) = [], corner
    for i, ((sx, sy, sz), colour) in enumerate(zip(sizes, colours, strict=True)):
        offset = 0.01 * ((i * 7) % 3 - 1)
        parts.append(
            Part(
                f"{name}_{i}",
                OBJECT,
                f"book_{colour}_flat",
                *box((x + offset, y, z), (x + offset + sx, y + sy, z + sz)),
            )
        )
        z += sz
    return parts


def table_lamp(name: str, centre: tuple[float, float], z: float, height: float = 0.46) -> list[Part]:
    """A table lamp standing on z (metres): brass base and stem, cream drum shade ``height`` tall overall."""
    shade_h = 0.2 * height / 0.46
    return [
        Part(
            f"{name}_base",
            OBJECT,
            "brass",
            *lathe(centre, z, [(0, 0), (0.075, 0), (0.075, 0.012), (0.03, 0.03), (0.018, 0.06), (0, 0.06)]),
        ),
        Part(f"{name}_stem", OBJECT, "brass", *cylinder(centre, z + 0.06, 0.008, height - shade_h - 0.02)),
        Part(
            f"{name}_shade",
            OBJECT,
            "lampshade",
            *lathe(centre, z + height - shade_h, [(0, 0.02), (0.14, 0), (0.10, shade_h), (0, shade_h)]),
        ),
    ]


def foliage_clump(name: str, centre: tuple[float, float], z: float, scale: float = 1.0) -> list[Part]:
    """A leafy clump of five ellipsoids about 0.45 m tall at scale 1, rising from z (metres)."""
    cx, cy = centre
    parts = []
    for i, (dx, dy, dz, r) in enumerate(
        [
            (0.0, 0.0, 0.28, 0.12),
            (-0.08, 0.03, 0.24, 0.09),
            (0.07, -0.04, 0.25, 0.1),
            (0.02, 0.06, 0.36, 0.08),
            (-0.03, -0.05, 0.34, 0.07),
        ]
    ):
        leaf = ellipsoid(
            (cx + dx * scale, cy + dy * scale, z + dz * scale), (r * scale, r * scale, 0.8 * r * scale)
        )
        parts.append(Part(f"{name}_{i}", OBJECT, "foliage", *leaf))
    return parts


def potted_plant(name: str, centre: tuple[float, float], z: float, scale: float = 1.0) -> list[Part]:
    """A terracotta pot (18.5 cm tall at scale 1) with a leafy clump, standing on z (metres)."""
    pot = [(0, 0), (0.065, 0), (0.09, 0.17), (0.095, 0.17), (0.095, 0.185), (0, 0.18)]
    scaled = [(r * scale, h * scale) for r, h in pot]
    return [
        Part(f"{name}_pot", OBJECT, "terracotta", *lathe(centre, z, scaled)),
        *foliage_clump(f"{name}_leaves", centre, z, scale),
    ]


def plate(name: str, centre: tuple[float, float], z: float, radius: float = 0.13) -> Part:
    """A dinner plate of ``radius`` (metres) lying on z: foot, sloped rim, shallow well."""
    profile = [(0, 0), (0.58, 0), (0.96, 0.11), (1.0, 0.15), (0.93, 0.14), (0.62, 0.05), (0, 0.05)]
    return Part(
        name, OBJECT, "white_china", *lathe(centre, z, [(r * radius, h * radius) for r, h in profile], 64)
    )


def bowl(name: str, centre: tuple[float, float], z: float, material: str) -> Part:
    """A 28 cm fruit bowl standing on z (metres)."""
    profile = [
        (0, 0),
        (0.05, 0),
        (0.1, 0.035),
        (0.14, 0.08),
        (0.135, 0.085),
        (0.095, 0.05),
        (0.045, 0.016),
        (0, 0.016),
    ]
    return Part(name, OBJECT, material, *lathe(centre, z, profile, 64))


def vase(name: str, centre: tuple[float, float], z: float, material: str, height: float = 0.3) -> Part:
    """A bellied vase ``height`` tall (metres) with a flared neck, standing on z."""
    profile = [
        (0, 0),
        (0.05, 0),
        (0.08, 0.25),
        (0.065, 0.6),
        (0.035, 0.82),
        (0.05, 1.0),
        (0.035, 1.0),
        (0, 0.9),
    ]
    return Part(
        name, OBJECT, material, *lathe(centre, z, [(r * height / 0.3, h * height) for r, h in profile], 64)
    )


def mug(name: str, centre: tuple[float, float], z: float, material: str) -> list[Part]:
    """A 9.5 cm mug standing on z (metres), handle towards +x."""
    cx, cy = centre
    return [
        Part(
            f"{name}_body",
            OBJECT,
            material,
            *lathe(centre, z, [(0, 0), (0.04, 0), (0.042, 0.095), (0.037, 0.095), (0, 0.085)]),
        ),
        Part(
            f"{name}_handle",
            OBJECT,
            material,
            *box((cx + 0.04, cy - 0.006, z + 0.02), (cx + 0.07, cy + 0.006, z + 0.075)),
        ),
    ]


# ---------------------------------------------------------------------------------------------------
# demo_kitchen_0001: a counter run with wall cabinets along the back wall and an island. The island
# top is labelled "table" so it stays distinct from the counter run.

KITCHEN_ID, KITCHEN_SEED = "demo_kitchen_0001", 1449
ROOM_WIDTH, ROOM_DEPTH, ROOM_HEIGHT = 3.5, 3.0, 2.5
COUNTER_TOP, COUNTER_DEPTH, WORKTOP_THICKNESS = 0.90, 0.60, 0.035
CABINET_SETBACK, PLINTH_HEIGHT, PLINTH_SETBACK = 0.025, 0.10, 0.06
UPPER_BOTTOM, UPPER_TOP, UPPER_DEPTH = 1.45, 2.15, 0.35
DOOR_WIDTH, DRAWER_HEIGHT = ROOM_WIDTH / 6, 0.16
ISLAND_CENTRE, ISLAND_SIZE, ISLAND_TOP = (1.85, 1.55), (1.2, 0.7), 0.90
TOASTER = (
    (1.05, ROOM_DEPTH - COUNTER_DEPTH + 0.22, COUNTER_TOP),
    (1.33, ROOM_DEPTH - COUNTER_DEPTH + 0.39, COUNTER_TOP + 0.19),
)


def subway_tiles(s: np.ndarray, z: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """15 x 7.5 cm glazed tiles in running bond with 3 mm grout; (s, z) in metres on the wall."""
    height, width = 0.075, 0.15
    row = np.floor((z - COUNTER_TOP) / height)
    shifted = s + 0.5 * width * np.mod(row, 2)
    tone = 0.94 + 0.08 * noise.cell(np.floor(shifted / width) + 40, row + 90)
    local_z = np.mod(z - COUNTER_TOP, height) / height
    bevel = 1 - 0.06 * np.clip(1 - local_z / 0.12, 0, 1) + 0.03 * np.clip((local_z - 0.85) / 0.15, 0, 1)
    base = tint((0.80, 0.87, 0.85), tone * bevel)
    grout = np.maximum(grid_lines(z - COUNTER_TOP, height, 0.003), grid_lines(shifted, width, 0.003))
    return mix(base, (0.62, 0.62, 0.58), grout)


def kitchen_wall(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Warm white paint; subway-tile backsplash between the worktop and the wall cabinets."""
    s, _ = face_coords(p, n)
    colour = paint(p, n, noise, (0.86, 0.84, 0.78))
    behind_counter = p[:, 1] > ROOM_DEPTH - COUNTER_DEPTH - 0.01
    splash = behind_counter & (p[:, 2] > COUNTER_TOP - 0.01) & (p[:, 2] < UPPER_BOTTOM + 0.01)
    colour[splash] = subway_tiles(s[splash], p[splash, 2], noise)
    return colour


def toaster_steel(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
    """Brushed stainless steel with two dark bread slots on the toaster's top face."""
    colour = GENERIC_MATERIALS["steel_plain"](p, n, noise)
    (x0, y0, _), (x1, y1, _) = TOASTER
    along = np.abs(p[:, 0] - (x0 + x1) / 2) < (x1 - x0) / 2 - 0.04
    across = np.minimum(np.abs(p[:, 1] - (y0 + y1) / 2 - 0.035), np.abs(p[:, 1] - (y0 + y1) / 2 + 0.035))
    colour[(n[:, 2] > 0.9) & along & (across < 0.013)] = (0.03, 0.03, 0.03)
    front = n[:, 1] < -0.9
    lever = (np.abs(p[:, 0] - x1 + 0.05) < 0.012) & (np.abs(p[:, 2] - COUNTER_TOP - 0.13) < 0.035)
    knob = (np.abs(p[:, 0] - x1 + 0.05) < 0.01) & (np.abs(p[:, 2] - COUNTER_TOP - 0.05) < 0.01)
    colour[front & (lever | knob)] = (0.04, 0.04, 0.04)
    colour[p[:, 2] < COUNTER_TOP + 0.015] = (0.05, 0.05, 0.05)
    return colour


def banded_ceramic(base_z: float, band: tuple[float, float], colour: Colour, band_colour: Colour) -> Material:
    """Glazed ceramic of ``colour`` with a ``band_colour`` band from band[0] to band[1] above ``base_z``."""

    def material(p: np.ndarray, n: np.ndarray, noise: ValueNoise) -> np.ndarray:
        height = p[:, 2] - base_z
        out = np.tile(np.array(colour), (len(p), 1))
        out[(height > band[0]) & (height < band[1])] = band_colour
        return out

    return material


KITCHEN_MATERIALS: dict[str, Material] = {
    "wall": kitchen_wall,
    "base_doors": painted_doors(
        (0.42, 0.52, 0.44),
        PLINTH_HEIGHT,
        COUNTER_TOP - WORKTOP_THICKNESS,
        True,
        DOOR_WIDTH,
        drawer_height=DRAWER_HEIGHT,
    ),
    "wall_doors": painted_doors((0.84, 0.83, 0.78), UPPER_BOTTOM, UPPER_TOP, False, DOOR_WIDTH),
    "steel": toaster_steel,
    "ceramic": banded_ceramic(ISLAND_TOP, (0.12, 0.16), (0.86, 0.82, 0.72), (0.18, 0.30, 0.55)),
}


def kitchen_parts() -> list[Part]:
    """Every mesh of the demo kitchen: shell, counter run, wall cabinets, island and clutter."""
    w, d = ROOM_WIDTH, ROOM_DEPTH
    top, front = COUNTER_TOP, d - COUNTER_DEPTH
    (cx, cy), island = ISLAND_CENTRE, ISLAND_TOP
    return [
        *room_shell(w, d, ROOM_HEIGHT, "floor_tiles", "wall"),
        *base_run(
            "counter",
            CabinetRun(
                x_range=(0.0, w),
                back_y=d,
                depth=COUNTER_DEPTH,
                top_z=COUNTER_TOP,
                top_thickness=WORKTOP_THICKNESS,
                body_material="base_doors",
                top_material="stone",
                top_label=COUNTER,
                setback=CABINET_SETBACK,
                plinth=(PLINTH_HEIGHT, PLINTH_SETBACK),
            ),
        ),
        Part(
            "wall_cabinets",
            CABINET,
            "wall_doors",
            *box((0.0, d - UPPER_DEPTH, UPPER_BOTTOM), (w, d, UPPER_TOP)),
        ),
        *legged_table(
            "island",
            TableSpec(
                centre=ISLAND_CENTRE,
                size=ISLAND_SIZE,
                top_z=ISLAND_TOP,
                label=TABLE,
                top_material="oak",
                frame_material="navy_paint",
                shelf=(0.16, 0.19),
            ),
        ),
        Part("toaster", OBJECT, "steel", *box(*TOASTER)),
        Part(
            "cutting_board",
            OBJECT,
            "bamboo",
            *box((1.55, front + 0.10, top), (1.95, front + 0.38, top + 0.02)),
        ),
        Part("kettle", OBJECT, "red_enamel", *cylinder((2.35, front + 0.30), top, 0.085, 0.21)),
        Part(
            "kettle_knob", OBJECT, "black_plastic", *cylinder((2.35, front + 0.30), top + 0.21, 0.02, 0.025)
        ),
        Part(
            "kettle_handle",
            OBJECT,
            "black_plastic",
            *box((2.43, front + 0.288, top + 0.05), (2.465, front + 0.312, top + 0.19)),
        ),
        Part("jar", OBJECT, "ceramic", *cylinder((cx - 0.25, cy + 0.12), island, 0.065, 0.24)),
        Part("jar_lid", OBJECT, "bamboo", *cylinder((cx - 0.25, cy + 0.12), island + 0.24, 0.068, 0.025)),
        Part("apple_0", OBJECT, "apple_red", *sphere((cx + 0.18, cy - 0.12, island + 0.04), 0.04)),
        Part("apple_1", OBJECT, "apple_green", *sphere((cx + 0.27, cy - 0.06, island + 0.04), 0.04)),
        Part("apple_2", OBJECT, "apple_red", *sphere((cx + 0.22, cy - 0.02, island + 0.04), 0.04)),
    ]


def kitchen_spec(seed: int = KITCHEN_SEED) -> RoomSpec:
    """The demo kitchen: camera at chest height looking at the counter run over the island."""
    return RoomSpec(
        scene_id=KITCHEN_ID,
        seed=seed,
        parts=kitchen_parts(),
        camera=CameraPose((2.0, 0.25, 1.50), pitch_deg=22.0, yaw_deg=14.0, roll_deg=1.5),
        lights=(AreaLight((1.9, 1.4, 2.45), (0.6, 0.6), 2.6), AreaLight((1.2, 2.35, 2.45), (0.4, 0.4), 1.3)),
        materials={**GENERIC_MATERIALS, **KITCHEN_MATERIALS},
        specular={**GENERIC_SPECULAR, "steel": (0.55, 40.0), "ceramic": (0.3, 60.0)},
        metadata={"counter_top_m": COUNTER_TOP, "island_top_m": ISLAND_TOP, "island_label": "table"},
        supports=("counter_top", "island_top"),
        interior_xy=((0.0, 0.0), (ROOM_WIDTH, ROOM_DEPTH)),
    )


# ---------------------------------------------------------------------------------------------------
# demo_dining_0001: a dining table with six chairs, a sideboard against the back wall

DINING_ID, DINING_SEED = "demo_dining_0001", 2203
DINING_ROOM = (4.2, 3.5, 2.6)
DINING_TABLE_CENTRE, DINING_TABLE_SIZE, DINING_TABLE_TOP = (2.1, 1.95), (1.7, 0.95), 0.75
SIDEBOARD_X, SIDEBOARD_DEPTH, SIDEBOARD_TOP = (1.15, 3.05), 0.45, 0.82
DINING_RUG = ((0.85, 0.95), (3.45, 2.95))
DINING_ART = ((1.55, 1.22), (2.65, 1.86))


def dining_parts() -> list[Part]:
    """Shell, rug, sideboard with lamp and vase, framed print, table, six chairs and table setting."""
    w, d, h = DINING_ROOM
    (cx, cy), (sx, sy), top = DINING_TABLE_CENTRE, DINING_TABLE_SIZE, DINING_TABLE_TOP
    (rx0, ry0), (rx1, ry1) = DINING_RUG
    (ax0, az0), (ax1, az1) = DINING_ART
    parts = [
        *room_shell(w, d, h, "floorboards", "dining_wall", right_wall=True),
        Part("rug", FLOOR, "dining_rug", *box((rx0, ry0, 0.0), (rx1, ry1, 0.006))),
        *base_run(
            "sideboard",
            CabinetRun(
                x_range=SIDEBOARD_X,
                back_y=d,
                depth=SIDEBOARD_DEPTH,
                top_z=SIDEBOARD_TOP,
                top_thickness=0.03,
                body_material="sideboard_doors",
                top_material="walnut",
                top_label=COUNTER,
            ),
        ),
        Part("print", OBJECT, "dining_art", *box((ax0, d - 0.025, az0), (ax1, d, az1))),
        *table_lamp("sideboard_lamp", (1.45, d - 0.22), SIDEBOARD_TOP, 0.52),
        vase("sideboard_vase", (2.75, d - 0.2), SIDEBOARD_TOP, "white_china", 0.26),
        *legged_table(
            "table",
            TableSpec(
                centre=(cx, cy),
                size=(sx, sy),
                top_z=top,
                label=TABLE,
                top_material="walnut",
                frame_material="walnut",
                top_thickness=0.035,
                leg=0.07,
                inset=0.07,
                apron=0.09,
            ),
        ),
    ]
    far, near = cy + sy / 2 + 0.1, cy - sy / 2 - 0.12
    chairs = [
        ("chair_far_left", (cx - 0.42, far), 180.0),
        ("chair_far_right", (cx + 0.42, far), 183.0),
        ("chair_near_left", (cx - 0.45, near - 0.05), -7.0),
        ("chair_near_right", (cx + 0.42, near), 2.0),
        ("chair_end_left", (cx - sx / 2 - 0.08, cy), -90.0),
        ("chair_end_right", (cx + sx / 2 + 0.1, cy + 0.04), 95.0),
    ]
    for name, seat, yaw in chairs:
        parts += dining_chair(name, seat, yaw, "walnut", "linen_seat")
    for i, (px, py) in enumerate(
        [(cx - 0.42, cy + 0.27), (cx + 0.42, cy + 0.27), (cx - 0.42, cy - 0.27), (cx + 0.42, cy - 0.27)]
    ):
        parts.append(plate(f"plate_{i}", (px, py), top))
    parts += [
        bowl("fruit_bowl", (cx + 0.05, cy - 0.02), top, "teal_glaze"),
        Part("orange_0", OBJECT, "orange_peel", *sphere((cx + 0.02, cy - 0.04, top + 0.052), 0.038)),
        Part("orange_1", OBJECT, "orange_peel", *sphere((cx + 0.1, cy + 0.0, top + 0.052), 0.037)),
        Part("apple_0", OBJECT, "apple_red", *sphere((cx + 0.05, cy + 0.05, top + 0.055), 0.037)),
        Part("apple_1", OBJECT, "apple_green", *sphere((cx + 0.07, cy - 0.02, top + 0.1), 0.035)),
        vase("table_vase", (cx - 0.33, cy + 0.02), top, "teal_glaze", 0.22),
        *foliage_clump("table_vase_leaves", (cx - 0.33, cy + 0.02), top + 0.1, 0.5),
    ]
    return parts


def dining_spec(seed: int = DINING_SEED) -> RoomSpec:
    """The demo dining room, photographed from the doorway side, looking down across the table."""
    materials = {
        "dining_wall": painted_wall((0.78, 0.75, 0.66), (0.90, 0.89, 0.85)),
        "dining_rug": rug(*DINING_RUG, (0.50, 0.24, 0.18), (0.84, 0.76, 0.60)),
        "sideboard_doors": painted_doors(
            (0.22, 0.28, 0.32), 0.10, SIDEBOARD_TOP - 0.03, True, 0.475, SIDEBOARD_X[0]
        ),
        "dining_art": framed_art(
            *DINING_ART, [(0.75, 0.55, 0.30), (0.25, 0.35, 0.45), (0.85, 0.80, 0.70), (0.55, 0.20, 0.15)]
        ),
    }
    return RoomSpec(
        scene_id=DINING_ID,
        seed=seed,
        parts=dining_parts(),
        camera=CameraPose((2.6, 0.05, 1.62), pitch_deg=27.0, yaw_deg=9.0, roll_deg=-1.3),
        lights=(AreaLight((2.1, 1.95, 2.55), (0.5, 0.5), 2.8), AreaLight((1.3, 2.8, 2.55), (0.4, 0.4), 1.2)),
        materials={**GENERIC_MATERIALS, **materials},
        specular=GENERIC_SPECULAR,
        metadata={
            "table_top_m": DINING_TABLE_TOP,
            "sideboard_top_m": SIDEBOARD_TOP,
            "sideboard_label": "counter",
        },
        supports=("table_top", "sideboard_top"),
        interior_xy=((0.0, 0.0), DINING_ROOM[:2]),
    )


# ---------------------------------------------------------------------------------------------------
# demo_office_0001: a desk against the back wall, an office chair in front, a bookcase beside it

OFFICE_ID, OFFICE_SEED = "demo_office_0001", 3307
OFFICE_ROOM = (3.4, 3.0, 2.6)
DESK_X, DESK_DEPTH, DESK_TOP = (0.7, 2.2), 0.72, 0.74
PEDESTAL_X = (1.70, 2.12)
BOOKCASE_X, BOOKCASE_DEPTH, BOOKCASE_BOARDS, BOOKCASE_HEIGHT = (
    (2.36, 3.16),
    0.32,
    [0.08, 0.46, 0.84, 1.22, 1.60],
    1.95,
)
OFFICE_ART = ((0.82, 1.34), (1.5, 1.86))


def office_parts() -> list[Part]:
    """Shell, desk with pedestal, monitor, keyboard, lamp, books and mug, chair, bookcase and a print."""
    w, d, h = OFFICE_ROOM
    (x0, x1), top = DESK_X, DESK_TOP
    cy = d - DESK_DEPTH / 2 - 0.01
    (ax0, az0), (ax1, az1) = OFFICE_ART
    mx = 1.33
    rng = np.random.default_rng(OFFICE_SEED)
    parts = [
        *room_shell(w, d, h, "office_carpet", "office_wall"),
        *legged_table(
            "desk",
            TableSpec(
                centre=((x0 + x1) / 2, cy),
                size=(x1 - x0, DESK_DEPTH),
                top_z=top,
                label=DESK,
                top_material="birch",
                frame_material="white_laminate",
                top_thickness=0.03,
                leg=0.05,
                inset=0.03,
                apron=0.06,
            ),
        ),
        Part(
            "desk_pedestal",
            DESK,
            "pedestal_doors",
            *box((PEDESTAL_X[0], cy - 0.3, 0.02), (PEDESTAL_X[1], cy + 0.3, top - 0.09)),
        ),
        Part("print", OBJECT, "office_art", *box((ax0, d - 0.025, az0), (ax1, d, az1))),
        Part(
            "monitor_foot",
            OBJECT,
            "black_plastic",
            *box((mx - 0.11, d - 0.26, top), (mx + 0.11, d - 0.1, top + 0.012)),
        ),
        Part(
            "monitor_neck",
            OBJECT,
            "black_plastic",
            *box((mx - 0.025, d - 0.16, top + 0.012), (mx + 0.025, d - 0.135, top + 0.25)),
        ),
        Part(
            "monitor_bezel",
            OBJECT,
            "black_plastic",
            *box((mx - 0.3, d - 0.20, top + 0.11), (mx + 0.3, d - 0.165, top + 0.47)),
        ),
        Part(
            "monitor_screen",
            OBJECT,
            "screen",
            *box((mx - 0.288, d - 0.202, top + 0.125), (mx + 0.288, d - 0.199, top + 0.458)),
        ),
        Part(
            "keyboard",
            OBJECT,
            "keyboard",
            *box((mx - 0.22, d - 0.56, top), (mx + 0.22, d - 0.42, top + 0.022)),
        ),
        Part(
            "mouse",
            OBJECT,
            "grey_plastic",
            *ellipsoid((mx + 0.36, d - 0.5, top + 0.004), (0.032, 0.055, 0.02)),
        ),
        *table_lamp("desk_lamp", (0.88, d - 0.2), top, 0.5),
        *book_stack(
            "desk_books",
            (1.78, d - 0.3, top),
            [(0.24, 0.17, 0.035), (0.21, 0.15, 0.03), (0.2, 0.14, 0.028)],
            [1, 3, 0],
        ),
        *mug("mug", (1.92, d - 0.55), top, "teal_glaze"),
        *office_chair("chair", (1.22, 1.9), 18.0),
        *shelving_unit(
            "bookcase",
            ShelvingSpec(
                x_range=BOOKCASE_X,
                back_y=d,
                depth=BOOKCASE_DEPTH,
                board_tops=tuple(BOOKCASE_BOARDS),
                height=BOOKCASE_HEIGHT,
                frame_label=BOOKSHELF,
                board_label=SHELVES,
                material="white_laminate",
            ),
        ),
    ]
    front = d - BOOKCASE_DEPTH
    bx0, bx1 = BOOKCASE_X[0] + 0.03, BOOKCASE_X[1] - 0.03
    parts += book_row("bookcase_row_0", rng, (bx0, bx1 - 0.25), front, BOOKCASE_BOARDS[1], 0.3)
    parts += book_row("bookcase_row_1", rng, (bx0 + 0.2, bx1), front, BOOKCASE_BOARDS[2], 0.3)
    parts += book_row("bookcase_row_2", rng, (bx0, bx0 + 0.42), front, BOOKCASE_BOARDS[3], 0.3)
    parts += book_row("bookcase_row_3", rng, (bx0, bx1), front, BOOKCASE_BOARDS[0], 0.33)
    parts.append(
        Part(
            "bookcase_box",
            OBJECT,
            "cardboard",
            *box((bx1 - 0.28, front + 0.04, BOOKCASE_BOARDS[3]), (bx1, d - 0.02, BOOKCASE_BOARDS[3] + 0.2)),
        )
    )
    parts += potted_plant("bookcase_plant", (bx0 + 0.12, d - 0.17), BOOKCASE_BOARDS[1], 0.75)
    return parts


def office_spec(seed: int = OFFICE_SEED) -> RoomSpec:
    """The demo office, seen from behind and beside the desk chair."""
    materials = {
        "office_wall": painted_wall((0.72, 0.76, 0.78), (0.90, 0.90, 0.88)),
        "office_carpet": carpet((0.25, 0.27, 0.31)),
        "pedestal_doors": painted_doors(
            (0.88, 0.88, 0.86), 0.02, DESK_TOP - 0.09, True, PEDESTAL_X[1] - PEDESTAL_X[0], PEDESTAL_X[0]
        ),
        "office_art": framed_art(
            *OFFICE_ART, [(0.15, 0.30, 0.45), (0.85, 0.75, 0.55), (0.70, 0.35, 0.20), (0.90, 0.90, 0.86)]
        ),
    }
    return RoomSpec(
        scene_id=OFFICE_ID,
        seed=seed,
        parts=office_parts(),
        camera=CameraPose((1.85, 0.5, 1.55), pitch_deg=24.0, yaw_deg=10.0, roll_deg=-1.2),
        lights=(AreaLight((1.4, 2.0, 2.55), (0.6, 0.6), 2.5), AreaLight((2.7, 1.2, 2.55), (0.4, 0.4), 1.2)),
        materials={**GENERIC_MATERIALS, **materials},
        specular=GENERIC_SPECULAR,
        metadata={"desk_top_m": DESK_TOP, "bookcase_board_tops_m": BOOKCASE_BOARDS},
        supports=("desk_top", "bookcase_board_2"),
        interior_xy=((0.0, 0.0), OFFICE_ROOM[:2]),
    )


# ---------------------------------------------------------------------------------------------------
# demo_shelf_0001: an open shelving unit seen from above its middle boards, and a side table

SHELF_ID, SHELF_SEED = "demo_shelf_0001", 4409
SHELF_ROOM = (3.6, 3.2, 2.6)
SHELF_X, SHELF_DEPTH, SHELF_BOARDS, SHELF_HEIGHT = (0.55, 1.85), 0.33, [0.08, 0.40, 0.80, 1.20, 1.56], 1.80
SIDE_TABLE_CENTRE, SIDE_TABLE_SIZE, SIDE_TABLE_TOP = (2.15, 2.55), (0.5, 0.5), 0.55


def shelf_parts() -> list[Part]:
    """Shell, shelving unit with books, boxes, baskets and plants, and a side table with lamp and mug."""
    w, d, h = SHELF_ROOM
    x0, x1 = SHELF_X[0] + 0.03, SHELF_X[1] - 0.03
    front = d - SHELF_DEPTH
    b = SHELF_BOARDS
    rng = np.random.default_rng(SHELF_SEED)
    (tx, ty), top = SIDE_TABLE_CENTRE, SIDE_TABLE_TOP
    parts = [
        *room_shell(w, d, h, "pale_floorboards", "shelf_wall", right_wall=True),
        *shelving_unit(
            "shelves",
            ShelvingSpec(
                x_range=SHELF_X,
                back_y=d,
                depth=SHELF_DEPTH,
                board_tops=tuple(SHELF_BOARDS),
                height=SHELF_HEIGHT,
                frame_label=SHELVES,
                board_label=SHELVES,
                material="oak_veneer",
            ),
        ),
        *book_row("books_top", rng, (x0, x0 + 0.55), front, b[3], 0.3),
        *potted_plant("plant_top", (x1 - 0.14, d - 0.17), b[3], 0.8),
        Part(
            "box_middle",
            OBJECT,
            "cardboard",
            *box((x0, front + 0.05, b[2]), (x0 + 0.3, d - 0.03, b[2] + 0.2)),
        ),
        *book_stack(
            "stack_middle",
            (x1 - 0.27, front + 0.06, b[2]),
            [(0.26, 0.2, 0.04), (0.23, 0.18, 0.035), (0.22, 0.17, 0.03)],
            [2, 6, 4],
        ),
        Part(
            "basket_left",
            OBJECT,
            "wicker",
            *box((x0, front + 0.03, b[1]), (x0 + 0.34, d - 0.03, b[1] + 0.22)),
        ),
        Part(
            "basket_right",
            OBJECT,
            "wicker",
            *box((x1 - 0.3, front + 0.03, b[1]), (x1, d - 0.03, b[1] + 0.22)),
        ),
        *book_row("books_bottom", rng, (x0, x1), front, b[0], 0.3),
        *book_row("books_upper", rng, (x0 + 0.35, x1), front, b[4], 0.22),
        vase("vase_upper", (x0 + 0.16, d - 0.16), b[4], "teal_glaze", 0.2),
        *legged_table(
            "side_table",
            TableSpec(
                centre=(tx, ty),
                size=SIDE_TABLE_SIZE,
                top_z=top,
                label=TABLE,
                top_material="walnut",
                frame_material="walnut",
                top_thickness=0.03,
                leg=0.045,
                inset=0.03,
                apron=0.07,
                shelf=(0.14, 0.16),
            ),
        ),
        *table_lamp("side_lamp", (tx + 0.08, ty + 0.08), top, 0.48),
        *mug("mug", (tx - 0.12, ty - 0.1), top, "white_china"),
    ]
    return parts


def shelf_spec(seed: int = SHELF_SEED) -> RoomSpec:
    """The demo shelf: camera 1.5 m from the shelving unit at 1.6 m, pitched down over its boards."""
    materials = {
        "shelf_wall": painted_wall((0.62, 0.67, 0.72), (0.92, 0.92, 0.90)),
        "pale_floorboards": wood_strips((0.72, 0.58, 0.42), (0.40, 0.30, 0.20), 0.18, joint_m=1.5),
        "oak_veneer": wood_strips((0.74, 0.57, 0.38), (0.50, 0.36, 0.22), 0.33),
    }
    return RoomSpec(
        scene_id=SHELF_ID,
        seed=seed,
        parts=shelf_parts(),
        camera=CameraPose((1.45, 1.35, 1.6), pitch_deg=30.0, yaw_deg=8.0, roll_deg=1.2),
        lights=(AreaLight((1.3, 2.2, 2.55), (0.6, 0.6), 2.4), AreaLight((2.6, 1.4, 2.55), (0.4, 0.4), 1.1)),
        materials={**GENERIC_MATERIALS, **materials},
        specular=GENERIC_SPECULAR,
        metadata={
            "shelf_board_tops_m": SHELF_BOARDS,
            "side_table_top_m": SIDE_TABLE_TOP,
            "shelf_label": "shelves",
        },
        supports=("side_table_top", "shelves_board_1", "shelves_board_2"),
        interior_xy=((0.0, 0.0), SHELF_ROOM[:2]),
    )


# ---------------------------------------------------------------------------------------------------
# The rooms by id

SCENES: dict[str, Callable[..., RoomSpec]] = {
    KITCHEN_ID: kitchen_spec,
    DINING_ID: dining_spec,
    OFFICE_ID: office_spec,
    SHELF_ID: shelf_spec,
}
"""Scene id -> spec maker (optional ``seed`` argument), in the order ``--scene all`` writes them."""


def make_scene(scene_id: str = KITCHEN_ID, seed: int | None = None) -> Scene:
    """Render one demo scene (default the kitchen); ``seed`` overrides its render seed, not its layout."""
    maker = SCENES[scene_id]
    spec = maker() if seed is None else maker(seed)
    return render_room(spec, GENERATOR)
