"""The detection settings, apart from the code that needs torch (the CLI reads them for its help).

AugmentParams is the training augmentation, TrainParams the training budget, optimiser and
detector; MODELS the detector names. Both records are read from YAML by scene3d.settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field

TORCHVISION_MODELS = (
    "fasterrcnn_mobilenet_v3_large_320_fpn",
    "fasterrcnn_mobilenet_v3_large_fpn",
    "fasterrcnn_resnet50_fpn",
    "ssdlite320_mobilenet_v3_large",
    "ssd300_vgg16",
)
MODELS = ("centernet", *TORCHVISION_MODELS)
"""Detector names ``scene3d train --model`` takes."""


@dataclass(frozen=True)
class AugmentParams:
    """The training augmentation (see the module docstring).

    Attributes:
        input_size: (width, height) of the training crops, pixels.
        scale: range of the random scale factor.
        flip: mirror half of the samples.
        object_centred: share of crops placed to hold a random object's centre.
        brightness, contrast, saturation: each varies by up to this factor either way.
        noise_sigma: Gaussian noise of up to this standard deviation (colours in [0, 1]).
        min_kept: an object cut to less than this share of its scaled area is an ignore region.
    """

    input_size: tuple[int, int] = (320, 240)
    scale: tuple[float, float] = (0.7, 1.4)
    flip: bool = True
    object_centred: float = 0.8
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    noise_sigma: float = 0.02
    min_kept: float = 0.3


@dataclass(frozen=True)
class TrainParams:
    """Training budget, optimiser, detector and augmentation.

    Attributes:
        iterations, batch: the budget, ``iterations`` batches of ``batch`` crops.
        lr, weight_decay: AdamW's, with a cosine decay of the learning rate to 0.
        seed: seeds every random draw (weights, batches, augmentation).
        model: a scene3d.detection.backends name; ``width`` is CenterNet's channel width.
        init_weights: a weights file a torchvision detector starts from.
        augment: the training augmentation, and with it the input size.
    """

    iterations: int = 2000
    batch: int = 8
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    model: str = "centernet"
    width: int = 32
    init_weights: str | None = None
    augment: AugmentParams = field(default_factory=AugmentParams)
