"""The support-surface report: a JSON summary and a picture a person can check at a glance."""

from __future__ import annotations

import cv2
import numpy as np

from scene3d.camera import Intrinsics
from scene3d.geometry import SceneGeometry
from scene3d.reports.preview import FONT, outlined_text
from scene3d.scene import Scene

PALETTE = [
    (230, 25, 75),
    (60, 180, 75),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
    (0, 128, 128),
]


def _rounded(values: np.ndarray, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in np.ravel(values)]


def planes_summary(scene: Scene, geometry: SceneGeometry) -> dict:
    """JSON-ready summary: gravity, RANSAC planes, and every support surface with its plane,
    kind, label, area, heights, free space, pixel count and polygon (plane coordinates, m)."""
    targets = {id(s) for s in geometry.targets}
    return {
        "scene_id": scene.scene_id,
        "gravity": {
            "down": _rounded(geometry.gravity.down),
            "source": geometry.gravity.source,
            "confidence": round(geometry.gravity.confidence, 3),
            "given_down": None if (given := geometry.gravity.given_down) is None else _rounded(given),
        },
        "planes": [
            {"normal": _rounded(p.normal), "offset_m": round(p.offset_m, 4), "support": p.support}
            for p in geometry.planes
        ],
        "surfaces": [
            {
                "kind": s.kind,
                "label": s.label,
                "placement_target": id(s) in targets,
                "normal": _rounded(s.normal),
                "offset_m": round(s.offset_m, 4),
                "area_m2": round(s.area_m2, 4),
                "camera_height_m": round(s.camera_height_m, 4),
                "height_above_floor_m": None
                if s.height_above_floor_m is None
                else round(s.height_above_floor_m, 4),
                "free_height_m": None if s.free_height_m is None else round(s.free_height_m, 4),
                "pixels": int(s.mask.sum()),
                "origin_m": _rounded(s.origin_m),
                "axis_u": _rounded(s.axis_u),
                "axis_v": _rounded(s.axis_v),
                "polygon_uv_m": [_rounded(vertex) for vertex in s.polygon_uv_m],
                "holes_uv_m": [[_rounded(vertex) for vertex in hole] for hole in s.holes_uv_m],
            }
            for s in geometry.surfaces
        ],
    }


def _gravity_arrow(k: Intrinsics, start_m: np.ndarray, down: np.ndarray, length_m: float) -> tuple:
    tail, head = k.project(np.stack([start_m, start_m + length_m * down]))
    return tuple(np.round(tail).astype(int)), tuple(np.round(head).astype(int))


LABEL_FONT, LABEL_SCALE = FONT, 0.45


def _label_box(
    text: str, mask: np.ndarray, taken: list[tuple[int, int, int, int]]
) -> tuple[int, int, int, int]:
    """Where (x, y, w, h; y the top) a surface's label goes: centred on the surface pixel nearest
    its median that keeps the label inside the picture and off every label already placed
    (``taken``); where the surface has no room, at the free place nearest its median."""
    (width, height), baseline = cv2.getTextSize(text, LABEL_FONT, LABEL_SCALE, 1)
    width, height = width + 2, height + baseline + 2
    image_h, image_w = mask.shape
    rows, cols = np.nonzero(mask)
    centre = np.array([np.median(cols), np.median(rows)])
    grid_rows, grid_cols = np.mgrid[0:image_h:4, 0:image_w:4]
    for candidate_cols, candidate_rows in ((cols, rows), (grid_cols.ravel(), grid_rows.ravel())):
        order = np.argsort(np.hypot(candidate_cols - centre[0], candidate_rows - centre[1]))
        for i in order[:: max(1, len(order) // 2000)]:
            x, y = int(candidate_cols[i]) - width // 2, int(candidate_rows[i]) - height // 2
            inside = x >= 0 and y >= 0 and x + width <= image_w and y + height <= image_h
            if inside and all(
                x + width <= a or a + c <= x or y + height <= b or b + d <= y for a, b, c, d in taken
            ):
                return x, y, width, height
    return int(np.clip(centre[0] - width // 2, 0, max(image_w - width, 0))), 0, width, height


def _put_label(canvas: np.ndarray, text: str, box: tuple[int, int, int, int], colour: tuple) -> None:
    x, y, _, height = box
    outlined_text(canvas, text, (x + 1, y + height - 4), LABEL_SCALE, colour)


def draw_planes(scene: Scene, geometry: SceneGeometry) -> np.ndarray:
    """RGB uint8 picture: each surface tinted and outlined with its kind, label and height (labels
    placed so that none covers another), and gravity drawn as an arrow 0.3 m long from a point
    0.4 m above the largest surface."""
    canvas = scene.rgb.astype(np.float32)
    for index, surface in enumerate(geometry.surfaces):
        colour = np.array(PALETTE[index % len(PALETTE)], np.float32)
        canvas[surface.mask] = 0.45 * canvas[surface.mask] + 0.55 * colour
    canvas = canvas.astype(np.uint8)
    source = f"gravity: {geometry.gravity.source} ({geometry.gravity.confidence:.2f})"
    (title_w, title_h), _ = cv2.getTextSize(source, LABEL_FONT, 0.55, 1)
    taken = [(0, 0, title_w + 16, title_h + 16)]
    for index, surface in enumerate(geometry.surfaces):
        colour = PALETTE[index % len(PALETTE)]
        contours, _ = cv2.findContours(
            surface.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
        )
        cv2.drawContours(canvas, contours, -1, colour, 2, cv2.LINE_AA)
        height = "" if surface.height_above_floor_m is None else f" {surface.height_above_floor_m:.2f} m"
        text = f"{surface.label or surface.kind}{height} {surface.area_m2:.2f} m2"
        box = _label_box(text, surface.mask, taken)
        taken.append(box)
        _put_label(canvas, text, box, (255, 255, 255))
    if geometry.surfaces:
        anchor = geometry.surfaces[0].origin_m - 0.4 * geometry.gravity.down
        tail, head = _gravity_arrow(scene.intrinsics, anchor, geometry.gravity.down, 0.3)
        cv2.arrowedLine(canvas, tail, head, (255, 255, 0), 3, cv2.LINE_AA, tipLength=0.25)
        outlined_text(canvas, "g", (head[0] + 6, head[1]), 0.7, (255, 255, 0))
    outlined_text(canvas, source, (8, 20), 0.55, (255, 255, 0))
    return canvas
