"""``train``, ``evaluate`` and ``experiment``: detectors trained and scored on datasets."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scene3d.cli.options import (
    path_arg,
    seed_arg,
    size_arg,
    split_list,
)
from scene3d.detection.params import MAX_LR, MODELS, AugmentParams, TrainParams
from scene3d.errors import (
    InputError,
)
from scene3d.io.files import (
    check_apart,
    staged_dir,
)


def _add_train(commands) -> None:
    defaults = TrainParams()
    train = commands.add_parser(
        "train", help="train the default detector (CenterNet, plain torch) on COCO folders"
    )
    train.add_argument(
        "--train", required=True, help="comma-separated COCO dataset folders (their union is used)"
    )
    train.add_argument("--out", type=path_arg, required=True, help="run folder: model.pt and training.json")
    train.add_argument(
        "--iterations", type=int, default=defaults.iterations, help="batches to train on (1-10^7)"
    )
    train.add_argument("--batch", type=int, default=defaults.batch, help="images per batch (1-256)")
    train.add_argument(
        "--lr",
        type=float,
        default=defaults.lr,
        help=f"AdamW learning rate, at most {MAX_LR:g} (cosine decay)",
    )
    train.add_argument("--seed", type=seed_arg, default=defaults.seed, help="seed of all training randomness")
    train.add_argument(
        "--model",
        choices=MODELS,
        default=defaults.model,
        help="centernet (default, plain torch) or a torchvision detector (needs the train extra)",
    )
    train.add_argument(
        "--init-weights",
        help="a torch weights file a torchvision detector starts from, where names and shapes fit",
    )
    train.add_argument("--width", type=int, default=defaults.width, help="CenterNet's channel width (4-512)")
    train.add_argument(
        "--input-size",
        type=size_arg,
        default=defaults.augment.input_size,
        help="WxH of the training crops, 32-4096 per side (default %(default)s; evaluation: whole frames)",
    )
    train.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    evaluate = commands.add_parser(
        "evaluate", help="COCO mAP of a trained detector on a COCO or BOP test folder"
    )
    evaluate.add_argument(
        "--model", type=path_arg, required=True, help="a model.pt written by `scene3d train`"
    )
    evaluate.add_argument(
        "--test",
        type=path_arg,
        required=True,
        help="COCO dataset folder, or BOP dataset/split/scene folder, to evaluate on",
    )
    evaluate.add_argument("--out", type=path_arg, help="folder for detections.json and metrics.json")
    evaluate.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    experiment = commands.add_parser(
        "experiment",
        help="the paper's protocols (synthetic -> test, + X%% real, synthetic -> synthetic) and table",
    )
    experiment.add_argument(
        "--config", type=path_arg, required=True, help="experiment YAML (see docs/experiments.md)"
    )
    experiment.add_argument(
        "--out", type=path_arg, required=True, help="folder for the models, results.json, table.md"
    )
    experiment.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    experiment.add_argument(
        "--resume",
        action="store_true",
        help="go on in an existing output folder, reusing the models already trained with the same settings",
    )


_TRAIN_OPTIONS = {
    "iterations": "--iterations",
    "batch": "--batch",
    "lr": "--lr",
    "width": "--width",
    "seed": "--seed",
    "augment.input_size": "--input-size",
}
"""TrainParams fields by the train option that sets them."""


def _train(args: argparse.Namespace) -> int:
    from scene3d.detection.train import run_training  # torch: imported by the commands that train

    params = TrainParams(
        iterations=args.iterations,
        batch=args.batch,
        lr=args.lr,
        seed=args.seed,
        model=args.model,
        width=args.width,
        init_weights=args.init_weights,
        augment=AugmentParams(input_size=args.input_size),
    )
    problem = params.problem()  # the bounds YAML settings get too, before anything is allocated
    if problem is not None:
        raise InputError(_TRAIN_OPTIONS.get(problem[0], problem[0]), problem[1])
    folders = [Path(f) for f in split_list(args.train)]
    check_apart(
        args.out, [*folders, *([Path(args.init_weights)] if args.init_weights else [])], allow_inside=True
    )
    with staged_dir(args.out, args.overwrite) as staging:
        log = run_training(folders, staging, params, progress=sys.stderr.isatty())
    print(
        f"trained on {log['images']} images ({', '.join(log['categories'])}) in {log['seconds']} s: loss "
        f"{log['loss_first_10']:.3f} -> {log['loss_last_10']:.3f}; wrote {args.out / 'model.pt'}"
    )
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from scene3d.detection.evaluate import run_evaluation

    if args.out is None:
        evaluation = run_evaluation(args.model, args.test)
    else:
        check_apart(args.out, [args.model, args.test], allow_inside=True)
        with staged_dir(args.out, args.overwrite) as staging:
            evaluation = run_evaluation(args.model, args.test, staging)
    per = ", ".join(f"{name} {ap:.3f}" for name, ap in evaluation.per_category_ap50.items())
    print(f"{args.test}: mAP@0.5 {evaluation.ap50:.3f}, mAP@[.5:.95] {evaluation.ap:.3f} (AP@0.5: {per})")
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from scene3d.detection.experiment import read_experiment, run_experiment

    experiment = read_experiment(args.config)
    check_apart(
        args.out,
        [
            args.config,
            *experiment.train_sets.values(),
            *experiment.tests.values(),
            *experiment.synthetic_tests.values(),
            *([experiment.real_train] if experiment.real_train is not None else []),
        ],
        allow_inside=True,
    )
    if args.resume:
        if not args.out.is_dir():
            raise InputError(args.out, "no such folder, so there is no experiment to resume")
        run_experiment(experiment, args.out, progress=sys.stderr.isatty())
    else:
        with staged_dir(args.out, args.overwrite) as staging:
            run_experiment(experiment, staging, progress=sys.stderr.isatty())
    print((args.out / "table.md").read_text(), end="")  # the table and every compared pair
    print(f"wrote {args.out / 'table.md'} and {args.out / 'results.json'}")
    return 0


def add_commands(commands) -> None:
    """This group's commands, on the subparsers ``commands``."""
    _add_train(commands)


HANDLERS = {
    "train": _train,
    "evaluate": _evaluate,
    "experiment": _experiment,
}
"""Command name -> the function running it (returns the exit status)."""
