"""Training and evaluating detectors on COCO datasets: the data side of the paper's experiments.

Datasets are COCO folders (``coco.json`` beside the images it names), scene3d's or a
user's. Categories are matched by name: a model trained on some categories is evaluated
on the test set's annotations of those categories. Evaluation is pycocotools' COCOeval
(bbox): AP at IoU 0.5 and AP averaged over IoU 0.5:0.95, overall and per category.
"""

from __future__ import annotations

import contextlib
import io
import json
import pickle
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval
from torch import nn
from tqdm import tqdm

from scene3d.backends import Backend, backend
from scene3d.detector import make_targets
from scene3d.errors import InputError
from scene3d.io.files import json_bytes, write_bytes_atomic
from scene3d.io.images import read_rgb

INPUT_HW = (240, 320)
"""Images are resized to this (height, width) for training and inference."""


def load_coco(folder: Path) -> COCO:
    """pycocotools' COCO of ``folder/coco.json`` (quietly); InputError if it is missing or broken."""
    path = Path(folder) / "coco.json"
    if not path.is_file():
        raise InputError(folder, "has no coco.json (not a COCO dataset folder)")
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return COCO(str(path))
    except (ValueError, KeyError, json.JSONDecodeError) as error:
        raise InputError(path, f"is not a COCO annotation file ({error})") from None


@dataclass(frozen=True, eq=False)
class DetectionSet:
    """Images resized to INPUT_HW (N, H, W, 3) uint8 and their boxes in that frame.

    boxes[i]: (K, 4) xywh; labels[i]: (K,) indices into ``categories``; annotations with
    ``iscrowd`` or ``ignore`` are left out.
    """

    images: np.ndarray
    boxes: list[np.ndarray]
    labels: list[np.ndarray]
    categories: tuple[str, ...]


def read_detection_set(folder: Path, categories: tuple[str, ...]) -> DetectionSet:
    """The images of a COCO folder and their boxes of ``categories`` (others are left out)."""
    coco = load_coco(folder)
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    index = {by_name[name]: i for i, name in enumerate(categories) if name in by_name}
    images, boxes, labels = [], [], []
    for image in coco.loadImgs(sorted(coco.getImgIds())):
        rgb = read_rgb(Path(folder) / image["file_name"])
        sy, sx = INPUT_HW[0] / rgb.shape[0], INPUT_HW[1] / rgb.shape[1]
        images.append(cv2.resize(rgb, INPUT_HW[::-1], interpolation=cv2.INTER_AREA))
        kept = [
            a
            for a in coco.loadAnns(coco.getAnnIds(imgIds=image["id"]))
            if a["category_id"] in index and not a.get("iscrowd") and not a.get("ignore")
        ]
        scale = np.array([sx, sy, sx, sy])
        boxes.append(np.array([a["bbox"] for a in kept], np.float64).reshape(-1, 4) * scale)
        labels.append(np.array([index[a["category_id"]] for a in kept], np.int64))
    return DetectionSet(np.stack(images), boxes, labels, categories)


def dataset_categories(folders: list[Path]) -> tuple[str, ...]:
    """The sorted union of the category names of COCO folders."""
    names: set[str] = set()
    for folder in folders:
        coco = load_coco(folder)
        names.update(c["name"] for c in coco.loadCats(coco.getCatIds()))
    return tuple(sorted(names))


@dataclass(frozen=True)
class TrainParams:
    """Training budget and optimiser: ``iterations`` batches of ``batch`` images, AdamW at ``lr``
    with a cosine decay, horizontal flips with probability 0.5, ``seed`` for all randomness.
    ``model`` is a scene3d.backends name (``width`` is CenterNet's; ``init_weights`` a weights
    file a torchvision detector starts from)."""

    iterations: int = 2000
    batch: int = 8
    lr: float = 2e-3
    seed: int = 0
    width: int = 32
    model: str = "centernet"
    init_weights: str | None = None

    def backend(self) -> Backend:
        return backend(self.model, self.width, self.init_weights)


def _batch(data: DetectionSet, picks: np.ndarray, flips: np.ndarray) -> dict:
    """Images (N, 3, H, W) in [0, 1], their boxes and labels, and CenterNet's targets."""
    images, boxes_list, fields = [], [], {"heatmap": [], "indices": [], "size": [], "offset": [], "valid": []}
    for pick, flip in zip(picks, flips, strict=True):
        image, boxes = data.images[pick], data.boxes[pick].copy()
        if flip:
            image = image[:, ::-1]
            boxes[:, 0] = INPUT_HW[1] - boxes[:, 0] - boxes[:, 2]
        images.append(image)
        boxes_list.append(boxes)
        targets = make_targets(boxes, data.labels[pick], len(data.categories), INPUT_HW)
        for key in fields:
            fields[key].append(getattr(targets, key))
    batch: dict = {key: torch.from_numpy(np.stack(values)) for key, values in fields.items()}
    batch["boxes"], batch["labels"] = boxes_list, [data.labels[p] for p in picks]
    batch["images"] = (
        torch.from_numpy(np.ascontiguousarray(np.stack(images))).permute(0, 3, 1, 2).float() / 255.0
    )
    return batch


def train(data: DetectionSet, params: TrainParams, progress: bool = False) -> tuple[nn.Module, list[float]]:
    """Train the params' detector on ``data``; return it and the loss of every iteration."""
    torch.manual_seed(params.seed)
    rng = np.random.default_rng(params.seed)
    torch.set_flush_denormal(True)  # denormals slowed training down over time on this CPU
    detector = params.backend()
    model = detector.build(len(data.categories))
    optimiser = torch.optim.AdamW(model.parameters(), lr=params.lr, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, params.iterations)
    losses = []
    model.train()
    for _ in tqdm(range(params.iterations), unit="batch", disable=not progress):
        batch = _batch(
            data, rng.integers(len(data.images), size=params.batch), rng.random(params.batch) < 0.5
        )
        loss = detector.loss(model, batch)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append(float(loss.detach()))
    return model, losses


def save_model(model: nn.Module, categories: tuple[str, ...], params: TrainParams, path: Path) -> None:
    """A checkpoint: weights, categories and training parameters."""
    buffer = io.BytesIO()
    torch.save(
        {"state": model.state_dict(), "categories": list(categories), "params": asdict(params)}, buffer
    )
    write_bytes_atomic(Path(path), buffer.getvalue())


@dataclass(frozen=True, eq=False)
class TrainedModel:
    """A detector ready to detect: the network, its backend and the category names it knows."""

    network: nn.Module
    backend: Backend
    categories: tuple[str, ...]


def load_model(path: Path) -> TrainedModel:
    """A checkpoint written by save_model; InputError if it is not one."""
    try:
        with warnings.catch_warnings():  # torch warns about what it cannot read, then raises
            warnings.simplefilter("ignore")
            saved = torch.load(Path(path), map_location="cpu", weights_only=True)
        params = TrainParams(**{**saved["params"], "init_weights": None})
        detector = params.backend()
        model = detector.build(len(saved["categories"]))
        model.load_state_dict(saved["state"])
    except (OSError, RuntimeError, KeyError, TypeError, EOFError, pickle.UnpicklingError) as error:
        raise InputError(path, f"is not a scene3d detector checkpoint ({type(error).__name__})") from None
    return TrainedModel(model.eval(), detector, tuple(saved["categories"]))


def predict(model: TrainedModel, folder: Path, batch: int = 8) -> list[dict]:
    """COCO-format detections (image_id, category_id of the folder's coco.json, bbox, score)."""
    categories = model.categories
    coco = load_coco(folder)
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    detections = []
    infos = coco.loadImgs(sorted(coco.getImgIds()))
    with torch.no_grad():
        for start in range(0, len(infos), batch):
            chunk = infos[start : start + batch]
            originals = [read_rgb(Path(folder) / info["file_name"]) for info in chunk]
            resized = np.stack(
                [cv2.resize(rgb, INPUT_HW[::-1], interpolation=cv2.INTER_AREA) for rgb in originals]
            )
            tensor = torch.from_numpy(resized).permute(0, 3, 1, 2).float() / 255.0
            for info, rgb, (boxes, scores, labels) in zip(
                chunk, originals, model.backend.detect(model.network, tensor), strict=True
            ):
                scale = np.array([rgb.shape[1] / INPUT_HW[1], rgb.shape[0] / INPUT_HW[0]] * 2)
                for box, score, label in zip(boxes * scale, scores, labels, strict=True):
                    name = categories[int(label)]
                    if name in by_name and score > 0.01:
                        detections.append(
                            {
                                "image_id": info["id"],
                                "category_id": by_name[name],
                                "bbox": [round(float(v), 2) for v in box],
                                "score": round(float(score), 5),
                            }
                        )
    return detections


@dataclass(frozen=True)
class Evaluation:
    """COCO bbox metrics: overall and per category name, AP at IoU 0.5 and AP at 0.5:0.95
    (-1 where a category has no ground truth)."""

    ap50: float
    ap: float
    per_category_ap50: dict[str, float]
    per_category_ap: dict[str, float]


def evaluate(coco: COCO, detections: list[dict], categories: tuple[str, ...]) -> Evaluation:
    """COCOeval (bbox) of ``detections`` against ``coco``, over the ``categories`` it has."""
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    names = [n for n in categories if n in by_name]
    if not names:
        raise InputError("test set", f"has none of the model's categories ({', '.join(categories)})")
    with contextlib.redirect_stdout(io.StringIO()):
        results = coco.loadRes([dict(d) for d in detections]) if detections else COCO()  # it adds fields
        evaluator = COCOeval(coco, results, "bbox")
        evaluator.params.catIds = [by_name[n] for n in names]
        if detections:
            evaluator.evaluate()
            evaluator.accumulate()
            evaluator.summarize()
    if not detections:
        return Evaluation(0.0, 0.0, dict.fromkeys(names, 0.0), dict.fromkeys(names, 0.0))
    precision = evaluator.eval["precision"]  # (iou thresholds, recall, categories, areas, max dets)

    def mean_ap(values: np.ndarray) -> float:
        kept = values[values > -1]
        return float(kept.mean()) if kept.size else -1.0

    per50 = {n: mean_ap(precision[0, :, k, 0, -1]) for k, n in enumerate(names)}
    per = {n: mean_ap(precision[:, :, k, 0, -1]) for k, n in enumerate(names)}
    return Evaluation(float(evaluator.stats[1]), float(evaluator.stats[0]), per50, per)


def concatenate(sets: list[DetectionSet]) -> DetectionSet:
    """One DetectionSet of several with the same categories."""
    return DetectionSet(
        np.concatenate([s.images for s in sets]),
        [b for s in sets for b in s.boxes],
        [lab for s in sets for lab in s.labels],
        sets[0].categories,
    )


def subset(data: DetectionSet, percent: float, seed: int) -> DetectionSet:
    """``percent``% of the images (at least one), drawn without replacement with ``seed``."""
    count = max(1, int(np.ceil(len(data.images) * percent / 100.0)))
    picks = np.sort(np.random.default_rng(seed).permutation(len(data.images))[:count])
    return DetectionSet(
        data.images[picks], [data.boxes[i] for i in picks], [data.labels[i] for i in picks], data.categories
    )


def train_and_save(
    data: DetectionSet, out: Path, params: TrainParams, sources: list[str], progress: bool
) -> dict:
    """Train on ``data``; write ``out/model.pt`` and ``out/training.json``; return the log."""
    start = time.perf_counter()
    model, losses = train(data, params, progress=progress)
    seconds = time.perf_counter() - start
    save_model(model, data.categories, params, out / "model.pt")
    log = {
        "train": sources,
        "images": len(data.images),
        "categories": list(data.categories),
        "params": asdict(params),
        "loss_first_10": float(np.mean(losses[:10])),
        "loss_last_10": float(np.mean(losses[-10:])),
        "losses": [round(v, 5) for v in losses],
        "seconds": round(seconds, 1),
    }
    write_bytes_atomic(out / "training.json", json_bytes(log))
    return log


def run_training(
    train_folders: list[Path], out: Path, params: TrainParams, progress: bool | None = None
) -> dict:
    """Train on the union of COCO folders; write ``out/model.pt`` and ``out/training.json``."""
    categories = dataset_categories(train_folders)
    data = concatenate([read_detection_set(folder, categories) for folder in train_folders])
    return train_and_save(data, out, params, [str(f) for f in train_folders], bool(progress))


def run_evaluation(model_path: Path, test_folder: Path, out: Path | None = None) -> Evaluation:
    """Evaluate a checkpoint on a COCO folder; write the detections and metrics to ``out`` if given."""
    model = load_model(model_path)
    detections = predict(model, test_folder)
    evaluation = evaluate(load_coco(test_folder), detections, model.categories)
    if out is not None:
        write_bytes_atomic(out / "detections.json", json_bytes(detections))
        write_bytes_atomic(out / "metrics.json", json_bytes(asdict(evaluation)))
    return evaluation
