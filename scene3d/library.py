"""The built-in object library: metric, textured objects made by scene3d's own code.

Every maker returns an :class:`~scene3d.objects.ObjectAsset` in the object frame
(metres, z up, base on z = 0, centred on the z axis) and takes a texture variant index
(taken modulo the object's ``TEXTURE_VARIANTS``). Textures are drawn procedurally with
OpenCV, upright, so that printed text reads correctly from outside.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from scene3d.library_drawing import (
    INK,
    RGB,
    WHITE,
    add_grain,
    canvas,
    mix_colours,
    put_text,
    starburst,
    sunburst,
    text_lines,
)
from scene3d.library_meshes import (
    RevolveProfile,
    atlas_box,
    box_net_px,
    elliptical_arc,
    half_round_rim,
    into_rect,
    profile_v,
    revolve,
    revolve_surface,
    revolve_wrapped,
    stack_atlas,
    sweep_tube,
    textured_mesh,
)
from scene3d.objects import ObjectAsset

UNGLAZED: RGB = (200, 184, 160)
"""Bare fired clay, for the unglazed feet of ceramics."""

# --------------------------------------------------------------------------- soda can

SODA_CAN_DIAMETER_M = 0.066
SODA_CAN_HEIGHT_M = 0.122


def _soda_can_profile() -> np.ndarray:
    """(radius, z) profile of a 355 ml can: domed base, straight wall, tapered neck, lid."""
    r, h = SODA_CAN_DIAMETER_M / 2, SODA_CAN_HEIGHT_M
    return np.array(
        [
            [0.0, 0.004],
            [0.022, 0.0],
            [0.027, 0.0],
            [r - 0.001, 0.004],
            [r, 0.008],
            [r, h - 0.016],
            [0.030, h - 0.008],
            [0.027, h - 0.002],
            [0.0265, h],
            [0.024, h - 0.002],
            [0.0, h - 0.002],
        ]
    )


def soda_can_texture(variant: int = 0, size_px: int = 512) -> np.ndarray:
    """A procedurally drawn can wrap (RGB uint8, size x size), drawn upright.

    The label band covers the straight wall; the ends are brushed aluminium.
    Variants change the colour scheme.
    """
    schemes = [
        ((200, 16, 30), (255, 255, 255)),
        ((20, 70, 170), (230, 200, 40)),
        ((20, 130, 60), (250, 250, 250)),
    ]
    base, accent = schemes[variant % len(schemes)]
    rng = np.random.default_rng(variant)
    metal = 170 + rng.normal(0, 6, (size_px, 1, 1)).clip(-20, 20)
    texture = np.broadcast_to(metal, (size_px, size_px, 3)).astype(np.uint8).copy()
    arc_total = _profile_arc_fractions()
    top = int(size_px * (1 - arc_total[1]))
    bottom = int(size_px * (1 - arc_total[0]))
    texture[top:bottom] = base
    wave = (np.sin(np.linspace(0, 4 * np.pi, size_px)) * 0.12 * (bottom - top)).astype(int)
    middle = (top + bottom) // 2
    for x in range(size_px):
        texture[middle + wave[x] - 6 : middle + wave[x] + 6, x] = accent
    cv2.putText(
        texture, "SCENE3D", (size_px // 10, middle - 18), cv2.FONT_HERSHEY_DUPLEX, 1.6, accent, 3, cv2.LINE_AA
    )
    cv2.putText(
        texture,
        "COLA",
        (size_px // 2 + 30, middle + 60),
        cv2.FONT_HERSHEY_DUPLEX,
        1.4,
        accent,
        3,
        cv2.LINE_AA,
    )
    return texture


def _profile_arc_fractions() -> tuple[float, float]:
    """Arc-length fractions (v) where the can's straight wall starts and ends."""
    v = profile_v(_soda_can_profile())
    return float(v[4]), float(v[5])


def soda_can(variant: int = 0) -> ObjectAsset:
    """The built-in soda can: 0.066 m diameter, 0.122 m tall, category ``can``."""
    mesh = revolve(_soda_can_profile(), soda_can_texture(variant))
    return ObjectAsset.from_mesh(f"soda_can_{variant}", "can", mesh)


# --------------------------------------------------------------------------- cereal box

CEREAL_BOX_SIZE_M = (0.19, 0.07, 0.27)
"""Width (x), depth (y) and height (z) of a family-size cereal box; its front faces -y."""
CEREAL_BOX_PX_PER_M = 2000.0


@dataclass(frozen=True)
class _CerealScheme:
    """One cereal brand's print: product name (two lines), colours and the shape of its pieces."""

    name: tuple[str, str]
    base: RGB
    accent: RGB
    piece: RGB
    pieces: Literal["rings", "flakes", "puffs"]


_CEREAL_SCHEMES = (
    _CerealScheme(("CRUNCHY", "O's"), (215, 40, 35), (255, 214, 40), (214, 150, 60), "rings"),
    _CerealScheme(("GOLDEN", "FLAKES"), (30, 90, 175), (255, 255, 255), (232, 176, 72), "flakes"),
    _CerealScheme(("COCOA", "PUFFS"), (110, 60, 150), (120, 220, 90), (92, 52, 30), "puffs"),
)


def _cereal_pieces(
    image: np.ndarray, centre_px: tuple[int, int], half_width_px: int, scheme: _CerealScheme, seed: int
) -> None:
    """A mound of cereal pieces heaped over a bowl's opening centred on ``centre_px``."""
    rng = np.random.default_rng(seed)
    cx, cy = centre_px
    size = 0.13 * half_width_px
    spread = rng.uniform(-0.85, 0.85, 60)
    heap = rng.uniform(0.0, 1.0, 60) * (1.0 - spread**2)
    xs = cx + spread * half_width_px
    ys = cy + 0.12 * half_width_px - heap * 0.55 * half_width_px
    edge = mix_colours(scheme.piece, INK, 0.45)
    for x, y in sorted(zip(xs, ys, strict=True), key=lambda point: point[1]):
        centre = (round(x), round(y))
        angle = float(rng.uniform(0.0, 180.0))
        if scheme.pieces == "rings":
            cv2.circle(image, centre, round(size), edge, round(0.5 * size) + 2, cv2.LINE_AA)
            cv2.circle(image, centre, round(size), scheme.piece, round(0.5 * size), cv2.LINE_AA)
        elif scheme.pieces == "flakes":
            axes = (round(1.3 * size), round(0.8 * size))
            cv2.ellipse(image, centre, axes, angle, 0, 360, scheme.piece, -1, cv2.LINE_AA)
            cv2.ellipse(image, centre, axes, angle, 0, 360, edge, 2, cv2.LINE_AA)
        else:
            cv2.circle(image, centre, round(0.8 * size), scheme.piece, -1, cv2.LINE_AA)
            cv2.circle(image, centre, round(0.8 * size), edge, 2, cv2.LINE_AA)
            highlight = (round(x - 0.3 * size), round(y - 0.3 * size))
            cv2.circle(
                image, highlight, round(0.2 * size), mix_colours(scheme.piece, WHITE, 0.5), -1, cv2.LINE_AA
            )


def _cereal_bowl(
    image: np.ndarray, centre_px: tuple[int, int], half_width_px: int, scheme: _CerealScheme
) -> None:
    """A bowl of cereal in milk with a spoon, its opening an ellipse centred on ``centre_px``."""
    a, b = half_width_px, round(0.3 * half_width_px)
    cv2.ellipse(image, centre_px, (a, round(0.8 * a)), 0, 0, 180, (245, 245, 250), -1, cv2.LINE_AA)
    cv2.ellipse(image, centre_px, (a, round(0.8 * a)), 0, 0, 180, (60, 90, 170), 4, cv2.LINE_AA)
    band = (centre_px[0], centre_px[1] + round(0.3 * a))
    cv2.ellipse(image, band, (round(0.93 * a), round(0.45 * a)), 0, 20, 160, (60, 90, 170), 6, cv2.LINE_AA)
    cv2.ellipse(image, centre_px, (a, b), 0, 0, 360, (250, 248, 240), -1, cv2.LINE_AA)
    cv2.ellipse(image, centre_px, (a, b), 0, 0, 360, (60, 90, 170), 4, cv2.LINE_AA)
    spoon_tip = (centre_px[0] + round(0.95 * a), centre_px[1] - round(0.9 * a))
    spoon_neck = (centre_px[0] + round(0.35 * a), centre_px[1] - round(0.15 * a))
    cv2.line(image, spoon_neck, spoon_tip, (150, 150, 160), round(0.09 * a), cv2.LINE_AA)
    _cereal_pieces(image, centre_px, a, scheme, seed=len(scheme.name[1]))


def _cereal_front(scheme: _CerealScheme, width_px: int, height_px: int) -> np.ndarray:
    """The front panel (RGB, height x width): brand band, product name, starburst, bowl of cereal."""
    w, h = width_px, height_px
    image = canvas(h, w, scheme.base)
    sunburst(image, (w / 2, 0.68 * h), mix_colours(scheme.base, WHITE, 0.15))
    cv2.rectangle(image, (0, 0), (w, round(0.1 * h)), WHITE, -1)
    put_text(image, "SCENE3D", (w / 2, 0.05 * h), (0.6 * w, 0.055 * h), scheme.base)
    for row, line in enumerate(scheme.name):
        put_text(image, line, (w / 2, (0.18 + 0.12 * row) * h), (0.88 * w, 0.09 * h), scheme.accent, INK, 2.6)
    _cereal_bowl(image, (round(w / 2), round(0.68 * h)), round(0.36 * w), scheme)
    starburst(image, (0.8 * w, 0.45 * h), 0.11 * w, (255, 230, 0))
    put_text(image, "NEW!", (0.8 * w, 0.45 * h), (0.14 * w, 0.05 * h), (220, 20, 20))
    cv2.rectangle(image, (0, round(0.93 * h)), (w, h), mix_colours(scheme.base, INK, 0.4), -1)
    put_text(image, "NET WT 12 OZ (340 g)", (w / 2, 0.965 * h), (0.7 * w, 0.03 * h), WHITE, weight=1.2)
    return image


def _cereal_back(scheme: _CerealScheme, width_px: int, height_px: int, seed: int) -> np.ndarray:
    """The back panel (RGB, height x width): a game heading, a maze and small print."""
    w, h = width_px, height_px
    image = canvas(h, w, mix_colours(scheme.base, WHITE, 0.8))
    cv2.rectangle(image, (0, 0), (w, round(0.14 * h)), scheme.base, -1)
    put_text(image, "MAZE TIME!", (w / 2, 0.07 * h), (0.8 * w, 0.08 * h), scheme.accent, INK, 2.4)
    rng = np.random.default_rng(seed)
    cells, x0, y0 = 9, round(0.1 * w), round(0.2 * h)
    pitch = round(0.8 * w / cells)
    cv2.rectangle(image, (x0, y0), (x0 + cells * pitch, y0 + cells * pitch), INK, 3)
    for i in range(cells):
        for j in range(cells):
            east = j < cells - 1 and (i == 0 or rng.random() < 0.5)
            x, y = x0 + j * pitch, y0 + i * pitch
            if east:
                cv2.line(image, (x + pitch, y), (x + pitch, y + pitch), INK, 3)
            elif i > 0:
                cv2.line(image, (x, y), (x + pitch, y), INK, 3)
    print_box = (x0, y0 + cells * pitch + round(0.04 * h), w - x0, round(0.97 * h))
    lines = [
        "Help the spoon reach the bowl!",
        "Start at the top left.",
        "Collect all 6 boxes.",
        "SCENE3D FOODS",
    ]
    text_lines(image, lines, print_box, INK)
    return image


def _nutrition_panel(width_px: int, height_px: int, colour: RGB) -> np.ndarray:
    """A side panel (RGB, height x width) with a white nutrition facts table."""
    w, h = width_px, height_px
    image = canvas(h, w, colour)
    x0, y0, x1, y1 = round(0.08 * w), round(0.05 * h), round(0.92 * w), round(0.6 * h)
    cv2.rectangle(image, (x0, y0), (x1, y1), WHITE, -1)
    cv2.rectangle(image, (x0, y0), (x1, y1), INK, 2)
    put_text(image, "Nutrition", ((x0 + x1) / 2, y0 + 0.04 * h), (0.8 * (x1 - x0), 0.04 * h), INK)
    rows = [
        "Serving 30 g",
        "Calories 110",
        "Fat 1.5 g",
        "Sodium 160 mg",
        "Carbs 24 g",
        "Sugars 9 g",
        "Protein 2 g",
    ]
    top = round(y0 + 0.08 * h)
    pitch = (y1 - top) / len(rows)
    for row in range(len(rows)):
        y = round(top + row * pitch)
        cv2.line(image, (x0 + 4, y), (x1 - 4, y), INK, 1)
    text_lines(image, rows, (x0 + 6, top, x1 - 4, y1), INK)
    ingredients = ["Ingredients: whole", "grain oats, sugar,", "corn, salt, honey."]
    text_lines(image, ingredients, (x0, y1 + round(0.02 * h), x1, y1 + round(0.14 * h)), WHITE)
    return image


def _cereal_spine(scheme: _CerealScheme, width_px: int, height_px: int) -> np.ndarray:
    """A side panel (RGB, height x width) with the product name running up it."""
    rotated = canvas(width_px, height_px, scheme.base)
    cv2.rectangle(rotated, (0, 0), (height_px, round(0.2 * width_px)), scheme.accent, -1)
    name = " ".join(scheme.name)
    put_text(rotated, name, (height_px / 2, 0.58 * width_px), (0.85 * height_px, 0.4 * width_px), WHITE, INK)
    return np.ascontiguousarray(np.rot90(rotated))


def _cereal_top(scheme: _CerealScheme, width_px: int, height_px: int) -> np.ndarray:
    """The top panel (RGB, height x width): the product name."""
    image = canvas(height_px, width_px, scheme.base)
    centre, box = (width_px / 2, height_px / 2), (0.8 * width_px, 0.35 * height_px)
    put_text(image, " ".join(scheme.name), centre, box, scheme.accent, INK)
    return image


def _cereal_bottom(width_px: int, height_px: int, seed: int) -> np.ndarray:
    """The bottom panel (RGB, height x width): a white barcode label."""
    w, h = width_px, height_px
    image = canvas(h, w, WHITE)
    bars = np.random.default_rng(seed).integers(1, 4, 40)
    x = round(0.3 * w)
    for index, bar in enumerate(bars):
        if index % 2 == 0:
            cv2.rectangle(image, (x, round(0.2 * h)), (x + bar * 2 - 1, round(0.7 * h)), INK, -1)
        x += bar * 2
    put_text(image, "0 12345 67890 5", (w / 2, 0.83 * h), (0.4 * w, 0.1 * h), INK, weight=1.0)
    return image


def cereal_box_texture(variant: int = 0) -> np.ndarray:
    """The printed box (RGB uint8) laid out as :func:`box_net_px` for the cereal box, drawn upright."""
    scheme = _CEREAL_SCHEMES[variant % len(_CEREAL_SCHEMES)]
    net = box_net_px(CEREAL_BOX_SIZE_M, CEREAL_BOX_PX_PER_M)
    size = {face: (x1 - x0, y1 - y0) for face, (x0, y0, x1, y1) in net.items()}
    panels = {
        "front": _cereal_front(scheme, *size["front"]),
        "back": _cereal_back(scheme, *size["back"], seed=variant),
        "left": _nutrition_panel(*size["left"], scheme.base),
        "right": _cereal_spine(scheme, *size["right"]),
        "top": _cereal_top(scheme, *size["top"]),
        "bottom": _cereal_bottom(*size["bottom"], seed=variant),
    }
    atlas = canvas(net["bottom"][3], net["back"][2], scheme.base)
    for face, panel in panels.items():
        x0, y0, x1, y1 = net[face]
        atlas[y0:y1, x0:x1] = panel
    return add_grain(atlas, variant, 2.0)


def cereal_box(variant: int = 0) -> ObjectAsset:
    """A printed cereal box, 0.19 m wide (x), 0.07 m deep (y), 0.27 m tall; category ``cereal_box``."""
    mesh = atlas_box(CEREAL_BOX_SIZE_M, cereal_box_texture(variant), CEREAL_BOX_PX_PER_M)
    return ObjectAsset.from_mesh(f"cereal_box_{variant}", "cereal_box", mesh)


# --------------------------------------------------------------------------- mug

MUG_DIAMETER_M = 0.08
MUG_HEIGHT_M = 0.095
MUG_HANDLE_REACH_M = 0.03
"""How far the handle stands out from the mug's wall (along +x)."""
MUG_FLOOR_M = 0.008
"""Height of the inner floor above the base."""
_MUG_WALL_M = 0.004
_MUG_HANDLE_HALF_AXES_M = (0.0045, 0.0065)
"""Half thickness (in the handle's plane) and half width (along y) of the handle's section."""


@dataclass(frozen=True)
class _GlazeScheme:
    """A glazed ceramic: outer and inner glaze, an accent colour (print or rim band), printed lines of
    text (mugs) or a ring of dots (bowls)."""

    outer: RGB
    inner: RGB
    accent: RGB
    print_lines: tuple[str, ...] = ()
    dots: bool = False


_MUG_SCHEMES = (
    _GlazeScheme((240, 238, 230), (240, 238, 230), (190, 30, 40), ("SCENE3D", "COFFEE CO.")),
    _GlazeScheme((28, 44, 92), (245, 244, 238), (250, 250, 250), ("GOOD", "MORNING")),
    _GlazeScheme((184, 36, 40), (236, 230, 214), (184, 36, 40)),
    _GlazeScheme((128, 160, 126), (245, 244, 238), (128, 160, 126)),
)


def _mug_profile() -> RevolveProfile:
    """The mug's hollow profile: recessed base, rounded foot, wall, rim, inner wall, inner floor."""
    r, h, wall, floor = MUG_DIAMETER_M / 2, MUG_HEIGHT_M, _MUG_WALL_M, MUG_FLOOR_M
    inner, fillet = r - wall, 0.004
    return RevolveProfile.join(
        {
            "base": [(0.0, 0.0015), (r - 0.008, 0.0015)],
            "foot": np.concatenate(
                [
                    [(r - 0.006, 0.0), (r - 0.003, 0.0)],
                    elliptical_arc((r - 0.003, 0.003), (0.003, 0.003), (-90, 0), 4),
                ]
            ),
            "outer": [(r, h - wall / 2)],
            "rim": half_round_rim(r, inner, h),
            "inner": np.concatenate(
                [
                    [(inner, floor + fillet)],
                    elliptical_arc((inner - fillet, floor + fillet), (fillet, fillet), (0, -90), 4),
                ]
            ),
            "floor": [(0.0, floor)],
        }
    )


def _mug_handle_path(steps: int = 48) -> np.ndarray:
    """(steps + 1, 3) centreline of the handle in the y = 0 plane: a rounded D on the +x side from the
    top joint down to the bottom one, both ends sunk into the middle of the wall (hiding the open ends)."""
    r, thickness = MUG_DIAMETER_M / 2, _MUG_HANDLE_HALF_AXES_M[0]
    start = r - _MUG_WALL_M / 2
    top, bottom = 0.078, 0.028
    t = np.linspace(np.pi / 2, -np.pi / 2, steps + 1)
    x = start + (r + MUG_HANDLE_REACH_M - thickness - start) * np.cos(t).clip(0.0, 1.0) ** 0.8
    z = (top + bottom) / 2 + (top - bottom) / 2 * np.sign(np.sin(t)) * np.abs(np.sin(t)) ** 0.8
    return np.stack([x, np.zeros_like(x), z], axis=1)


def _glaze_wrap(
    profile: RevolveProfile, radius_m: float, scheme: _GlazeScheme, inside: tuple[str, ...]
) -> np.ndarray:
    """A ceramic's wrap texture (RGB uint8) for ``profile``: bare clay on the base and foot, the inner glaze
    on the ``inside`` parts, the outer glaze elsewhere; square pixels on the surface at ``radius_m``."""
    height, width = profile.wrap_shape(radius_m, 1024)
    image = canvas(height, width, scheme.outer)
    for part, colour in [("base", UNGLAZED), ("foot", UNGLAZED)] + [(part, scheme.inner) for part in inside]:
        top, bottom = profile.rows(part, height)
        image[top:bottom] = colour
    return image


def _print_badge(
    image: np.ndarray, centre_px: tuple[float, float], size_px: float, scheme: _GlazeScheme
) -> None:
    """A round badge ``size_px`` across with the scheme's print lines, in its accent colour."""
    cx, cy = centre_px
    cv2.circle(
        image,
        (round(cx), round(cy)),
        round(size_px / 2),
        scheme.accent,
        max(2, round(size_px / 40)),
        cv2.LINE_AA,
    )
    pitch = 0.6 * size_px / len(scheme.print_lines)
    for row, line in enumerate(scheme.print_lines):
        y = cy + (row - (len(scheme.print_lines) - 1) / 2) * pitch
        put_text(image, line, (cx, y), (0.7 * size_px, 0.6 * pitch), scheme.accent)


def _mug_wrap(profile: RevolveProfile, scheme: _GlazeScheme) -> np.ndarray:
    """The mug body's wrap (RGB uint8): inner glaze over the rim and inside, and any printed badge
    4.5 cm across on the front (u = 0.75, facing -y, with the handle on the right)."""
    r = MUG_DIAMETER_M / 2
    wrap = _glaze_wrap(profile, r, scheme, inside=("rim", "inner", "floor"))
    if scheme.print_lines:
        top, bottom = profile.rows("outer", len(wrap))
        px_per_m = wrap.shape[1] / (2.0 * np.pi * r)
        _print_badge(wrap, (0.75 * wrap.shape[1], (top + bottom) / 2), 0.045 * px_per_m, scheme)
    return wrap


def mug(variant: int = 0) -> ObjectAsset:
    """A coffee mug with a handle on its +x side: 0.08 m diameter, 0.095 m tall, open top; category ``mug``.

    One mesh and one texture: the body's wrap above a strip of outer glaze for the handle.
    """
    scheme = _MUG_SCHEMES[variant % len(_MUG_SCHEMES)]
    profile = _mug_profile()
    wrap = _mug_wrap(profile, scheme)
    atlas, (wrap_rect, handle_rect) = stack_atlas([wrap, canvas(32, wrap.shape[1], scheme.outer)])
    body_vertices, body_faces, body_uv = revolve_surface(profile.points, 96)
    handle_vertices, handle_faces, handle_uv = sweep_tube(
        _mug_handle_path(), _MUG_HANDLE_HALF_AXES_M, np.array([0.0, 1.0, 0.0]), 16
    )
    mesh = textured_mesh(
        np.concatenate([body_vertices, handle_vertices]),
        np.concatenate([body_faces, handle_faces + len(body_vertices)]),
        np.concatenate([into_rect(body_uv, wrap_rect), into_rect(handle_uv, handle_rect)]),
        add_grain(atlas, variant, 1.5),
    )
    return ObjectAsset.from_mesh(f"mug_{variant}", "mug", mesh)


# --------------------------------------------------------------------------- bowl

BOWL_DIAMETER_M = 0.16
BOWL_HEIGHT_M = 0.06
BOWL_FLOOR_M = 0.009
"""Height of the inner floor's centre above the base."""
_BOWL_WALL_M = 0.0035

_BOWL_SCHEMES = (
    _GlazeScheme((238, 238, 232), (238, 238, 232), (38, 70, 150)),
    _GlazeScheme((176, 88, 58), (238, 226, 200), (120, 56, 36)),
    _GlazeScheme((36, 128, 138), (246, 246, 240), (246, 246, 240), dots=True),
)


def _bowl_profile() -> RevolveProfile:
    """The bowl's hollow profile: recessed base, foot ring, elliptical outer wall, rim, inner wall, floor."""
    r, wall = BOWL_DIAMETER_M / 2, _BOWL_WALL_M
    centre_z = BOWL_HEIGHT_M - wall / 2
    foot_r, foot_z = 0.0385, 0.006
    start = np.arccos(foot_r / r)
    outer_half_height = (centre_z - foot_z) / np.sin(start)
    return RevolveProfile.join(
        {
            "base": [(0.0, 0.003), (0.029, 0.003)],
            "foot": [(0.031, 0.0), (0.036, 0.0), (foot_r, foot_z)],
            "outer": elliptical_arc((0.0, centre_z), (r, outer_half_height), (-np.degrees(start), 0), 16),
            "rim": half_round_rim(r, r - wall, BOWL_HEIGHT_M),
            "inner": elliptical_arc((0.0, centre_z), (r - wall, centre_z - BOWL_FLOOR_M), (0, -90), 15)[:-1],
            "floor": [(0.0, BOWL_FLOOR_M)],
        }
    )


def _bowl_wrap(profile: RevolveProfile, scheme: _GlazeScheme) -> np.ndarray:
    """The bowl's wrap (RGB uint8): inner glaze inside, an accent band over the rim, any ring of dots."""
    wrap = _glaze_wrap(profile, BOWL_DIAMETER_M / 2, scheme, inside=("inner", "floor"))
    height, width = wrap.shape[:2]
    rim_top, rim_bottom = profile.rows("rim", height)
    band = round(0.02 * height)
    wrap[rim_top - band : rim_bottom + band] = scheme.accent
    if scheme.dots:
        top, bottom = profile.rows("outer", height)
        y = round(top + 0.3 * (bottom - top))
        for x in range(width // 48, width, width // 24):
            cv2.circle(wrap, (x, y), band, scheme.accent, -1, cv2.LINE_AA)
    return wrap


def bowl(variant: int = 0) -> ObjectAsset:
    """A glazed bowl on a foot ring: 0.16 m diameter, 0.06 m tall, open top; category ``bowl``."""
    scheme = _BOWL_SCHEMES[variant % len(_BOWL_SCHEMES)]
    profile = _bowl_profile()
    wrap = add_grain(_bowl_wrap(profile, scheme), variant, 1.5)
    mesh = revolve_wrapped(profile.points, wrap, 96)
    return ObjectAsset.from_mesh(f"bowl_{variant}", "bowl", mesh)


# --------------------------------------------------------------------------- bottle

BOTTLE_DIAMETER_M = 0.07
BOTTLE_HEIGHT_M = 0.25


@dataclass(frozen=True)
class _BottleScheme:
    """A bottle's glass, label paper, ink and cap colours and the label's two lines of text."""

    glass: RGB
    paper: RGB
    ink: RGB
    cap: RGB
    label: tuple[str, str]


_BOTTLE_SCHEMES = (
    _BottleScheme((34, 92, 44), (240, 232, 204), (170, 28, 32), (212, 176, 70), ("SCENE3D", "LAGER")),
    _BottleScheme((122, 62, 18), (250, 250, 246), (24, 40, 90), (180, 30, 30), ("PALE", "ALE")),
    _BottleScheme((160, 196, 204), (36, 96, 180), (255, 255, 255), (245, 245, 245), ("SPRING", "WATER")),
)


def _bottle_profile() -> RevolveProfile:
    """The bottle's closed profile: punted base, heel, straight wall (label band), shoulder, neck, cap."""
    r, h = BOTTLE_DIAMETER_M / 2, BOTTLE_HEIGHT_M
    neck_r, cap_r = 0.0125, 0.0148
    s = np.linspace(0.0, 1.0, 13)[1:]
    shoulder = np.stack([neck_r + (r - neck_r) * (1.0 + np.cos(np.pi * s)) / 2, 0.15 + 0.055 * s], axis=1)
    return RevolveProfile.join(
        {
            "base": [(0.0, 0.004), (0.026, 0.0)],
            "heel": np.concatenate(
                [[(r - 0.004, 0.0)], elliptical_arc((r - 0.004, 0.004), (0.004, 0.004), (-90, 0), 4)]
            ),
            "glass_low": [(r, 0.045)],
            "label": [(r, 0.135)],
            "glass_high": [(r, 0.15)],
            "shoulder": shoulder,
            "neck": [(neck_r, 0.226)],
            "cap_side": [(cap_r, 0.226), (cap_r, h - 0.002)],
            "cap_top": np.concatenate(
                [elliptical_arc((cap_r - 0.002, h - 0.002), (0.002, 0.002), (0, 90), 3), [(0.0, h)]]
            ),
        }
    )


def _bottle_wrap(profile: RevolveProfile, scheme: _BottleScheme) -> np.ndarray:
    """The bottle's wrap (RGB uint8): glass, a paper label band with the name on the front (u = 0.75, facing
    -y) and small print on the back, a ridged cap; square pixels on the wall."""
    height, width = profile.wrap_shape(BOTTLE_DIAMETER_M / 2, 1024)
    image = canvas(height, width, scheme.glass)
    top, bottom = profile.rows("label", height)
    image[top:bottom] = scheme.paper
    stripe = round(0.06 * (bottom - top))
    image[top + stripe : top + 2 * stripe] = image[bottom - 2 * stripe : bottom - stripe] = scheme.ink
    label_height = bottom - top - 4 * stripe
    for row, line in enumerate(scheme.label):
        centre = (0.75 * width, top + 2 * stripe + (row + 0.5) * label_height / 2)
        put_text(image, line, centre, (0.26 * width, 0.36 * label_height), scheme.ink, weight=2.4)
    lines = ["Brewed and bottled by", "SCENE3D, Synthetic St.", "500 ml   5% vol", "Best before: see cap"]
    text_lines(
        image,
        lines,
        (round(0.14 * width), top + 3 * stripe, round(0.36 * width), bottom - 3 * stripe),
        scheme.ink,
    )
    image[profile.rows("cap_top", height)[0] : profile.rows("cap_side", height)[1]] = scheme.cap
    side_top, side_bottom = profile.rows("cap_side", height)
    for x in range(0, width, 12):
        image[side_top:side_bottom, x : x + 4] = mix_colours(scheme.cap, INK, 0.35)
    return image


def bottle(variant: int = 0) -> ObjectAsset:
    """A capped glass bottle with a paper label: 0.07 m diameter, 0.25 m tall; category ``bottle``."""
    scheme = _BOTTLE_SCHEMES[variant % len(_BOTTLE_SCHEMES)]
    profile = _bottle_profile()
    texture = add_grain(_bottle_wrap(profile, scheme), variant, 1.5)
    mesh = revolve_wrapped(profile.points, texture, 64)
    return ObjectAsset.from_mesh(f"bottle_{variant}", "bottle", mesh)


# --------------------------------------------------------------------------- registry

BUILTIN_OBJECTS: dict[str, Callable[[int], ObjectAsset]] = {
    "soda_can": soda_can,
    "cereal_box": cereal_box,
    "mug": mug,
    "bowl": bowl,
    "bottle": bottle,
}
"""Built-in object makers by name; each takes a texture variant index."""

TEXTURE_VARIANTS: dict[str, int] = {
    "soda_can": 3,
    "cereal_box": len(_CEREAL_SCHEMES),
    "mug": len(_MUG_SCHEMES),
    "bowl": len(_BOWL_SCHEMES),
    "bottle": len(_BOTTLE_SCHEMES),
}
"""Number of distinct texture variants of each built-in object (variant indices wrap around)."""
