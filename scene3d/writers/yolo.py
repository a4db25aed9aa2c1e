"""YOLO (ultralytics) detection labels: one text file per image beside ``images/``, and ``data.yaml``.

Each line is ``class x_centre y_centre width height`` of an object's VISIBLE box,
normalised by the image size; classes count from 0 in the dataset's category order.
"""

from __future__ import annotations

import yaml

from scene3d.annotate import Annotation


def yolo_labels(annotations: list[Annotation], categories: list[str], width: int, height: int) -> str:
    """The label file text for one image (empty for an image with no object)."""
    lines = []
    for annotation in annotations:
        x, y, w, h = annotation.bbox_xywh
        values = ((x + w / 2) / width, (y + h / 2) / height, w / width, h / height)
        lines.append(f"{categories.index(annotation.category)} " + " ".join(f"{v:.6f}" for v in values))
    return "".join(line + "\n" for line in lines)


def yolo_data_yaml(categories: list[str]) -> str:
    """``data.yaml`` for a dataset whose root holds ``images/`` and ``labels/`` (train = val here),
    written by a YAML dumper, so every name reads back as the string it is (``no``, ``1``)."""
    settings = {"path": ".", "train": "images", "val": "images", "names": dict(enumerate(categories))}
    return yaml.safe_dump(settings, sort_keys=False, allow_unicode=True, width=1000)
