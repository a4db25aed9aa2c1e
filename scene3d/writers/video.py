"""Datasets of a video: COCO with videos and tracks, MOT ground truth, BOP world poses, a preview video.

- ``coco.json``: COCO instances (pycocotools loads it) extended as TAO and COCO-VID do: a
  ``videos`` list (id, name, width, height, length), images with ``video_id`` and
  ``frame_index`` (0-based), annotations with ``track_id`` and ``video_id``, and a ``tracks``
  list (id, category_id, video_id). A track's id is the object's number in the sequence: the
  same in every frame it is seen in.
- ``mot/gt.txt``: MOT Challenge ground truth, one line per object and frame:
  ``frame, id, x, y, w, h, 1, class, visibility`` (frame from 1, the visible box, the category id,
  the visible fraction).
- BOP: one scene per sequence, each frame's ``scene_camera.json`` entry with the camera's
  world-to-camera pose ``cam_R_w2c``, ``cam_t_w2c`` (millimetres) as BOP's video datasets have.
- ``preview.mp4`` (MPEG-4 part 2 via OpenCV, 10 frames per second) and ``preview_strip.jpg``:
  the frames with every track's visible box and number in a colour of its own.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np

from scene3d.annotate import Annotation
from scene3d.reports.preview import outlined_text

PREVIEW_FPS = 10
STRIP_FRAMES = 6


def track_colour(track_id: int) -> tuple[int, int, int]:
    """A bright colour (RGB) of a track, the same in every frame."""
    hue = (track_id * 47) % 180
    hsv = np.array([[[hue, 220, 255]]], np.uint8)
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0])


def draw_tracks(rgb: np.ndarray, annotations: list[Annotation]) -> np.ndarray:
    """RGB uint8 copy of a frame with each object's visible box and "#track category" label."""
    canvas = rgb.copy()
    for annotation in annotations:
        colour = track_colour(annotation.instance_id)
        x, y, w, h = annotation.bbox_xywh
        cv2.rectangle(canvas, (x, y), (x + w - 1, y + h - 1), colour, 2, cv2.LINE_AA)
        outlined_text(
            canvas, f"#{annotation.instance_id} {annotation.category}", (x, max(12, y - 4)), 0.45, colour
        )
    return canvas


def video_coco(coco: dict, sequence_id: str, width: int, height: int) -> dict:
    """A COCO dataset of one video's frames (images numbered by frame) with the video fields
    (see the module docstring): track ids are the annotations' instance ids."""
    images = [{**image, "video_id": 1, "frame_index": image["id"]} for image in coco["images"]]
    annotations = [{**a, "track_id": a["instance_id"], "video_id": 1} for a in coco["annotations"]]
    tracks = {a["track_id"]: a["category_id"] for a in annotations}
    return {
        "info": coco["info"],
        "videos": [{"id": 1, "name": sequence_id, "width": width, "height": height, "length": len(images)}],
        "images": images,
        "annotations": annotations,
        "tracks": [{"id": t, "category_id": c, "video_id": 1} for t, c in sorted(tracks.items())],
        "categories": coco["categories"],
    }


def mot_lines(coco: dict) -> str:
    """MOT Challenge ``gt.txt`` text of a video COCO (see the module docstring)."""
    rows = sorted(
        (a["image_id"] + 1, a["track_id"], *a["bbox"], a["category_id"], a["visib_fract"])
        for a in coco["annotations"]
    )
    return "".join(f"{f},{t},{x},{y},{w},{h},1,{c},{v:.4f}\n" for f, t, x, y, w, h, c, v in rows)


def world_camera_entry(camera_from_world: np.ndarray) -> dict:
    """BOP's world-to-camera pose of a frame: rotation row-major and translation in millimetres."""
    return {
        "cam_R_w2c": [round(float(v), 9) for v in camera_from_world[:3, :3].ravel()],
        "cam_t_w2c": [round(float(v) * 1000.0, 6) for v in camera_from_world[:3, 3]],
    }


def preview_video(frames: list[np.ndarray]) -> bytes:
    """An MP4 (MPEG-4 part 2, PREVIEW_FPS frames per second) of RGB uint8 frames of one size."""
    height, width = frames[0].shape[:2]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "preview.mp4"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), PREVIEW_FPS, (width, height))
        for frame in frames:
            writer.write(np.ascontiguousarray(frame[..., ::-1]))
        writer.release()
        return path.read_bytes()


def preview_strip(frames: list[np.ndarray], count: int = STRIP_FRAMES, width_px: int = 320) -> np.ndarray:
    """``count`` frames spread evenly over the video, side by side, each ``width_px`` wide."""
    picks = np.unique(np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int))
    height = round(frames[0].shape[0] * width_px / frames[0].shape[1])
    return np.hstack([cv2.resize(frames[i], (width_px, height), interpolation=cv2.INTER_AREA) for i in picks])
