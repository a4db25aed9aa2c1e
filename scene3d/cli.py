"""Command line: a thin layer over the Python API. Input problems print one line and exit 2.

SIGINT, SIGTERM and SIGHUP stop a command the same way: every cleanup runs (staging
folders are removed, workers are stopped), one line says so, and the exit status is
128 + the signal (130, 143, 129).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import enum
import json
import math
import os
import signal
import sys
import threading
import typing
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import NoReturn

import numpy as np

from scene3d import __version__
from scene3d.baseline.compare import ComparisonPlan, compare
from scene3d.baseline.paste import PAPER_VARIANTS, Variant, parse_variant
from scene3d.detection.params import MAX_LR, MODELS, AugmentParams, TrainParams
from scene3d.errors import (
    STOP_SIGNALS,
    InputError,
    Interrupted,
    JobError,
    Scene3dError,
    UnwritableError,
    excerpt,
    one_line,
)
from scene3d.io import catalog, nyu_labeled
from scene3d.io.analyses import analysed_scene
from scene3d.io.bop_models import import_bop_models, parse_ids
from scene3d.io.fetch import NYU_LABELED_URL, download
from scene3d.io.files import (
    check_apart,
    check_output_dir,
    json_bytes,
    numbered_output,
    staged_dir,
    write_member,
)
from scene3d.io.images import encode_png
from scene3d.io.names import is_name
from scene3d.io.nyu_raw import read_nyu_raw
from scene3d.io.objects import UNITS_M, UP_AXES, import_crop, import_mesh, import_notes, import_views
from scene3d.io.sunrgbd import frame_folders, frame_scene_id, read_sunrgbd_frame
from scene3d.io.tum import TUM_INTRINSICS, read_tum_pair, read_tum_sequence
from scene3d.jobs.engines import ENGINES
from scene3d.jobs.generate import (
    MAX_IMAGES,
    MAX_WORKERS,
    Execution,
    JobConfig,
    expand_scenes,
    generate,
    input_folders,
    make_config,
    read_config,
    writes_in_place,
)
from scene3d.jobs.sequence import SequenceConfig, run_sequence
from scene3d.render import PyrenderRenderer
from scene3d.reports.planes import draw_planes, planes_summary
from scene3d.scene import Scene
from scene3d.settings import check_ranges, describe, from_mapping, out_of_range, user_settings
from scene3d.store.cache import cache_dir


def _seed(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def _path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text)


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isascii() and p.isdigit() and len(p) <= 9 for p in parts):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {excerpt(text)}")
    return int(parts[0]), int(parts[1])  # bounded by TrainParams.validate, as in YAML


def _bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer from ``low`` to ``high``, the bounds said in the message."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {excerpt(text)}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {low}-{high}, got {excerpt(text)}")
        return value

    return parse


SETTING = "setting:"
"""The prefix of the argparse destinations of generated settings options (then the job-file key)."""


def _number(hint: type, low: float | None, high: float | None) -> Callable[[str], float | int]:
    """An argparse type: a finite ``hint`` (int or float) within ``low``-``high`` (inclusive)."""

    def parse(text: str) -> float | int:
        try:
            value = hint(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {describe(hint)}, got {excerpt(text)}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {excerpt(text)}")
        reason = out_of_range(value, low, high, None)
        if reason is not None:
            raise argparse.ArgumentTypeError(reason)
        return value

    return parse


def _shown(value: object) -> str:
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return str(value)


def add_settings(parser: argparse.ArgumentParser, cls: type, video: bool = False) -> None:
    """One option per setting with a help line of the settings record ``cls`` and the records
    nested in it (scene3d.settings.user_settings), for a video those that apply to one; an
    option not given keeps the job file's value or the default."""
    for item in user_settings(cls):
        if video and item.frames_only:
            continue
        hint = item.hint
        options: dict = {"dest": SETTING + item.key, "default": None, "metavar": item.name.upper()}
        shown = "" if hint is bool or item.default is None else f" (default {_shown(item.default)})"
        text = f"on unless given: {item.help}" if item.default is True else item.help
        if hint is bool:
            options["action"] = "store_false" if item.default else "store_true"
            del options["metavar"]
        elif isinstance(hint, type) and issubclass(hint, enum.Enum):
            options["choices"] = [member.value for member in hint]
            del options["metavar"]
        elif item.choices is not None:
            options["choices"] = list(item.choices)
            del options["metavar"]
        elif typing.get_origin(hint) is tuple:
            options["type"] = _split
        elif hint in (int, float) or float in typing.get_args(hint):
            options["type"] = _number(int if hint is int else float, item.low, item.high)
        options["help"] = text + shown
        parser.add_argument(item.option, **options)


def _given_settings(args: argparse.Namespace, base: dict) -> dict:
    """The settings mapping ``base`` (a job file's) with the generated options that were given
    set in it, at their keys."""
    values = copy.deepcopy(base)
    for dest, value in vars(args).items():
        if dest.startswith(SETTING) and value is not None:
            *parents, name = dest.removeprefix(SETTING).split(".")
            node = values
            for parent in parents:  # a job file's nested values are mappings (read_config checks)
                node = node.setdefault(parent, {})
            node[name] = value
    return values


def _add_composite_options(parser: argparse.ArgumentParser) -> None:
    """The settings of a job (scene3d.jobs.generate.JobConfig: its own, the compositor's, the 2D
    method's) for ``place``, ``compare`` and ``generate``, and ``--overwrite``."""
    add_settings(parser, JobConfig)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    _add_renamed(
        parser,
        {"--no-sensor-effects": "--no-blur-noise", "--variant": "--method (3d or a 2D variant)"},
    )


_DEFAULT_OUT_HELP = (
    "output folder (must not exist, or be empty; default: a new numbered folder out/{0}-NNN "
    "in the current folder)"
)
DEFAULT_OUT_PARENT = Path("out")
"""Where place, compare, generate and sequence write when given no --out (out/COMMAND-NNN)."""
NUMBERED_OUTPUTS = ("place", "compare", "generate", "sequence")
"""The commands whose --out is optional."""


def _add_place(commands) -> None:
    place = commands.add_parser(
        "place", help="place objects on a scene's support surfaces and write composites"
    )
    place.add_argument("--scene", required=True, help="scene id (see `scene3d scenes list`) or scene folder")
    place.add_argument(
        "--assets",
        default="soda_can",
        help="comma-separated object names (see `scene3d objects list`); a built-in base name such as "
        "soda_can means all its texture variants (default soda_can)",
    )
    place.add_argument(
        "--images", type=_bounded_int(1, MAX_IMAGES), default=1, help="composites to make (default 1)"
    )
    place.add_argument("--out", type=_path, help=_DEFAULT_OUT_HELP.format("place"))
    place.add_argument(
        "--no-compare",
        action="store_false",
        dest="compare",
        help="skip the comparison with the 2D baseline (written to OUT/compare/ by default)",
    )
    _add_variants_option(place)
    _add_composite_options(place)
    _add_renamed(place, {"--objects": PER_IMAGE, "--n": IMAGES})


def _add_variants_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--variants",
        default="RP-SI-RS,SP-BL-SS",
        help="comma-separated 2D baseline variants POSITION-BLEND-SCALE (RP|SP, SI|BL, RS|SS, or SF: SS "
        "corrected for the cameras' focal lengths, ours), or 'paper' for the paper's eight "
        "(default RP-SI-RS,SP-BL-SS)",
    )


def _add_compare(commands) -> None:
    compare = commands.add_parser(
        "compare", help="the 3D compositor against the paper's 2D baseline on one scene, with an HTML report"
    )
    compare.add_argument("--scene", required=True, help="scene id or scene folder")
    compare.add_argument(
        "--images", type=_bounded_int(1, MAX_IMAGES), default=4, help="composites per method (default 4)"
    )
    compare.add_argument(
        "--assets", default="soda_can,mug,cereal_box,bowl,bottle", help="comma-separated object names"
    )
    compare.add_argument("--out", type=_path, help=_DEFAULT_OUT_HELP.format("compare"))
    _add_variants_option(compare)
    _add_composite_options(compare)
    _add_renamed(compare, {"--objects": PER_IMAGE, "--n": IMAGES})


def _add_generate(commands) -> None:
    generate = commands.add_parser(
        "generate", help="make a dataset over many scenes, in parallel and resumable (see --config)"
    )
    generate.add_argument("--config", type=_path, help="YAML job file with any of the settings below")
    generate.add_argument(
        "--scenes", help="comma-separated scene ids, folders or patterns such as 'nyu_kitchen_*'"
    )
    generate.add_argument("--assets", help="comma-separated object names (default soda_can)")
    generate.add_argument("--images", type=_bounded_int(1, MAX_IMAGES), help="composites to make (default 1)")
    generate.add_argument("--out", type=_path, help=_DEFAULT_OUT_HELP.format("generate"))
    generate.add_argument(
        "--workers", type=_bounded_int(1, MAX_WORKERS), default=1, help="worker processes (default 1)"
    )
    generate.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="local processes, or Ray (the ray extra; a new local Ray with --workers CPUs unless --address)",
    )
    generate.add_argument("--address", help="with --engine ray: the cluster to join (auto: the running one)")
    generate.add_argument("--resume", action="store_true", help="finish an interrupted job in --out")
    _add_composite_options(generate)
    _add_renamed(generate, {"--objects": ASSETS, "--n": IMAGES})


def _add_train(commands) -> None:
    defaults = TrainParams()
    train = commands.add_parser(
        "train", help="train the default detector (CenterNet, plain torch) on COCO folders"
    )
    train.add_argument(
        "--train", required=True, help="comma-separated COCO dataset folders (their union is used)"
    )
    train.add_argument("--out", type=_path, required=True, help="run folder: model.pt and training.json")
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
    train.add_argument("--seed", type=_seed, default=defaults.seed, help="seed of all training randomness")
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
        type=_size,
        default=defaults.augment.input_size,
        help="WxH of the training crops, 32-4096 per side (default %(default)s; evaluation: whole frames)",
    )
    train.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    evaluate = commands.add_parser(
        "evaluate", help="COCO mAP of a trained detector on a COCO or BOP test folder"
    )
    evaluate.add_argument("--model", type=_path, required=True, help="a model.pt written by `scene3d train`")
    evaluate.add_argument(
        "--test",
        type=_path,
        required=True,
        help="COCO dataset folder, or BOP dataset/split/scene folder, to evaluate on",
    )
    evaluate.add_argument("--out", type=_path, help="folder for detections.json and metrics.json")
    evaluate.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    experiment = commands.add_parser(
        "experiment",
        help="the paper's protocols (synthetic -> test, + X%% real, synthetic -> synthetic) and table",
    )
    experiment.add_argument(
        "--config", type=_path, required=True, help="experiment YAML (see docs/experiments.md)"
    )
    experiment.add_argument(
        "--out", type=_path, required=True, help="folder for the models, results.json, table.md"
    )
    experiment.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    experiment.add_argument(
        "--resume",
        action="store_true",
        help="go on in an existing output folder, reusing the models already trained with the same settings",
    )


def _add_planes(commands) -> None:
    planes = commands.add_parser(
        "planes", help="find gravity and support surfaces; write a JSON summary and a picture"
    )
    planes.add_argument("--scene", required=True, help="scene id or scene folder")
    planes.add_argument(
        "--out", type=_path, required=True, help="output folder (must not exist, or be empty)"
    )
    planes.add_argument("--overwrite", action="store_true", help="replace an existing output folder")


def _add_scenes(commands) -> None:
    scenes = commands.add_parser("scenes", help="the scene catalog").add_subparsers(
        dest="action", required=True
    )
    scenes.add_parser("list", help="list built-in and imported scenes")
    show = scenes.add_parser("show", help="one scene's camera, depth statistics, labels and provenance")
    show.add_argument("scene")

    importer = commands.add_parser(
        "import", help="import scenes into the catalog (bop-test: write a BOP test split as COCO)"
    )
    formats = importer.add_subparsers(dest="format", required=True)
    folder = formats.add_parser(
        "folder",
        help="a scene folder: scene.json naming its colour, depth (and labels) images",
        description="A folder with scene.json (intrinsics, depth scale, the colour/depth/labels "
        "member files, optional gravity) and the images it names; see docs/formats.md.",
    )
    folder.add_argument("path", type=_path)
    folder.add_argument("--id", required=True, dest="scene_id")
    labeled = formats.add_parser(
        "nyu-labeled", help="NYU Depth v2 nyu_depth_v2_labeled.mat (ids nyu_<type>_NNNN)"
    )
    labeled.add_argument("path", type=_path)
    labeled.add_argument("--inpainted-depth", action="store_true", help="use the in-painted depths, not raw")
    raw = formats.add_parser(
        "nyu-raw",
        help="an NYU raw Kinect dump pair: r-<stamp>.ppm colour and d-<stamp>.pgm disparity",
    )
    raw.add_argument("rgb", type=_path)
    raw.add_argument("depth", type=_path)
    raw.add_argument("--id", required=True, dest="scene_id")
    tum = formats.add_parser(
        "tum",
        help="a TUM RGB-D sequence folder (rgb.txt, depth.txt, rgb/*.png, depth/*.png) or one PNG pair",
    )
    tum.add_argument("path", type=_path, help="sequence folder, or a colour PNG with --depth")
    tum.add_argument("--depth", type=_path, help="the depth PNG of a single pair")
    tum.add_argument("--id", dest="scene_id", help="the id of a single pair")
    tum.add_argument("--camera", choices=sorted(TUM_INTRINSICS), default="default", help="TUM calibration")
    sun = formats.add_parser(
        "sunrgbd",
        help="SUN RGB-D frames as distributed (image/, depth/, intrinsics.txt, extrinsics/, scene.txt)",
        description="One SUN RGB-D frame folder, or a folder holding frame folders at any depth "
        "(SUNRGBD/kv1/). A frame reads image/<name>.jpg (or .png), depth/<name>.png (SUN's "
        "16-bit layout), intrinsics.txt (3x3 K); extrinsics/<stamp>.txt (3x4 [R|t], the last one) "
        "gives gravity, without it gravity is estimated; scene.txt names the scene type. Ids are "
        "<prefix>_<scene type>_<folder name> in lowercase.",
    )
    sun.add_argument("path", type=_path, help="a frame folder, or a folder of frame folders")
    sun.add_argument("--id", dest="scene_id", help="the id of a single frame (default from its folder)")
    sun.add_argument("--prefix", default="sun", help="the ids' first word (default %(default)s)")
    sun.add_argument("--bfx-depth", action="store_true", help="read depth_bfx/ (refined, filled), not depth/")
    for parser in (folder, labeled, raw, tum, sun):
        parser.add_argument("--overwrite", action="store_true", help="replace scenes with the same ids")
    bop_test = formats.add_parser(
        "bop-test",
        help="a BOP test split as a COCO folder (OUT/coco.json, OUT/images/...) for other tools",
        description="Writes a BOP dataset root, split or scene folder as a COCO detection test set: "
        "OUT/coco.json (categories obj_NNNNNN = BOP obj_id, boxes bbox_visib, objects under 10% "
        "visible iscrowd/ignore) and each colour image copied unchanged to OUT/images/<its path in "
        "the input>. Only the images test_targets_bop19.json names when it is present (unless "
        "--all-images). Not a catalog import; `scene3d evaluate --test` reads BOP folders directly. "
        "See docs/formats.md.",
    )
    bop_test.add_argument("path", type=_path, help="BOP dataset root, split folder (test/) or scene folder")
    bop_test.add_argument("--out", type=_path, required=True, help="the COCO folder to write")
    bop_test.add_argument(
        "--all-images", action="store_true", help="every image of the split, not only the targets' images"
    )
    bop_test.add_argument("--overwrite", action="store_true", help="replace an existing output folder")

    fetch = commands.add_parser("fetch", help="download a public dataset, then import it")
    fetch.add_argument("dataset", choices=["nyu-labeled"])
    fetch.add_argument("--to", type=_path, help="download folder (default: DATA_DIR/downloads)")
    fetch.add_argument("--url", default=os.environ.get("SCENE3D_NYU_LABELED_URL", NYU_LABELED_URL))


def _add_objects(commands) -> None:
    objects = commands.add_parser("objects", help="the object library").add_subparsers(
        dest="action", required=True
    )
    objects.add_parser("list", help="list built-in and imported objects")
    show = objects.add_parser("show", help="one object's category, kind and size")
    show.add_argument("name")
    kinds = objects.add_parser("import", help="add an object to the library").add_subparsers(
        dest="kind", required=True
    )
    mesh = kinds.add_parser("mesh", help="a textured OBJ, GLB/glTF or PLY mesh")
    mesh.add_argument("path", type=_path)
    mesh.add_argument("--unit", required=True, choices=list(UNITS_M), help="the unit the mesh is written in")
    mesh.add_argument("--up", default="z", choices=list(UP_AXES), help="the mesh's up axis (default z)")
    crop = kinds.add_parser("crop", help="a photographed crop and its mask (BigBird: JPEG + PBM)")
    crop.add_argument("path", type=_path, help="the colour image")
    crop.add_argument("--mask", type=_path, required=True, help="the object mask image")
    views = kinds.add_parser(
        "views",
        help="BigBird photographs of one object from several cameras: a multi-view sprite",
        description="A folder of BigBird photographs NPk_A.jpg (camera k = 1-5, turntable angle A "
        "degrees), each with its mask NPk_A.pbm beside it or masks/NPk_A_mask.pbm; the cameras' "
        "elevations are 13, 32, 51, 70 and 89 degrees. Placement draws the view nearest the "
        "camera's elevation over the object.",
    )
    views.add_argument("path", type=_path, help="the folder of photographs and masks")
    for parser in (crop, views):
        parser.add_argument(
            "--height-m",
            type=float,
            required=True,
            help="the object's real height in metres (as the lowest view shows it)",
        )
        parser.add_argument(
            "--mask-object",
            choices=["black", "white"],
            default="black",
            help="which mask colour is the object (default black, as in BigBird)",
        )
        parser.add_argument("--no-refine", action="store_true", help="keep the masks as given (no GrabCut)")
    bop = kinds.add_parser(
        "bop",
        help="the models of a BOP dataset (obj_NNNNNN.ply in mm + models_info.json), true colours",
        description="Imports every obj_NNNNNN.ply of a BOP models folder (or those --ids names) as a "
        "mesh object in metres, coloured per vertex (or textured), up axis z, with its stable poses. "
        "Its category is obj_NNNNNN, as BOP test sets name their objects; its name obj_NNNNNN unless "
        "--names says otherwise. A model without vertex colours or texture is refused (it would "
        "render grey), as is one whose diameter differs from models_info.json's by over 2%%. "
        "Every model is checked before any is written.",
    )
    bop.add_argument("path", type=_path, help="the models folder (obj_000001.ply ..., models_info.json)")
    bop.add_argument("--ids", help="comma-separated BOP object ids to import (default: every model)")
    bop.add_argument(
        "--names",
        help="object names: a comma list in id order (ape,can,...) or a JSON/YAML file {id: name}",
    )
    bop.add_argument("--overwrite", action="store_true", help="replace objects with the same names")
    for parser in (mesh, crop, views):
        parser.add_argument("--category", required=True, help="the detector class name")
        parser.add_argument("--name", help="the object's name (default: the file name)")
        parser.add_argument("--overwrite", action="store_true")


class _Renamed(argparse.Action):
    """An option's old spelling: using it is a one-line error naming the new one."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs) -> None:
        super().__init__(option_strings, argparse.SUPPRESS, nargs="?", help=argparse.SUPPRESS, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        parser.error(f"{option_string} is now {self.new}")


def _add_renamed(parser: argparse.ArgumentParser, renamed: dict[str, str]) -> None:
    """Old spellings -> what replaced them (shown in the error)."""
    for old, new in renamed.items():
        parser.add_argument(old, action=_Renamed, new=new)


PER_IMAGE = "--per-image N (objects per composite)"
ASSETS = "--assets NAMES (the object names)"
IMAGES = "--images N (composites to make)"


class _OneLineParser(argparse.ArgumentParser):
    """Command-line mistakes get one line (and exit 2), as every other input problem does.
    Options are never abbreviated: an abbreviation could come to mean another option."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, allow_abbrev=False, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="scene3d", description=__doc__)
    parser.add_argument("--version", action="version", version=f"scene3d {__version__}")
    parser.add_argument("--data-dir", type=_path, help="data folder for imported scenes and objects")
    commands = parser.add_subparsers(dest="command", required=True)
    _add_place(commands)
    _add_generate(commands)
    _add_compare(commands)
    _add_train(commands)
    _add_planes(commands)
    _add_sequence(commands)
    _add_scenes(commands)
    _add_objects(commands)
    return parser


def _add_sequence(commands) -> None:
    defaults = SequenceConfig(sequence="-")
    sequence = commands.add_parser(
        "sequence",
        help="insert objects into an RGB-D video: one world, every frame, tracks (docs/sequences.md)",
    )
    sequence.add_argument(
        "--scene", required=True, type=_path, help="a TUM, Redwood/ICL or scene3d sequence folder"
    )
    sequence.add_argument("--out", type=_path, help=_DEFAULT_OUT_HELP.format("sequence"))
    sequence.add_argument(
        "--trajectory",
        type=_path,
        help="poses replacing the sequence's own, Redwood/ICL .log or TUM lines (told by content)",
    )
    sequence.add_argument(
        "--assets",
        default=",".join(defaults.assets),
        help="comma-separated object names (default %(default)s)",
    )
    sequence.add_argument(
        "--workers", type=_bounded_int(1, MAX_WORKERS), default=1, help="worker processes (default 1)"
    )
    sequence.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    add_settings(sequence, SequenceConfig, video=True)
    _add_renamed(sequence, {"--max-pose-disagreement": "--max-pose-disagreement-m"})


def _split(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def _config_values(args: argparse.Namespace, base: dict) -> dict:
    """``base`` settings overridden by the command-line options that were given."""
    values = _given_settings(args, base)
    for key in ("scenes", "assets", "images"):
        given = getattr(args, key, None)
        if given is not None:
            values[key] = _split(given) if key in ("scenes", "assets") else given
    return values


def _report(summary: dict, out: Path) -> None:
    print(
        f"wrote {summary['images']} composite(s) to {out}: {summary['objects_placed']} of "
        f"{summary['objects_asked']} objects placed, {summary['instances']} visible"
    )
    for scene_id, reason in summary["scenes_skipped"].items():
        print(f"scene3d: skipped {scene_id}: {reason}", file=sys.stderr)
    for reason, count in summary["shortfall_reasons"].items():
        print(f"scene3d: {count} image(s) short of objects: {reason}", file=sys.stderr)
    for reason, count in summary["positions_refused"].items():
        print(f"scene3d: note: {count} candidate position(s) refused: {reason}", file=sys.stderr)


def _variants(text: str) -> list[Variant]:
    if text.strip().lower() == "paper":
        return [parse_variant(name) for name in PAPER_VARIANTS]
    return [parse_variant(name) for name in _split(text)]


def _comparison(config: JobConfig, variants: list[Variant], out: Path, data: Path | None) -> None:
    """Compare the 3D compositor with ``variants`` on the config's one scene; print the numbers."""
    scene = catalog.load_scene(config.scenes[0], data)
    geometry = analysed_scene(scene)
    assets = catalog.load_objects(list(config.assets), data)
    renderer = PyrenderRenderer()
    try:
        plan = ComparisonPlan(config.images, config.per_image, config.seed, config.composite, config.paste)
        metrics = compare(scene, geometry, assets, variants, plan, renderer, out)
    finally:
        renderer.close()
    for m in metrics:
        print(
            f"{m.method:>9}: {m.depth_order_violation_share:6.1%} of object pixels behind the scene, "
            f"{m.support_violation_share:4.0%} of objects unsupported, scale error {m.mean_scale_error:.2f}, "
            f"{m.boxes_with_hidden_parts_share:4.0%} of boxes with hidden parts"
        )


def _job_inputs(config: JobConfig, data: Path | None) -> list[Path]:
    """The scene and object folders a job reads."""
    return input_folders(expand_scenes(config.scenes, data), config.assets, data)


def _place(args: argparse.Namespace) -> int:
    check_output_dir(args.out, args.overwrite)
    config = make_config(_config_values(args, {"scenes": [args.scene]}), "command line")
    check_apart(args.out, _job_inputs(config, args.data_dir))
    variants = _variants(args.variants) if args.compare else []
    with staged_dir(args.out, args.overwrite) as staging:
        summary = generate(config, staging, overwrite=True, data=args.data_dir)
        if summary["objects_placed"] == 0:
            raise InputError(args.scene, "no object could be placed on its support surfaces")
        _report(summary, args.out)
        if args.compare:
            _comparison(config, variants, staging / "compare", args.data_dir)
    if args.compare:
        print(f"comparison with the 2D baseline: {args.out / 'compare' / 'report.html'}")
    return 0


def _sequence(args: argparse.Namespace) -> int:
    given = {"sequence": str(args.scene), "assets": _split(args.assets)}
    if args.trajectory is not None:
        given["trajectory"] = str(args.trajectory)
    config = from_mapping(SequenceConfig, _given_settings(args, given), "command line")
    check_ranges(config, "command line")
    check_apart(args.out, [args.scene, *([args.trajectory] if args.trajectory else [])])
    summary = run_sequence(config, args.out, args.workers, args.data_dir, args.overwrite)
    residual = summary["base_residual_m"]["max"]
    drift = (
        "no base in view"
        if residual is None
        else f"bases within {residual * 100:.1f} cm of each frame's surface"
    )
    print(
        f"wrote {summary['frames']} frame(s) of {summary['sequence']} to {args.out}: "
        f"{summary['objects_placed']} object(s) in {len(summary['tracks'])} track(s), "
        f"{summary['annotations']} annotations; poses "
        f"{summary['pose_source']}; {drift}"
    )
    if summary["objects_placed"] < summary["objects_asked"]:
        print(
            f"scene3d: {summary['objects_placed']} of {summary['objects_asked']} objects placed: "
            "the surfaces seen had no free spot for more",
            file=sys.stderr,
        )
    error = summary.get("pose_error_against_the_trajectory")
    if error is not None:
        print(
            f"odometry against the trajectory: up to {error['max_translation_m'] * 100:.1f} cm and "
            f"{error['max_rotation_deg']:.2f} degrees"
        )
    return 0


def _compare(args: argparse.Namespace) -> int:
    check_output_dir(args.out, args.overwrite)
    config = make_config(_config_values(args, {"scenes": [args.scene]}), "command line")
    check_apart(args.out, _job_inputs(config, args.data_dir))
    variants = _variants(args.variants)
    with staged_dir(args.out, args.overwrite) as staging:
        _comparison(config, variants, staging, args.data_dir)
    print(f"wrote {args.out / 'report.html'}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    base = read_config(args.config) if args.config else {}
    config = make_config(_config_values(args, base), str(args.config or "command line"))
    if args.config:
        check_apart(args.out, [args.config])
    in_place = writes_in_place(args.out, args.resume, args.overwrite)
    try:
        execution = Execution(args.workers, args.engine, args.address)
        summary = generate(config, args.out, execution, args.resume, args.overwrite, args.data_dir)
    except (JobError, Interrupted) as error:
        if not in_place:
            hint = f"{args.out} is as it was"
        elif isinstance(error, UnwritableError):
            hint = "nothing was written"
        elif (args.out / "job.json").is_file():
            hint = "what is written is complete, --resume finishes the job"
        else:
            hint = "nothing was written; run the command again"
        if isinstance(error, JobError):
            raise type(error)(error.where, f"{error.reason}; {hint}") from None
        raise Interrupted(error.signum, hint) from None
    _report(summary, args.out)
    return 0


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
    folders = [Path(f) for f in _split(args.train)]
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


def _planes(args: argparse.Namespace) -> int:
    check_output_dir(args.out, args.overwrite)
    check_apart(args.out, [catalog.resolve_scene(args.scene, args.data_dir)])
    scene = catalog.load_scene(args.scene, args.data_dir)
    geometry = analysed_scene(scene)
    summary = planes_summary(scene, geometry)
    with staged_dir(args.out, args.overwrite) as staging:
        write_member(staging, "planes.json", json_bytes(summary))
        write_member(staging, "planes.png", encode_png(draw_planes(scene, geometry)))
    described = ", ".join(
        f"{s['label'] or s['kind']} {s['area_m2']:.2f} m2"
        + ("" if s["height_above_floor_m"] is None else f" at {s['height_above_floor_m']:.2f} m")
        for s in summary["surfaces"]
    )
    print(
        f"{scene.scene_id}: gravity {geometry.gravity.source}; "
        f"{len(summary['surfaces'])} surface(s): {described}"
    )
    return 0


def _present_labels(scene: Scene) -> list[str]:
    """Names of the labels that occur in the scene's label image, sorted."""
    present = set(np.unique(scene.labels).tolist()) - {0}
    return sorted({scene.label_names[i] for i in present if i in scene.label_names})


def _scenes(args: argparse.Namespace) -> int:
    if args.action == "list":
        for scene_id, folder in catalog.list_scenes(args.data_dir).items():
            print(f"{scene_id}\t{folder}")
        return 0
    scene = catalog.load_scene(args.scene, args.data_dir)
    k = scene.intrinsics
    valid = scene.depth_m[scene.valid_depth]
    summary = {
        "id": scene.scene_id,
        "folder": str(catalog.resolve_scene(args.scene, args.data_dir)),
        "size": [k.width, k.height],
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "depth_m": {"median": round(float(np.median(valid)), 3), "max": round(float(valid.max()), 3)},
        "holes": round(float(1.0 - scene.valid_depth.mean()), 4),
        "gravity": None if scene.gravity is None else [round(float(v), 4) for v in scene.gravity],
        "labels": [] if scene.labels is None else _present_labels(scene),
        "metadata": scene.metadata,
    }
    print(json.dumps(summary, indent=2))
    return 0


def _scenes_to_import(args: argparse.Namespace) -> tuple[Iterable[Scene], int | None]:
    """The scenes an ``import`` command names, read lazily, and how many there are if known."""
    if args.format == "nyu-labeled":
        return nyu_labeled.iter_frames(args.path, not args.inpainted_depth), nyu_labeled.count_frames(
            args.path
        )
    if args.format == "nyu-raw":
        return [read_nyu_raw(args.rgb, args.depth, args.scene_id)], 1
    if args.format == "sunrgbd":
        frames = frame_folders(args.path)
        if args.scene_id is not None:
            if len(frames) != 1:
                raise InputError(args.path, f"--id names one frame, but the folder holds {len(frames)}")
            return [read_sunrgbd_frame(frames[0], args.bfx_depth, args.scene_id)], 1
        if not is_name(args.prefix):
            raise InputError(
                "--prefix",
                f"{excerpt(args.prefix)} is not a valid id start (lowercase letters, digits, '_', '-')",
            )
        seen: dict[str, Path] = {}
        for frame in frames:  # every id before anything is written: two frames must not share one
            scene_id = frame_scene_id(frame, args.prefix)
            if scene_id in seen:
                raise InputError(
                    frame, f"gets the id {scene_id} as {seen[scene_id]} does; import them apart with --id"
                )
            seen[scene_id] = frame
        return (read_sunrgbd_frame(f, args.bfx_depth, prefix=args.prefix) for f in frames), len(frames)
    camera = TUM_INTRINSICS[args.camera]
    if args.depth is None:
        return read_tum_sequence(args.path, camera), None
    if args.scene_id is None:
        raise InputError(args.path, "a single TUM pair needs --id")
    return [read_tum_pair(args.path, args.depth, args.scene_id, camera)], 1


def _import_bop_test(args: argparse.Namespace) -> int:
    """``import bop-test``: the BOP folder read whole, then written as a COCO folder in one swap."""
    from scene3d.io.bop import write_bop_coco

    check_apart(args.out, [args.path])
    with staged_dir(args.out, args.overwrite) as staging:
        dataset = write_bop_coco(args.path, staging, targets=not args.all_images)
    ignored = sum(a["iscrowd"] for a in dataset["annotations"])
    print(
        f"wrote {len(dataset['images'])} images, {len(dataset['annotations'])} objects ({ignored} ignored) "
        f"and {len(dataset['categories'])} categories to {args.out / 'coco.json'}"
    )
    return 0


def _import(args: argparse.Namespace) -> int:
    if args.format == "bop-test":
        return _import_bop_test(args)
    _check_source_outside_catalog(
        [args.rgb, args.depth] if args.format == "nyu-raw" else [args.path], args.data_dir
    )
    if args.format == "folder":
        target = catalog.import_scene_folder(args.path, args.scene_id, args.data_dir, args.overwrite)
        print(f"imported {args.scene_id} into {target}")
        return 0
    scenes, total = _scenes_to_import(args)
    ids = catalog.import_scenes(scenes, args.data_dir, args.overwrite, total)
    shown = ", ".join(ids[:3]) + (f" ... {ids[-1]}" if len(ids) > 3 else "")
    print(f"imported {len(ids)} scene(s) into {catalog.data_dir(args.data_dir) / 'scenes'}: {shown}")
    return 0


def _fetch(args: argparse.Namespace) -> int:
    folder = args.to or catalog.data_dir(args.data_dir) / "downloads"
    path = download(args.url, folder / "nyu_depth_v2_labeled.mat")
    try:
        nyu_labeled.validate_file(path)
    except InputError as error:
        path.unlink()
        raise InputError(error.where, f"{error.reason}; the download was removed") from None
    frames = nyu_labeled.count_frames(path)
    ids = catalog.import_scenes(nyu_labeled.iter_frames(path), args.data_dir, overwrite=True, total=frames)
    print(f"fetched {path} and imported its {len(ids)} frames ({ids[0]} ... {ids[-1]})")
    return 0


def _objects(args: argparse.Namespace) -> int:
    if args.action == "list":
        for name, origin in catalog.list_objects(args.data_dir).items():
            print(f"{name}\t{origin}")
        return 0
    if args.action == "show":
        assets = catalog.load_objects([args.name], args.data_dir)  # a built-in base name: its variants
        origins = catalog.list_objects(args.data_dir)
        shown = [
            {
                "name": asset.name,
                "category": asset.category,
                "kind": "sprite" if asset.is_sprite else "mesh",
                "views": [
                    {"elevation_deg": v.elevation_deg, "azimuth_deg": v.azimuth_deg} for v in asset.views
                ],
                "extents_m": [round(float(v), 4) for v in asset.mesh.extents],
                "height_m": round(asset.height_m, 4),
                "vertices": len(asset.mesh.vertices),
                "faces": len(asset.mesh.faces),
                "origin": origins.get(asset.name, "built-in"),
            }
            for asset in assets
        ]
        print(json.dumps(shown[0] if len(shown) == 1 else shown, indent=2))
        return 0
    _check_source_outside_catalog([args.path, *([args.mask] if args.kind == "crop" else [])], args.data_dir)
    if args.kind == "bop":
        return _import_bop(args)
    name = args.name or catalog.object_name_from(args.path)
    if args.kind == "mesh":
        asset = import_mesh(args.path, args.unit, name, args.category, args.up)
        source = {"file": str(args.path), "unit": args.unit, "up": args.up}
    elif args.kind == "crop":
        asset = import_crop(
            args.path, args.mask, args.height_m, name, args.category, args.mask_object, not args.no_refine
        )
        source = {"image": str(args.path), "mask": str(args.mask), "refined": not args.no_refine}
    else:
        asset = import_views(
            args.path, args.height_m, name, args.category, args.mask_object, not args.no_refine
        )
        source = {"folder": str(args.path), "refined": not args.no_refine}
    notes = import_notes(asset)
    target = catalog.import_object(asset, source, args.data_dir, args.overwrite)
    print(f"imported {asset.name} ({asset.category}, {asset.height_m:.3f} m tall) into {target}")
    for note in notes:
        print(f"scene3d: note: {note}", file=sys.stderr)
    return 0


def _import_bop(args: argparse.Namespace) -> int:
    """``objects import bop``: every model checked and its name free before any is written."""
    ids = parse_ids(args.ids) if args.ids is not None else None
    imported = import_bop_models(args.path, args.names, ids)
    targets = [catalog.object_target(asset.name, args.data_dir, args.overwrite) for asset, _, _ in imported]
    for (asset, obj_id, diameter), target in zip(imported, targets, strict=True):
        source = {"bop_models": str(args.path), "obj_id": obj_id, "file": f"{asset.category}.ply"}
        source["unit"] = "mm"
        notes = import_notes(asset)
        catalog.import_object(asset, source, args.data_dir, args.overwrite)
        print(
            f"imported {asset.name} ({asset.category}, {asset.height_m:.3f} m tall, "
            f"{diameter:.3f} m diameter) into {target}"
        )
        for note in notes:
            print(f"scene3d: note: {note}", file=sys.stderr)
    return 0


def _stop(signum: int, frame: object) -> NoReturn:
    raise Interrupted(signum)


@contextlib.contextmanager
def _stop_signals_raise() -> Iterator[None]:
    """In the block, SIGINT, SIGTERM and SIGHUP raise Interrupted (in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _stop) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``scene3d`` command; returns the exit status."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or a mistake already reported in one line
        return int(done.code or 0)
    try:
        with _stop_signals_raise():
            return _run(args)
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


def _check_output_place(out: Path, data: Path | None) -> None:
    """InputError unless ``out`` may be written whatever the command: not a symbolic link
    (replacing it would replace the folder it points to), and apart from the catalog (the
    data folder's scenes and objects, the built-in assets) and the cache folder."""
    if Path(out).is_symlink():
        raise InputError(out, "is a symbolic link; name the folder itself")
    folder = catalog.data_dir(data)
    cache = cache_dir()
    kept = [folder / "scenes", folder / "objects", catalog.assets_dir(), *([cache] if cache else [])]
    check_apart(out, kept)


def _check_source_outside_catalog(sources: list[Path], data: Path | None) -> None:
    """InputError if an import's source lies inside the catalog: replacing the entry it is
    in would delete it."""
    folder = catalog.data_dir(data)
    for source in sources:
        for part in (folder / "scenes", folder / "objects"):
            if Path(source).resolve().is_relative_to(part.resolve()):
                raise InputError(source, f"lies inside the catalog ({part}); copy it elsewhere to import it")


def _run(args: argparse.Namespace) -> int:
    """The command ``args`` names; its exit status, and one line on stderr for a failure."""
    handlers = {
        "place": _place,
        "generate": _generate,
        "compare": _compare,
        "train": _train,
        "evaluate": _evaluate,
        "experiment": _experiment,
        "planes": _planes,
        "sequence": _sequence,
        "scenes": _scenes,
        "import": _import,
        "objects": _objects,
        "fetch": _fetch,
    }
    try:
        with contextlib.ExitStack() as reserved:
            if args.command in NUMBERED_OUTPUTS and args.out is None:
                if getattr(args, "resume", False):
                    raise InputError("--resume", "needs --out naming the folder of the job to finish")
                args.out = reserved.enter_context(numbered_output(DEFAULT_OUT_PARENT, args.command))
            if getattr(args, "out", None) is not None:
                _check_output_place(args.out, args.data_dir)
            return handlers[args.command](args)
    except Scene3dError as error:
        print(f"scene3d: error: {one_line(str(error), sys.maxsize)}", file=sys.stderr)
        return 2 if isinstance(error, InputError) else 1
    except KeyboardInterrupt as error:  # Interrupted, or a Ctrl-C that came before the handler was set
        signum = error.signum if isinstance(error, Interrupted) else signal.SIGINT
        name = "" if signum == signal.SIGINT else f" by {signal.Signals(signum).name}"
        hint = f"; {error.hint}" if isinstance(error, Interrupted) and error.hint else ""
        print(f"scene3d: interrupted{name}{hint}", file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
