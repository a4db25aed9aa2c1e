"""Training detectors on COCO datasets, and their checkpoints.

A model is trained for ``iterations`` batches of ``batch`` augmented crops (see
scene3d.detection.data) with AdamW and a cosine decay; everything random comes from ``seed``,
so the same seed gives the same losses. A checkpoint (``model.pt``) holds the weights, the
category names and the training parameters; ``training.json`` beside it the loss of every
iteration, the time taken, and a fingerprint of what was trained on, so an experiment can
reuse a model already trained on the same data with the same settings.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import io
import json
import pickle
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from scene3d.detection.backends import Backend, Batch, backend
from scene3d.detection.data import (
    DetectionSet,
    concatenate,
    dataset_categories,
    load_coco,
    read_detection_set,
    training_batch,
)
from scene3d.detection.params import TrainParams
from scene3d.errors import InputError, excerpt
from scene3d.io.files import json_bytes
from scene3d.io.names import check_category
from scene3d.settings import from_mapping
from scene3d.store.atomic import write_bytes_atomic


def train(data: DetectionSet, params: TrainParams, progress: bool = False) -> tuple[nn.Module, list[float]]:
    """Train the params' detector on ``data``; return it and the loss of every iteration."""
    if not data.images:
        raise InputError("training set", "has no images")
    torch.manual_seed(params.seed)
    rng = np.random.default_rng(params.seed)
    torch.set_flush_denormal(True)  # denormals slowed training down over time on this CPU
    detector = backend(params.model, params.width, params.init_weights)
    model = detector.build(len(data.categories))
    trained = [p for p in model.parameters() if p.requires_grad]  # a frozen backbone stays as it is
    optimiser = torch.optim.AdamW(trained, lr=params.lr, weight_decay=params.weight_decay)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, params.iterations)
    losses = []
    model.train()

    def next_batch() -> Batch:
        return training_batch(data, rng.integers(len(data.images), size=params.batch), rng, params.augment)

    # the next batch is made in a thread while the model trains on this one (one producer, so
    # the batches and the random draws come in the same order as without it)
    try:
        with concurrent.futures.ThreadPoolExecutor(1) as producer:
            upcoming = producer.submit(next_batch)
            for iteration in tqdm(range(params.iterations), unit="batch", disable=not progress):
                batch = upcoming.result()
                if iteration + 1 < params.iterations:
                    upcoming = producer.submit(next_batch)
                losses.append(_step(detector, model, optimiser, batch))
                schedule.step()
    finally:  # the process's floating point is left as it was found (the default: denormals kept)
        torch.set_flush_denormal(False)
    return model, losses


def _step(detector: Backend, model: nn.Module, optimiser: torch.optim.Optimizer, batch: Batch) -> float:
    """One optimiser step on ``batch``; its loss."""
    loss = detector.loss(model, batch)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(loss.detach())


def save_model(model: nn.Module, categories: tuple[str, ...], params: TrainParams, path: Path) -> None:
    """A checkpoint: weights, categories and training parameters."""
    buffer = io.BytesIO()
    torch.save(
        {"state": model.state_dict(), "categories": list(categories), "params": asdict(params)}, buffer
    )
    write_bytes_atomic(Path(path), buffer.getvalue())


@dataclass(frozen=True, eq=False)
class TrainedModel:
    """A detector ready to detect: the network, its backend, the category names it knows and
    the resolution it works at (a factor of the images' own, AugmentParams.resolution)."""

    network: nn.Module
    backend: Backend
    categories: tuple[str, ...]
    resolution: float = 1.0


def load_model(path: Path) -> TrainedModel:
    """A checkpoint written by save_model; InputError if it is not one."""
    if Path(path).is_dir():
        raise InputError(path, "is a folder, not a model file (name the model.pt in it)")
    if not Path(path).exists():
        raise InputError(path, "no such model file")
    try:
        with warnings.catch_warnings():  # torch warns about what it cannot read, then raises
            warnings.simplefilter("ignore")
            saved = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(saved, dict) or not isinstance(saved.get("params"), dict):
            raise KeyError("params")
        params = from_mapping(TrainParams, {**saved["params"], "init_weights": None}, str(path))
        problem = params.augment.problem()  # not the batch's memory: that is training's concern
        if problem is not None:
            raise InputError(path, f"params.augment.{problem[0]}: {problem[1]}")
        categories = saved["categories"]
        distinct = isinstance(categories, list | tuple) and len(set(categories)) == len(categories)
        if not categories or not distinct:
            raise InputError(path, f"categories {excerpt(categories)} are not a list of distinct names")
        for category in categories:
            check_category(path, category)
        try:
            detector = backend(params.model, params.width, params.init_weights)
        except InputError as error:
            raise InputError(path, f"params: {error.reason}") from None
        model = detector.build(len(categories))
        model.load_state_dict(saved["state"])
    except (
        OSError,
        RuntimeError,
        KeyError,
        TypeError,
        IndexError,
        ValueError,
        AttributeError,
        EOFError,
        pickle.UnpicklingError,
    ) as error:
        raise InputError(path, f"is not a scene3d detector checkpoint ({type(error).__name__})") from None
    return TrainedModel(model.eval(), detector, tuple(saved["categories"]), params.augment.resolution)


def fingerprint(params: TrainParams, sources: list[str], folders: list[Path]) -> str:
    """A hash of what decides a trained model: the parameters, how its training set was made
    (``sources``), and the annotations and the bytes of every image of the ``folders`` it came
    from (so a set whose pixels changed under the same boxes trains again)."""
    digest = hashlib.sha256(json_bytes({"params": asdict(params), "sources": sources}))
    for folder in folders:
        annotations = Path(folder) / "coco.json"
        if annotations.is_file():
            text = annotations.read_bytes()
            digest.update(hashlib.sha256(text).digest())
            dataset = json.loads(text)
        else:  # a folder read another way (a BOP split): what pycocotools made of it
            dataset = load_coco(folder).dataset
            digest.update(hashlib.sha256(json_bytes(dataset)).digest())
        for image in dataset.get("images", []):
            path = Path(folder) / str(image.get("file_name", ""))
            if path.is_file():
                digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def reusable(out: Path, print_: str) -> bool:
    """Whether ``out`` holds a model trained with fingerprint ``print_`` (see ``fingerprint``)."""
    log = out / "training.json"
    if not (log.is_file() and (out / "model.pt").is_file()):
        return False
    try:
        return json.loads(log.read_text()).get("fingerprint") == print_
    except (OSError, ValueError):
        return False


def train_and_save(
    data: DetectionSet,
    out: Path,
    params: TrainParams,
    sources: list[str],
    progress: bool,
    print_: str | None = None,
) -> dict:
    """Train on ``data``; write ``out/model.pt`` and ``out/training.json`` (with the fingerprint
    ``print_`` if given); return the log."""
    start = time.perf_counter()
    model, losses = train(data, params, progress=progress)
    seconds = time.perf_counter() - start
    save_model(model, data.categories, params, out / "model.pt")
    log = {
        "train": sources,
        "images": len(data.images),
        "categories": list(data.categories),
        "params": asdict(params),
        "fingerprint": print_,
        "loss_first_10": float(np.mean(losses[:10])),
        "loss_last_10": float(np.mean(losses[-10:])),
        "losses": [round(v, 5) for v in losses],
        "seconds": round(seconds, 1),
        "seconds_per_iteration": round(seconds / params.iterations, 4),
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
