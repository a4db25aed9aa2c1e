"""A small anchor-free detector in plain torch: the CPU default for scene3d's experiments.

CenterNet-style (Zhou et al., "Objects as Points", 2019): a fully convolutional network
predicts, at a quarter of the input resolution, one heatmap per category whose peaks are
box centres, plus each centre's box size and sub-cell offset. About 1M parameters.

Conventions: images are float tensors (N, 3, H, W) in [0, 1] of any size (training crops or
whole frames); boxes are (x, y, w, h) in input pixels, COCO style; the output grid cell (i, j)
covers input pixels 4j..4j+3, 4i..4i+3. Ignore regions (crowd boxes, objects too hidden to
count) are left out of the heatmap loss: no peak there, and no penalty for finding one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional

STRIDE = 4
"""Input pixels per output cell."""


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _Residual(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            _conv(channels, channels), nn.Conv2d(channels, channels, 3, padding=1, bias=False)
        )
        self.norm = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return functional.relu(x + self.norm(self.body(x)))


def prediction_head(channels: int, outputs: int, bias: float = 0.0) -> nn.Sequential:
    """3x3 conv, ReLU, 1x1 conv to ``outputs`` maps whose bias starts at ``bias``."""
    head = nn.Sequential(
        nn.Conv2d(channels, channels, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(channels, outputs, 1)
    )
    nn.init.constant_(head[-1].bias, bias)
    return head


class CenterNet(nn.Module):
    """The detector: ``forward`` returns (heatmap logits (N, C, H/4, W/4), size (N, 2, ...),
    offset (N, 2, ...)); size and offset are in output cells."""

    def __init__(self, categories: int, width: int = 32) -> None:
        super().__init__()
        w = width
        self.stem = nn.Sequential(_conv(3, w // 2, 2), _conv(w // 2, w, 2), _Residual(w))  # stride 4
        self.down8 = nn.Sequential(_conv(w, 2 * w, 2), _Residual(2 * w))
        self.down16 = nn.Sequential(_conv(2 * w, 4 * w, 2), _Residual(4 * w), _Residual(4 * w))
        self.up8 = _conv(4 * w + 2 * w, 2 * w)
        self.up4 = _conv(2 * w + w, 2 * w)
        # sigmoid(-2.19) = 0.1, as CenterNet starts
        self.heatmap = prediction_head(2 * w, categories, bias=-2.19)
        self.size = prediction_head(2 * w, 2)
        self.offset = prediction_head(2 * w, 2)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        c4 = self.stem(images)
        c8 = self.down8(c4)
        c16 = self.down16(c8)
        p8 = self.up8(torch.cat([functional.interpolate(c16, size=c8.shape[2:]), c8], dim=1))
        p4 = self.up4(torch.cat([functional.interpolate(p8, size=c4.shape[2:]), c4], dim=1))
        return self.heatmap(p4), self.size(p4), self.offset(p4)


def gaussian_radius(height: float, width: float, min_overlap: float = 0.7) -> float:
    """CenterNet's radius (cells) within which a shifted box still overlaps the true one by
    ``min_overlap``."""
    a1, b1 = 1.0, height + width
    c1 = width * height * (1 - min_overlap) / (1 + min_overlap)
    r1 = (b1 + np.sqrt(b1**2 - 4 * a1 * c1)) / 2
    a2, b2 = 4.0, 2 * (height + width)
    c2 = (1 - min_overlap) * width * height
    r2 = (b2 + np.sqrt(b2**2 - 4 * a2 * c2)) / 2
    a3, b3 = 4 * min_overlap, -2 * min_overlap * (height + width)
    c3 = (min_overlap - 1) * width * height
    r3 = (b3 + np.sqrt(b3**2 - 4 * a3 * c3)) / 2
    return float(min(r1, r2, r3))


@dataclass(frozen=True)
class Targets:
    """Training targets of one image at output resolution (h, w) for C categories, K boxes at most.

    heatmap: (C, h, w) float32 Gaussian peaks; indices: (K,) int64 flat cell of each centre;
    size, offset: (K, 2) float32 in cells; valid: (K,) float32, 1 for a real box;
    ignore: (C, h, w) float32, 1 on the cells an ignore region of that category covers.
    """

    heatmap: np.ndarray
    indices: np.ndarray
    size: np.ndarray
    offset: np.ndarray
    valid: np.ndarray
    ignore: np.ndarray


def make_targets(
    boxes_xywh: np.ndarray,
    labels: np.ndarray,
    categories: int,
    input_hw: tuple[int, int],
    ignore_xywh: np.ndarray | None = None,
    ignore_labels: np.ndarray | None = None,
    max_boxes: int = 64,
) -> Targets:
    """Targets for boxes (N, 4) in input pixels with 0-based labels (N,), and ignore regions
    (M, 4) with their labels (M,)."""
    h, w = -(-input_hw[0] // STRIDE), -(-input_hw[1] // STRIDE)
    ignore = np.zeros((categories, h, w), np.float32)
    if ignore_xywh is not None:
        for (x, y, bw, bh), label in zip(ignore_xywh, ignore_labels, strict=True):
            c0, r0 = max(0, int(np.floor(x / STRIDE))), max(0, int(np.floor(y / STRIDE)))
            c1, r1 = int(np.ceil((x + bw) / STRIDE)), int(np.ceil((y + bh) / STRIDE))
            ignore[label, r0:r1, c0:c1] = 1.0
    heatmap = np.zeros((categories, h, w), np.float32)
    indices = np.zeros(max_boxes, np.int64)
    size = np.zeros((max_boxes, 2), np.float32)
    offset = np.zeros((max_boxes, 2), np.float32)
    valid = np.zeros(max_boxes, np.float32)
    rows, cols = np.mgrid[0:h, 0:w]
    for k, ((x, y, bw, bh), label) in enumerate(zip(boxes_xywh[:max_boxes], labels[:max_boxes], strict=True)):
        cw, ch = bw / STRIDE, bh / STRIDE
        if cw <= 0 or ch <= 0:
            continue
        centre = np.array([(x + bw / 2) / STRIDE, (y + bh / 2) / STRIDE])
        cell = np.clip(np.floor(centre).astype(int), 0, [w - 1, h - 1])
        sigma = (2 * max(0, int(gaussian_radius(ch, cw))) + 1) / 6
        peak = np.exp(-((cols - cell[0]) ** 2 + (rows - cell[1]) ** 2) / (2 * sigma**2))
        heatmap[label] = np.maximum(heatmap[label], peak)
        indices[k] = cell[1] * w + cell[0]
        size[k] = (cw, ch)
        offset[k] = centre - cell
        valid[k] = 1.0
    return Targets(
        heatmap, indices, size, offset, valid, np.where(heatmap > 0, 0.0, ignore).astype(np.float32)
    )


def focal_loss(
    logits: torch.Tensor, target: torch.Tensor, ignore: torch.Tensor | None = None
) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss (alpha 2, beta 4), per positive location; cells
    where ``ignore`` is 1 add nothing."""
    prob = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    positive = target.eq(1).float()
    positive_loss = -torch.log(prob) * (1 - prob) ** 2 * positive
    negative_loss = -torch.log(1 - prob) * prob**2 * (1 - target) ** 4 * (1 - positive)
    if ignore is not None:
        negative_loss = negative_loss * (1 - ignore)
    return (positive_loss.sum() + negative_loss.sum()) / positive.sum().clamp(min=1.0)


def _gather(map_: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Values (N, K, 2) of a (N, 2, h, w) map at flat cell ``indices`` (N, K)."""
    flat = map_.flatten(2).transpose(1, 2)
    return flat.gather(1, indices.unsqueeze(-1).expand(-1, -1, flat.shape[-1]))


def detection_loss(
    outputs: tuple[torch.Tensor, torch.Tensor, torch.Tensor], batch: dict[str, torch.Tensor]
) -> torch.Tensor:
    """Heatmap focal loss + 0.1 x size L1 + offset L1, averaged over real boxes."""
    heat, size, offset = outputs
    valid = batch["valid"].unsqueeze(-1)
    boxes = valid.sum().clamp(min=1.0)
    size_loss = (torch.abs(_gather(size, batch["indices"]) - batch["size"]) * valid).sum() / boxes
    offset_loss = (torch.abs(_gather(offset, batch["indices"]) - batch["offset"]) * valid).sum() / boxes
    return focal_loss(heat, batch["heatmap"], batch.get("ignore")) + 0.1 * size_loss + offset_loss


def decode(
    outputs: tuple[torch.Tensor, torch.Tensor, torch.Tensor], top_k: int = 100
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per image: boxes (K, 4) xywh in input pixels, scores (K,), 0-based labels (K,)."""
    heat, size, offset = outputs
    prob = torch.sigmoid(heat)
    peaks = prob * (functional.max_pool2d(prob, 3, stride=1, padding=1) == prob).float()
    n, categories, h, w = peaks.shape
    scores, flat = peaks.flatten(1).topk(min(top_k, categories * h * w))
    labels, cells = flat // (h * w), flat % (h * w)
    found = []
    for i in range(n):
        wh = _gather(size[i : i + 1], cells[i : i + 1])[0]
        off = _gather(offset[i : i + 1], cells[i : i + 1])[0]
        cx = (cells[i] % w).float() + off[:, 0]
        cy = (cells[i] // w).float() + off[:, 1]
        boxes = torch.stack([cx - wh[:, 0] / 2, cy - wh[:, 1] / 2, wh[:, 0], wh[:, 1]], dim=1) * STRIDE
        found.append((boxes.detach().numpy(), scores[i].detach().numpy(), labels[i].numpy()))
    return found
