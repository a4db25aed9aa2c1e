"""A picture for people: the composite with each object's visible and amodal box."""

from __future__ import annotations

import cv2
import numpy as np

from scene3d.annotate import Annotation

VISIBLE_COLOUR = (40, 220, 60)
AMODAL_COLOUR = (250, 200, 30)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def outlined_text(
    canvas: np.ndarray, text: str, origin: tuple[int, int], scale: float, colour: tuple
) -> None:
    """``text`` drawn on ``canvas`` in ``colour`` with a black outline. The outline is the same thin
    text a pixel off in every direction: a thicker stroke advances each glyph further, so the
    two drawings would drift apart along the text."""
    x, y = origin
    for dx, dy in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cv2.putText(canvas, text, (x + dx, y + dy), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, text, origin, FONT, scale, colour, 1, cv2.LINE_AA)


def draw_preview(rgb: np.ndarray, annotations: list[Annotation]) -> np.ndarray:
    """RGB uint8 copy of ``rgb`` with visible boxes (green), amodal boxes (amber) and labels."""
    canvas = rgb.copy()
    for annotation in annotations:
        ax, ay, aw, ah = annotation.amodal_bbox_xywh
        cv2.rectangle(canvas, (ax, ay), (ax + aw - 1, ay + ah - 1), AMODAL_COLOUR, 1, cv2.LINE_AA)
        x, y, w, h = annotation.bbox_xywh
        cv2.rectangle(canvas, (x, y), (x + w - 1, y + h - 1), VISIBLE_COLOUR, 2, cv2.LINE_AA)
        outlined_text(
            canvas,
            f"{annotation.category} {annotation.visib_fract:.2f}",
            (x, max(12, y - 4)),
            0.45,
            VISIBLE_COLOUR,
        )
    return canvas
