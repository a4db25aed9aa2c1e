"""The detection settings, apart from the code that needs torch (the CLI reads them for its help).

AugmentParams is the training augmentation, TrainParams the training budget, optimiser and
detector; MODELS the detector names. Both records are read from YAML by scene3d.settings.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from scene3d.errors import InputError

TORCHVISION_MODELS = (
    "fasterrcnn_mobilenet_v3_large_320_fpn",
    "fasterrcnn_mobilenet_v3_large_fpn",
    "fasterrcnn_resnet50_fpn",
    "ssdlite320_mobilenet_v3_large",
    "ssd300_vgg16",
)
MODELS = ("centernet", "centernet_lite0", *TORCHVISION_MODELS)
"""Detector names ``scene3d train --model`` takes."""

BATCH_RANGE = (1, 256)
"""Smallest and largest ``batch`` (crops per training batch)."""
INPUT_SIDE_RANGE = (32, 4096)
"""Smallest and largest side of ``input_size``, pixels."""
WIDTH_RANGE = (4, 512)
"""Smallest and largest CenterNet channel ``width``."""
ITERATIONS_RANGE = (1, 10**7)
"""Fewest and most training ``iterations``."""
MAX_LR = 10.0
"""Largest learning rate accepted (the default is 2e-3)."""
RESOLUTION_RANGE = (0.05, 4.0)
"""Smallest and largest ``augment.resolution`` (the detector's scale of the images' own)."""
MAX_BLUR_SIGMA = 50.0
"""Largest ``augment.blur_sigma``, output pixels."""
MAX_HUE = 180.0
"""Largest ``augment.hue``, degrees either way."""
MAX_SEED = 2**63 - 1
"""Largest training ``seed`` (torch's generator takes a 64-bit seed)."""
BATCH_MEMORY_SHARE = 16
"""A batch's float32 input tensor may take at most 1/BATCH_MEMORY_SHARE of the machine's memory
(the network's activations take many times more)."""


def machine_memory() -> int:
    """The machine's physical memory in bytes (0 where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 0


def _outside(value: int, bounds: tuple[int, int]) -> bool:
    return not bounds[0] <= value <= bounds[1]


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
        hue: the hue turns by up to this many degrees either way.
        blur_sigma: a Gaussian blur of up to this standard deviation (output pixels), drawn
            uniformly; 0 is no blur.
        resolution: the detector's working resolution as a factor of the images' own: training
            crops are drawn at ``resolution`` times the random scale, and images to detect in
            are resized by it (boxes are given back in the images' own pixels).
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
    hue: float = 0.0
    blur_sigma: float = 0.0
    resolution: float = 1.0

    def problem(self) -> tuple[str, str] | None:
        """The first setting out of bounds as (field, reason), or None (see INPUT_SIDE_RANGE)."""
        low, high = INPUT_SIDE_RANGE
        if any(_outside(side, INPUT_SIDE_RANGE) for side in self.input_size):
            width, height = self.input_size
            return "input_size", f"each side must be {low}-{high} pixels, got {width}x{height}"
        low, high = self.scale
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high <= 100):
            return "scale", f"must be [low, high] with 0 < low <= high <= 100, got {list(self.scale)}"
        low, high = RESOLUTION_RANGE
        if not low <= self.resolution <= high:  # nan is outside too
            return "resolution", f"must be {low:g}-{high:g}, got {self.resolution}"
        bounded = (("blur_sigma", self.blur_sigma, MAX_BLUR_SIGMA), ("hue", self.hue, MAX_HUE))
        for name, value, most in bounded:
            if not 0 <= value <= most:
                return name, f"must be 0-{most:g}, got {value}"
        return None


@dataclass(frozen=True)
class TrainParams:
    """Training budget, optimiser, detector and augmentation.

    Attributes:
        iterations, batch: the budget, ``iterations`` batches of ``batch`` crops.
        lr, weight_decay: AdamW's, with a cosine decay of the learning rate to 0.
        seed: seeds every random draw (weights, batches, augmentation).
        model: a scene3d.detection.backends name; ``width`` is CenterNet's channel width (the
            head's, for centernet_lite0).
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

    def problem(self) -> tuple[str, str] | None:
        """The first setting out of bounds as (field, reason), or None: the ranges above, a
        finite positive learning rate, and a batch whose input tensor fits the machine."""
        for name, value, bounds in (
            ("iterations", self.iterations, ITERATIONS_RANGE),
            ("batch", self.batch, BATCH_RANGE),
            ("width", self.width, WIDTH_RANGE),
        ):
            if _outside(value, bounds):
                return name, f"must be {bounds[0]}-{bounds[1]}, got {value}"
        if not 0 <= self.seed <= MAX_SEED:
            return "seed", f"must be 0-{MAX_SEED}, got {self.seed}"
        if not (math.isfinite(self.lr) and 0 < self.lr <= MAX_LR):
            return "lr", f"must be a number above 0 and at most {MAX_LR:g}, got {self.lr}"
        augment = self.augment.problem()
        if augment is not None:
            return f"augment.{augment[0]}", augment[1]
        width, height = self.augment.input_size
        tensor = self.batch * 3 * width * height * 4
        memory = machine_memory()
        if memory and tensor > memory // BATCH_MEMORY_SHARE:
            return "augment.input_size", (
                f"a batch of {self.batch} crops of {width}x{height} takes {tensor / 2**30:.1f} GiB as "
                f"float32, more than 1/{BATCH_MEMORY_SHARE} of this machine's {memory / 2**30:.0f} GiB; "
                "use a smaller batch or input size"
            )
        return None

    def validate(self, where: str, prefix: str = "") -> None:
        """InputError naming ``where`` and the key (``prefix`` + field) for a setting out of
        bounds (see problem)."""
        problem = self.problem()
        if problem is not None:
            raise InputError(where, f"{prefix}{problem[0]}: {problem[1]}")
