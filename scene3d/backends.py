"""Detector backends behind one small interface: the default CenterNet, and torchvision's detectors.

A backend builds a model for C categories, gives its training loss on a batch, and detects:
boxes (K, 4) xywh in input pixels, scores (K,), 0-based labels (K,) per image. torchvision's
detectors (the RSS 2017 paper's Faster R-CNN and SSD, and their mobile versions) need the
``train`` extra with torchvision; they are built with ``weights=None`` (nothing is downloaded)
and can start from a user's weights file.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from torch import nn

from scene3d.detector import CenterNet, decode, detection_loss
from scene3d.errors import InputError

Detections = list[tuple[np.ndarray, np.ndarray, np.ndarray]]

TORCHVISION_MODELS = (
    "fasterrcnn_mobilenet_v3_large_320_fpn",
    "fasterrcnn_mobilenet_v3_large_fpn",
    "fasterrcnn_resnet50_fpn",
    "ssdlite320_mobilenet_v3_large",
    "ssd300_vgg16",
)
MODELS = ("centernet", *TORCHVISION_MODELS)
"""Detector names ``scene3d train --model`` takes."""


class Backend(Protocol):
    def build(self, categories: int) -> nn.Module: ...

    def loss(self, model: nn.Module, batch: dict) -> torch.Tensor: ...

    def detect(self, model: nn.Module, images: torch.Tensor) -> Detections: ...


@dataclass(frozen=True)
class CenterNetBackend:
    """The default: scene3d.detector's CenterNet of the given width."""

    width: int = 32

    def build(self, categories: int) -> nn.Module:
        return CenterNet(categories, self.width)

    def loss(self, model: nn.Module, batch: dict) -> torch.Tensor:
        return detection_loss(model(batch["images"]), batch)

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

    def loss(self, model: nn.Module, batch: dict) -> torch.Tensor:
        targets = [
            {
                "boxes": torch.from_numpy(
                    np.column_stack([b[:, :2], b[:, :2] + b[:, 2:]]).astype(np.float32)
                ),
                "labels": torch.from_numpy(labels + 1),
            }
            for b, labels in zip(batch["boxes"], batch["labels"], strict=True)
        ]
        return sum(model(list(batch["images"]), targets).values())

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
    if model == "centernet":
        return CenterNetBackend(width)
    if model in TORCHVISION_MODELS:
        return TorchvisionBackend(model, None if init_weights is None else str(init_weights))
    raise InputError("--model", f"unknown detector {model!r} (use {', '.join(MODELS)})")
