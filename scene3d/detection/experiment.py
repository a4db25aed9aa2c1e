"""The RSS 2017 paper's experiment protocols over COCO folders, several seeds, and their table.

An experiment (a YAML file, see :class:`Experiment`) names synthetic training sets, test sets,
and optionally a real training set and synthetic test sets. Every model gets the same training
parameters; each row is trained once per seed (the seed of its training and, through ``{seed}``
in a folder name, of its training set):

- synthetic -> test: each synthetic set alone, on every test set and split;
- synthetic + X% real -> test, for each X of ``real_percents``, and real X% alone;
- synthetic -> synthetic: each synthetic set's model on its own held-out synthetic test (the
  over-fitting check), where one is given.

Every row of the table gives, averaged over the seeds, AP at IoU 0.5 per category, their mean
(mAP@0.5, also per seed) and mAP@[.5:.95]. With ``difference: [A, B]`` the paired bootstrap
(scene3d.detection.evaluate) gives the 95% interval of mAP@0.5(A) - mAP@0.5(B) on the first
test set. A model whose folder already holds one trained with the same settings on the same
data (the fingerprint in its training.json) is reused, so an interrupted experiment resumes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from scene3d.detection.data import (
    DetectionSet,
    concatenate,
    dataset_categories,
    load_coco,
    read_detection_set,
    subset,
)
from scene3d.detection.evaluate import (
    Difference,
    Evaluation,
    ImageEvals,
    average_precision,
    image_evals,
    paired_bootstrap,
    predict,
    split_images,
)
from scene3d.detection.params import MAX_SEED, TrainParams
from scene3d.detection.train import fingerprint, load_model, reusable, train_and_save
from scene3d.errors import InputError, excerpt
from scene3d.io.files import json_bytes, read_settings
from scene3d.settings import from_mapping
from scene3d.store.atomic import write_bytes_atomic

SEED_FIELD = "{seed}"
"""Replaced by the seed in a training or synthetic test folder name."""
MAX_RESAMPLES = 100_000
"""Most ``bootstrap_resamples`` (10^12 had the command run for ever)."""


@dataclass(frozen=True)
class Experiment:
    """One experiment; folders are COCO dataset folders (relative to the YAML file's folder).

    Attributes:
        train_sets: synthetic training sets by name (e.g. "3D", "SP-BL-SF"); ``{seed}`` in a
            folder stands for each seed.
        tests: test sets by name (real images in the paper; any COCO folders).
        splits: image subsets of every test set, by shell patterns over the images' scene_id.
        real_train: real training images for the "+ X% real" rows, if any.
        real_percents: the X of those rows.
        real_with: the training sets that get "+ X% real" rows (default: all).
        synthetic_tests: per training-set name, its own held-out synthetic test set (``{seed}``
            allowed).
        seeds: every row is trained once per seed.
        seeds_of: training sets trained with other seeds than ``seeds`` (e.g. one seed for
            ablations); ``{seed}`` in their folders stands for these.
        training: the training parameters of every model (their seed is replaced by each seed).
        difference: (A, B): the bootstrap interval of mAP@0.5(A) - mAP@0.5(B) on the first test set.
        against: more training sets X compared with the difference's A the same way (A - X each,
            e.g. ablations), written to ``differences.json`` and the table.
        bootstrap_resamples, bootstrap_seed: how the test images are resampled.
    """

    train_sets: dict[str, Path]
    tests: dict[str, Path]
    splits: dict[str, tuple[str, ...]] = field(default_factory=dict)
    real_train: Path | None = None
    real_percents: tuple[float, ...] = (10.0, 100.0)
    real_with: tuple[str, ...] | None = None
    synthetic_tests: dict[str, Path] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    seeds_of: dict[str, tuple[int, ...]] = field(default_factory=dict)
    training: TrainParams = field(default_factory=TrainParams)
    difference: tuple[str, str] | None = None
    against: tuple[str, ...] = ()
    bootstrap_resamples: int = 1000
    bootstrap_seed: int = 0

    def validate(self, where: str) -> None:
        """InputError (naming ``where``) for names and values that do not fit together."""
        if not self.train_sets or not self.tests:
            raise InputError(where, "train_sets and tests each need at least one entry")
        for key, seeds in (("seeds", self.seeds), *((f"seeds_of.{n}", s) for n, s in self.seeds_of.items())):
            if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0 or max(seeds) > MAX_SEED:
                raise InputError(
                    where, f"{key}: expected distinct integers 0-{MAX_SEED}, got {excerpt(list(seeds))}"
                )
        self.training.validate(where, "training.")
        if not 1 <= self.bootstrap_resamples <= MAX_RESAMPLES:
            raise InputError(
                where, f"bootstrap_resamples must be 1-{MAX_RESAMPLES}, got {self.bootstrap_resamples}"
            )
        if any(not 0 < p <= 100 for p in self.real_percents):
            raise InputError(
                where, f"real_percents: each must be in (0, 100], got {list(self.real_percents)}"
            )
        for key, names in (
            ("synthetic_tests", list(self.synthetic_tests)),
            ("real_with", list(self.real_with or ())),
            ("difference", list(self.difference or ())),
            ("against", list(self.against)),
            ("seeds_of", list(self.seeds_of)),
        ):
            unknown = [n for n in names if n not in self.train_sets]
            if unknown:
                raise InputError(where, f"{key}: {', '.join(unknown)} is not among train_sets")
        if self.against and self.difference is None:
            raise InputError(where, "against: needs a difference: [A, B] whose A it compares with")
        if self.difference is not None and self.difference[0] == self.difference[1]:
            raise InputError(where, f"difference: compares {self.difference[0]} with itself")
        if self.difference is not None and self.difference[0] in self.against:
            raise InputError(where, f"against: {self.difference[0]} is the difference's A (itself)")


def read_experiment(path: Path) -> Experiment:
    """An Experiment from YAML (keys as the fields; relative folders from the file's folder)."""
    known = {f.name for f in dataclasses.fields(Experiment)}
    experiment = from_mapping(Experiment, read_settings(path, known, "experiment settings"), str(path))
    root = Path(path).parent

    def rooted(folders: dict[str, Path]) -> dict[str, Path]:
        return {name: root / folder for name, folder in folders.items()}

    experiment = dataclasses.replace(
        experiment,
        train_sets=rooted(experiment.train_sets),
        tests=rooted(experiment.tests),
        synthetic_tests=rooted(experiment.synthetic_tests),
        real_train=None if experiment.real_train is None else root / experiment.real_train,
    )
    experiment.validate(str(path))
    return experiment


def seeded(folder: Path, seed: int) -> Path:
    """``folder`` with ``{seed}`` replaced by ``seed``."""
    return Path(str(folder).replace(SEED_FIELD, str(seed)))


@dataclass(frozen=True)
class Row:
    """One trained model (a training set and seed) on one test set or split of it."""

    training: str
    seed: int
    test: str
    images: int
    evaluation: Evaluation


@dataclass(frozen=True, eq=False)
class _Model:
    """How to train one model: its row name, seed, and the data (read when needed)."""

    name: str
    seed: int
    folders: tuple[Path, ...]
    real_percent: float | None = None
    with_synthetic: bool = True


def _models(experiment: Experiment) -> list[_Model]:
    models = [
        _Model(name, seed, (seeded(folder, seed),))
        for name, folder in experiment.train_sets.items()
        for seed in experiment.seeds_of.get(name, experiment.seeds)
    ]
    if experiment.real_train is not None:
        combined = experiment.real_with if experiment.real_with is not None else tuple(experiment.train_sets)
        for percent in experiment.real_percents:
            for seed in experiment.seeds:
                models.append(_Model(f"real {percent:g}%", seed, (), percent, False))
                models.extend(
                    _Model(
                        f"{name} + real {percent:g}%",
                        seed,
                        (seeded(experiment.train_sets[name], seed),),
                        percent,
                    )
                    for name in combined
                )
    return models


def _training_data(model: _Model, experiment: Experiment, categories: tuple[str, ...]) -> DetectionSet:
    parts = [read_detection_set(folder, categories) for folder in model.folders]
    if model.real_percent is not None:
        real = read_detection_set(experiment.real_train, categories)
        parts.append(subset(real, model.real_percent, model.seed))
    return concatenate(parts)


def _folder_name(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def run_experiment(
    experiment: Experiment, out: Path, progress: bool = False
) -> tuple[list[Row], Difference | None]:
    """Run every protocol of ``experiment`` (see the module docstring); write ``out/results.json``,
    ``out/table.md``, ``out/difference.json`` (with ``difference``) and each model's folder
    ``out/models/<row>/seed_<s>/``. Returns the rows and the difference."""
    folders = [*experiment.tests.values()]
    folders += [
        seeded(f, s)
        for n, f in experiment.train_sets.items()
        for s in experiment.seeds_of.get(n, experiment.seeds)
    ]
    if experiment.real_train is not None:
        folders.append(experiment.real_train)
    categories = dataset_categories(folders)
    test_cocos = {name: load_coco(folder) for name, folder in experiment.tests.items()}
    rows: list[Row] = []
    first_test_evals: dict[str, list[ImageEvals]] = {}
    for model in _models(experiment):
        params = dataclasses.replace(experiment.training, seed=model.seed)
        sources = [str(f) for f in model.folders]
        if model.real_percent is not None:
            sources.append(f"{experiment.real_train} ({model.real_percent:g}%, subset seed {model.seed})")
        train_folders = [*model.folders, *([experiment.real_train] if model.real_percent is not None else [])]
        folder = out / "models" / _folder_name(model.name) / f"seed_{model.seed}"
        print_ = fingerprint(params, sources, train_folders)
        if not reusable(folder, print_):
            data = _training_data(model, experiment, categories)
            train_and_save(data, folder, params, sources, progress, print_)
        trained = load_model(folder / "model.pt")
        images = _count_images(train_folders, model)
        tests = list(experiment.tests.items())
        if model.name in experiment.synthetic_tests and model.real_percent is None:
            synthetic = seeded(experiment.synthetic_tests[model.name], model.seed)
            tests.append((f"{model.name} synthetic test", synthetic))
        for test_name, test_folder in tests:
            coco = test_cocos.get(test_name) or load_coco(test_folder)
            evals = image_evals(coco, predict(trained, test_folder, coco), trained.categories)
            write_bytes_atomic(
                folder / f"evaluation_{_folder_name(test_name)}.json", json_bytes(_evals_json(evals))
            )
            rows.append(Row(model.name, model.seed, test_name, images, average_precision(evals)))
            if test_name in experiment.tests:
                for split, patterns in experiment.splits.items():
                    ids = split_images(evals, patterns, f"split {split!r} of {test_folder}")
                    rows.append(
                        Row(
                            model.name,
                            model.seed,
                            f"{test_name} / {split}",
                            images,
                            average_precision(evals, ids),
                        )
                    )
            if test_name == next(iter(experiment.tests)):
                first_test_evals.setdefault(model.name, []).append(evals)
    differences = [
        paired_bootstrap(
            a,
            first_test_evals[a],
            b,
            first_test_evals[b],
            experiment.bootstrap_resamples,
            experiment.bootstrap_seed,
        )
        for a, b in _compared(experiment)
    ]
    difference = differences[0] if differences else None
    if difference is not None:
        write_bytes_atomic(out / "difference.json", json_bytes(asdict(difference)))
    if experiment.against:
        write_bytes_atomic(out / "differences.json", json_bytes([asdict(d) for d in differences]))
    write_bytes_atomic(out / "results.json", json_bytes([asdict(r) for r in rows]))
    table = table_markdown(rows) + "".join(difference_markdown(d) for d in differences)
    write_bytes_atomic(out / "table.md", table.encode())
    return rows, difference


def _compared(experiment: Experiment) -> list[tuple[str, str]]:
    """The (A, B) pairs the bootstrap compares: the difference, then A against each of ``against``."""
    if experiment.difference is None:
        return []
    a, b = experiment.difference
    return [(a, b), *((a, x) for x in experiment.against if x != b)]


def _count_images(folders: list[Path], model: _Model) -> int:
    counts = [len(load_coco(f).getImgIds()) for f in folders]
    if model.real_percent is None:
        return sum(counts)
    real = counts[-1]
    return sum(counts[:-1]) + max(1, int(np.ceil(real * model.real_percent / 100.0)))


def _evals_json(evals: ImageEvals) -> dict:
    """The per-image matches, for re-analysis without the model."""
    return {
        "categories": list(evals.categories),
        "image_ids": list(evals.image_ids),
        "matches": [
            {
                "category": k,
                "image_id": image_id,
                "scores": m.scores.tolist(),
                "matched": m.matched.astype(int).tolist(),
                "ignored": m.ignored.astype(int).tolist(),
                "gt_ignored": m.gt_ignored.astype(int).tolist(),
            }
            for (k, image_id), m in sorted(evals.matches.items())
        ],
    }


def table_markdown(rows: list[Row]) -> str:
    """The paper-style table: one row per (training set, test set), the mean over seeds of AP@0.5
    per category, mAP@0.5 (and each seed's), mAP@[.5:.95]."""
    names = sorted({n for r in rows for n in r.evaluation.per_category_ap50})
    groups: dict[tuple[str, str], list[Row]] = {}
    for row in rows:
        groups.setdefault((row.training, row.test), []).append(row)
    header = (
        "| training set | test set | images | seeds | "
        + " | ".join(names)
        + " | mAP@0.5 | mAP@0.5 per seed | mAP@[.5:.95] |"
    )
    lines = [header, "|" + "---|" * (len(names) + 7)]
    for (training, test), group in groups.items():
        per = " | ".join(
            _percent([r.evaluation.per_category_ap50.get(n, -1.0) for r in group]) for n in names
        )
        seeds = " / ".join(_percent([r.evaluation.ap50]) for r in group)
        ap50, ap = _percent([r.evaluation.ap50 for r in group]), _percent([r.evaluation.ap for r in group])
        lines.append(
            f"| {training} | {test} | {group[0].images} | {len(group)} | {per} | {ap50} | {seeds} | {ap} |"
        )
    return "\n".join(lines) + "\n"


def _percent(values: list[float]) -> str:
    """The mean of AP values in percent, or "-" where any is undefined (-1: no ground truth)."""
    return "-" if any(v < 0 for v in values) else f"{100 * float(np.mean(values)):.1f}"


def difference_markdown(difference: Difference | None) -> str:
    """The bootstrap's finding in one paragraph (empty without a difference)."""
    if difference is None:
        return ""
    d = difference
    seeds = ", ".join(f"{100 * v:+.1f}" for v in d.per_seed)
    return (
        f"\nmAP@0.5({d.a}) - mAP@0.5({d.b}) = {100 * d.observed:+.1f} points, 95% interval "
        f"[{100 * d.low:+.1f}, {100 * d.high:+.1f}] (paired bootstrap over test images, {d.resamples} "
        f"resamples); per seed {seeds}: {d.verdict}.\n"
    )
