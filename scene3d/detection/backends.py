"""Detector backends behind one small interface: the default CenterNet, and torchvision's detectors.

A backend builds a model for C categories, gives its training loss on a :class:`Batch` (it makes
its own targets from the batch's boxes), and detects: boxes (K, 4) xywh in input pixels, scores
(K,), 0-based labels (K,) per image. torchvision's detectors (the RSS 2017 paper's Faster R-CNN
and SSD, and their mobile versions) need the ``train`` extra with torchvision; they are built
with ``weights=None`` (nothing is downloaded) and can start from a user's weights file. They have
no ignore regions of their own: a batch's ignore regions are greyed out (set to the image's mean
colour) for them, so an object too hidden to count is neither taught as an object nor as
background.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from torch import nn

from scene3d.detection.centernet import CenterNet, decode, detection_loss, make_targets
from scene3d.detection.params import MODELS, TORCHVISION_MODELS
from scene3d.errors import InputError

Detections = list[tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True, eq=False)
class Batch:
    """Training images and their objects.

    Attributes:
        images: float (N, 3, H, W) in [0, 1].
        boxes, labels: per image, objects to detect: (K, 4) xywh in input pixels, (K,) 0-based.
        ignore_boxes, ignore_labels: per image, regions neither object nor background (M, 4), (M,).
    """

    images: torch.Tensor
    boxes: list[np.ndarray]
    labels: list[np.ndarray]
    ignore_boxes: list[np.ndarray]
    ignore_labels: list[np.ndarray]


class Backend(Protocol):
    def build(self, categories: int) -> nn.Module: ...

    def loss(self, model: nn.Module, batch: Batch) -> torch.Tensor: ...

    def detect(self, model: nn.Module, images: torch.Tensor) -> Detections: ...


@dataclass(frozen=True)
class CenterNetBackend:
    """The default: scene3d.detection.centernet's CenterNet of the given width, trained from
    scratch; with ``lite0``, CenterNet over the ImageNet-pretrained EfficientNet-Lite0 of
    scene3d.detection.lite0 (``width`` is then its head's)."""

    width: int = 32
    lite0: bool = False

    def build(self, categories: int) -> nn.Module:
        if self.lite0:
            from scene3d.detection.lite0 import Lite0CenterNet

            return Lite0CenterNet(categories, self.width)
        return CenterNet(categories, self.width)

    def loss(self, model: nn.Module, batch: Batch) -> torch.Tensor:
        outputs = model(batch.images)
        categories = outputs[0].shape[1]
        hw = tuple(batch.images.shape[2:])
        targets = [
            make_targets(b, lab, categories, hw, ib, il)
            for b, lab, ib, il in zip(
                batch.boxes, batch.labels, batch.ignore_boxes, batch.ignore_labels, strict=True
            )
        ]
        stacked = {
            key: torch.from_numpy(np.stack([getattr(t, key) for t in targets]))
            for key in ("heatmap", "indices", "size", "offset", "valid", "ignore")
        }
        return detection_loss(outputs, stacked)

    def detect(self, model: nn.Module, images: torch.Tensor) -> Detections:
        return decode(model(images))


def _torchvision():
    # torch imports triton (a GPU kernel compiler with its own LLVM) on the way to torchvision's
    # ops; beside Mesa's llvmpipe, loaded by the renderer, that import crashes the process. Triton
    # is never used on the CPU, so it is hidden: torch then takes it as not installed.
    sys.modules.setdefault("triton", None)
    try:
        import torchvision.models.detection as detection
    except (ImportError, RuntimeError) as error:
        raise InputError(
            "--model", f"torchvision's detectors need the train extra (pip install -e '.[train]'): {error}"
        ) from None
    return detection


def greyed_out(images: torch.Tensor, regions: list[np.ndarray]) -> torch.Tensor:
    """``images`` (N, 3, H, W) with each image's regions (M, 4) xywh set to its mean colour."""
    result = images.clone()
    for image, boxes in zip(result, regions, strict=True):
        mean = image.mean(dim=(1, 2), keepdim=True)
        for x, y, w, h in np.round(boxes).astype(int):
            image[:, max(y, 0) : y + h, max(x, 0) : x + w] = mean
    return result


@dataclass(frozen=True)
class TorchvisionBackend:
    """A torchvision detector by name, built with weights=None for C + 1 classes (0 = background);
    ``init_weights``: a state dict loaded where names and shapes match (the rest stays random)."""

    name: str
    init_weights: str | None = None

    def build(self, categories: int) -> nn.Module:
        model = getattr(_torchvision(), self.name)(
            weights=None, weights_backbone=None, num_classes=categories + 1
        )
        if self.init_weights:
            try:
                state = torch.load(self.init_weights, map_location="cpu", weights_only=True)
            except (OSError, RuntimeError) as error:
                raise InputError(
                    self.init_weights, f"not a torch weights file ({type(error).__name__})"
                ) from None
            own = model.state_dict()
            matching = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
            if not matching:
                raise InputError(self.init_weights, f"has no weights that fit {self.name}")
            model.load_state_dict(matching, strict=False)
        return model

    def loss(self, model: nn.Module, batch: Batch) -> torch.Tensor:
        targets = [
            {
                "boxes": torch.from_numpy(
                    np.column_stack([b[:, :2], b[:, :2] + b[:, 2:]]).astype(np.float32).reshape(-1, 4)
                ),
                "labels": torch.from_numpy(labels + 1),
            }
            for b, labels in zip(batch.boxes, batch.labels, strict=True)
        ]
        images = greyed_out(batch.images, batch.ignore_boxes)
        return sum(model(list(images), targets).values())

    def detect(self, model: nn.Module, images: torch.Tensor) -> Detections:
        found = []
        for output in model(list(images)):
            xyxy = output["boxes"].detach().numpy()
            boxes = (
                np.column_stack([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]]) if len(xyxy) else np.zeros((0, 4))
            )
            found.append((boxes, output["scores"].detach().numpy(), output["labels"].numpy() - 1))
        return found


def backend(model: str, width: int = 32, init_weights: str | Path | None = None) -> Backend:
    """The backend of a model name (see MODELS)."""
    if model in ("centernet", "centernet_lite0"):
        return CenterNetBackend(width, lite0=model == "centernet_lite0")
    if model in TORCHVISION_MODELS:
        return TorchvisionBackend(model, None if init_weights is None else str(init_weights))
    raise InputError("--model", f"unknown detector {model!r} (use {', '.join(MODELS)})")
