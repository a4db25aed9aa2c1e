"""Evaluating detectors: COCO bbox AP on full frames, on image subsets, and a paired bootstrap.

Detections come from whole test images at their own resolution. Metrics are pycocotools'
COCOeval (bbox, area "all", 100 detections per image): AP at IoU 0.5 and AP averaged over IoU
0.5:0.95, overall and per category, over the model's categories the test set has; crowd and
``ignore`` annotations are COCOeval's ignore regions.

COCOeval matches detections to ground truth image by image; :func:`image_evals` keeps those
matches, and :func:`average_precision` accumulates them over any list of images (repeats
allowed) exactly as COCOeval's ``accumulate`` and ``summarize`` do, so AP on the whole set is
COCOeval's to the last bit, and an image subset (a split) or a bootstrap resample costs no new
matching. :func:`paired_bootstrap` resamples test images to give a confidence interval on the
difference in AP@0.5 between two methods, each the mean over its seeds.
"""

from __future__ import annotations

import contextlib
import fnmatch
import io
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from scene3d.detection.data import image_files, load_coco
from scene3d.detection.train import TrainedModel, load_model
from scene3d.errors import InputError
from scene3d.io.files import json_bytes
from scene3d.io.images import read_rgb
from scene3d.store.atomic import write_bytes_atomic

RECALL_THRESHOLDS = np.linspace(0.0, 1.00, 101)
"""COCOeval's 101 recall points."""
IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)
"""COCOeval's IoU thresholds."""
MAX_DETECTIONS = 100


def detect(model: TrainedModel, rgb: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The model's detections in one uint8 (H, W, 3) RGB image, seen at the model's resolution:
    [(boxes (K, 4) xywh in the image's own pixels, scores (K,), 0-based labels (K,))]."""
    if model.resolution != 1.0:
        height, width = rgb.shape[:2]
        size = (max(1, round(width * model.resolution)), max(1, round(height * model.resolution)))
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    tensor = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / 255.0
    found = model.backend.detect(model.network, tensor)
    if model.resolution != 1.0:
        found = [(boxes / model.resolution, scores, labels) for boxes, scores, labels in found]
    return found


def predict(model: TrainedModel, folder: Path, coco: COCO | None = None) -> list[dict]:
    """COCO-format detections (image_id, category_id of the folder's coco.json, bbox, score) on
    every image of the folder at its own size; ``coco``: the folder's annotations when the
    caller has read them already (load_coco), so a BOP split is not read again."""
    coco = load_coco(folder) if coco is None else coco
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    detections = []
    files = image_files(coco, folder)  # every image there before any is read
    with torch.no_grad():
        for info in coco.loadImgs(sorted(coco.getImgIds())):
            ((boxes, scores, labels),) = detect(model, read_rgb(files[info["id"]]))
            for box, score, label in zip(boxes, scores, labels, strict=True):
                name = model.categories[int(label)]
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


@dataclass(frozen=True, eq=False)
class ImageMatch:
    """COCOeval's result for one (image, category): detection scores (D,), whether each is
    matched (T, D) or ignored (T, D) at each IoU threshold, and which ground truths are
    ignored (G,). D is at most MAX_DETECTIONS, in COCOeval's (score) order."""

    scores: np.ndarray
    matched: np.ndarray
    ignored: np.ndarray
    gt_ignored: np.ndarray


@dataclass(frozen=True, eq=False)
class ImageEvals:
    """One model's matches on one test set.

    Attributes:
        image_ids: the test set's image ids, sorted.
        categories: the evaluated category names, in the order of their COCO ids.
        matches: (category index, image id) -> ImageMatch, where the image has ground truth or
            detections of that category.
        scene_ids: image id -> the image's ``scene_id`` (None when the COCO file has none).
    """

    image_ids: tuple[int, ...]
    categories: tuple[str, ...]
    matches: dict[tuple[int, int], ImageMatch]
    scene_ids: dict[int, str | None]


def scored_category_ids(coco: COCO, categories: tuple[str, ...], where: str = "test set") -> dict[str, int]:
    """The COCO ids of the model's ``categories`` that the test set has, by name; InputError
    naming ``where`` if it has none of them, or no ground truth of them that counts (COCOeval
    ignores ``iscrowd`` annotations: BOP's objects under 10% visible, say)."""
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    names = [n for n in categories if n in by_name]
    if not names:
        raise InputError(where, f"has none of the model's categories ({', '.join(categories)})")
    wanted = {by_name[n] for n in names}
    if not any(
        a["category_id"] in wanted and not a.get("iscrowd") for a in coco.dataset.get("annotations", [])
    ):
        raise InputError(
            where,
            f"has no objects to score (no ground truth of {', '.join(names)} that is not crowd or ignored)",
        )
    return {n: by_name[n] for n in names}


def image_evals(coco: COCO, detections: list[dict], categories: tuple[str, ...]) -> ImageEvals:
    """COCOeval's per-image matches of ``detections`` against ``coco``, over the model's
    ``categories`` that the test set has (InputError as scored_category_ids says)."""
    by_name = scored_category_ids(coco, categories)
    names = list(by_name)
    cat_ids = sorted(by_name[n] for n in names)  # COCOeval sorts its categories by id
    ordered = tuple(next(n for n in names if by_name[n] == cat_id) for cat_id in cat_ids)
    image_ids = tuple(sorted(coco.getImgIds()))
    with contextlib.redirect_stdout(io.StringIO()):
        results = coco.loadRes([dict(d) for d in detections]) if detections else COCO()  # it adds fields
        evaluator = COCOeval(coco, results, "bbox")
        evaluator.params.catIds = cat_ids
        if not detections:
            evaluator.cocoDt.dataset = {"annotations": [], "images": [], "categories": []}
            evaluator.cocoDt.createIndex()
        evaluator.evaluate()
    areas = len(evaluator.params.areaRng)
    matches = {}
    for k in range(len(cat_ids)):
        for i, image_id in enumerate(evaluator.params.imgIds):
            entry = evaluator.evalImgs[k * areas * len(image_ids) + i]  # area range "all" comes first
            if entry is None:
                continue
            matches[(k, int(image_id))] = ImageMatch(
                np.asarray(entry["dtScores"], np.float64),
                np.asarray(entry["dtMatches"]) > 0,
                np.asarray(entry["dtIgnore"], bool),
                np.asarray(entry["gtIgnore"], bool),
            )
    scene_ids = {info["id"]: info.get("scene_id") for info in coco.loadImgs(list(image_ids))}
    return ImageEvals(image_ids, ordered, matches, scene_ids)


def _precision(evals: ImageEvals, category: int, image_ids: list[int], thresholds: slice) -> np.ndarray:
    """COCOeval's interpolated precision (T, R) of one category over ``image_ids`` (in that order);
    -1 everywhere when the images hold no ground truth that counts."""
    entries = [evals.matches[(category, i)] for i in image_ids if (category, i) in evals.matches]
    count = len(IOU_THRESHOLDS[thresholds])
    if not entries:
        return np.full((count, len(RECALL_THRESHOLDS)), -1.0)
    scores = np.concatenate([e.scores[:MAX_DETECTIONS] for e in entries])
    order = np.argsort(-scores, kind="mergesort")
    matched = np.concatenate([e.matched[thresholds, :MAX_DETECTIONS] for e in entries], axis=1)[:, order]
    ignored = np.concatenate([e.ignored[thresholds, :MAX_DETECTIONS] for e in entries], axis=1)[:, order]
    counted = sum(int(np.count_nonzero(~e.gt_ignored)) for e in entries)
    if counted == 0:
        return np.full((count, len(RECALL_THRESHOLDS)), -1.0)
    tp = np.cumsum(matched & ~ignored, axis=1).astype(np.float64)
    fp = np.cumsum(~matched & ~ignored, axis=1).astype(np.float64)
    recall = tp / counted
    precision = tp / (fp + tp + np.spacing(1))
    precision = np.maximum.accumulate(precision[:, ::-1], axis=1)[:, ::-1]  # the envelope from the right
    result = np.zeros((count, len(RECALL_THRESHOLDS)))
    for t in range(count):
        at = np.searchsorted(recall[t], RECALL_THRESHOLDS, side="left")
        inside = at < len(recall[t])
        result[t, inside] = precision[t, at[inside]]
    return result


def _mean_valid(values: np.ndarray) -> float:
    kept = values[values > -1]
    return float(np.mean(kept)) if kept.size else -1.0


def average_precision(
    evals: ImageEvals, image_ids: list[int] | None = None, ap50_only: bool = False
) -> Evaluation:
    """The Evaluation over ``image_ids`` (default: every test image; repeats count again), as
    COCOeval's accumulate and summarize compute it. With ``ap50_only`` the AP@[.5:.95] fields
    are left at -1 (faster, for resampling)."""
    ids = list(evals.image_ids if image_ids is None else image_ids)
    thresholds = slice(0, 1) if ap50_only else slice(None)
    precision = np.stack(
        [_precision(evals, k, ids, thresholds) for k in range(len(evals.categories))], axis=-1
    )  # (T, R, K), COCOeval's layout for one area range and detection limit
    per50 = {n: _mean_valid(precision[0, :, k]) for k, n in enumerate(evals.categories)}
    if ap50_only:
        return Evaluation(_mean_valid(precision[0]), -1.0, per50, dict.fromkeys(evals.categories, -1.0))
    per = {n: _mean_valid(precision[:, :, k]) for k, n in enumerate(evals.categories)}
    return Evaluation(_mean_valid(precision[0]), _mean_valid(precision), per50, per)


def evaluate(coco: COCO, detections: list[dict], categories: tuple[str, ...]) -> Evaluation:
    """COCO bbox metrics of ``detections`` against ``coco``, over the ``categories`` it has."""
    return average_precision(image_evals(coco, detections, categories))


def run_evaluation(model_path: Path, test_folder: Path, out: Path | None = None) -> Evaluation:
    """Evaluate a checkpoint on a COCO folder; write the detections and metrics to ``out`` if given."""
    model = load_model(model_path)
    coco = load_coco(test_folder)
    scored_category_ids(coco, model.categories, str(test_folder))  # refused before detecting
    detections = predict(model, test_folder, coco)
    evaluation = evaluate(coco, detections, model.categories)
    if out is not None:
        write_bytes_atomic(out / "detections.json", json_bytes(detections))
        write_bytes_atomic(out / "metrics.json", json_bytes(asdict(evaluation)))
    return evaluation


def split_images(evals: ImageEvals, patterns: tuple[str, ...], where: str) -> list[int]:
    """The test images whose ``scene_id`` matches any of the shell ``patterns``, sorted."""
    if any(scene_id is None for scene_id in evals.scene_ids.values()):
        raise InputError(where, "splits need a scene_id on every test image, and the test set lacks them")
    return [i for i in evals.image_ids if any(fnmatch.fnmatchcase(evals.scene_ids[i], p) for p in patterns)]


@dataclass(frozen=True)
class Difference:
    """AP@0.5 of method A minus method B (each the mean over its seeds) on one test set.

    Attributes:
        observed: the difference on the whole test set.
        low, high: the 2.5 and 97.5 percentiles of the difference over the bootstrap resamples.
        per_seed: the whole-set difference of seed i of A against seed i of B.
        resamples: how many resamples of the test images (with replacement) were drawn.
        verdict: "A better" or "B better" when the interval excludes 0 and every seed's
            difference has its sign, else "not established".
    """

    a: str
    b: str
    observed: float
    low: float
    high: float
    per_seed: tuple[float, ...]
    resamples: int
    verdict: str


def paired_bootstrap(
    a: str, a_evals: list[ImageEvals], b: str, b_evals: list[ImageEvals], resamples: int, seed: int
) -> Difference:
    """The Difference of methods ``a`` and ``b`` (one ImageEvals per seed each, on the same test
    images): each resample draws the test images with replacement, the same draw for every model."""
    image_ids = a_evals[0].image_ids
    if any(e.image_ids != image_ids for e in [*a_evals, *b_evals]):
        raise ValueError("the bootstrap needs every model evaluated on the same test images")

    def mean_ap50(evals: list[ImageEvals], ids: list[int] | None) -> float:
        return float(np.mean([average_precision(e, ids, ap50_only=True).ap50 for e in evals]))

    observed = mean_ap50(a_evals, None) - mean_ap50(b_evals, None)
    per_seed = tuple(
        average_precision(x, ap50_only=True).ap50 - average_precision(y, ap50_only=True).ap50
        for x, y in zip(a_evals, b_evals, strict=False)
    )
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(resamples):
        ids = [image_ids[i] for i in np.sort(rng.integers(len(image_ids), size=len(image_ids)))]
        draws.append(mean_ap50(a_evals, ids) - mean_ap50(b_evals, ids))
    low, high = (float(v) for v in np.percentile(draws, [2.5, 97.5]))
    verdict = "not established"
    if low > 0 and all(d > 0 for d in per_seed):
        verdict = f"{a} better"
    elif high < 0 and all(d < 0 for d in per_seed):
        verdict = f"{b} better"
    return Difference(a, b, observed, low, high, per_seed, resamples, verdict)
