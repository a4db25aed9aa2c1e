"""``place``, ``compare``, ``generate`` and ``sequence``: composites, datasets and videos."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scene3d.baseline.compare import ComparisonPlan, compare
from scene3d.baseline.paste import PAPER_VARIANTS, Variant, parse_variant
from scene3d.cli.options import (
    ASSETS,
    DEFAULT_OUT_HELP,
    IMAGES,
    PER_IMAGE,
    add_renamed,
    add_settings,
    bounded_int,
    given_settings,
    path_arg,
    split_list,
)
from scene3d.errors import (
    InputError,
    Interrupted,
    JobError,
    UnwritableError,
)
from scene3d.io import catalog
from scene3d.io.analyses import analysed_scene
from scene3d.io.files import (
    check_apart,
    check_output_dir,
    staged_dir,
)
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
from scene3d.settings import check_ranges, from_mapping


def _add_composite_options(parser: argparse.ArgumentParser) -> None:
    """The settings of a job (scene3d.jobs.generate.JobConfig: its own, the compositor's, the 2D
    method's) for ``place``, ``compare`` and ``generate``, and ``--overwrite``."""
    add_settings(parser, JobConfig)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    add_renamed(
        parser,
        {"--no-sensor-effects": "--no-blur-noise", "--variant": "--method (3d or a 2D variant)"},
    )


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
        "--images", type=bounded_int(1, MAX_IMAGES), default=1, help="composites to make (default 1)"
    )
    place.add_argument("--out", type=path_arg, help=DEFAULT_OUT_HELP.format("place"))
    place.add_argument(
        "--no-compare",
        action="store_false",
        dest="compare",
        help="skip the comparison with the 2D baseline (written to OUT/compare/ by default)",
    )
    _add_variants_option(place)
    _add_composite_options(place)
    add_renamed(place, {"--objects": PER_IMAGE, "--n": IMAGES})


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
        "--images", type=bounded_int(1, MAX_IMAGES), default=4, help="composites per method (default 4)"
    )
    compare.add_argument(
        "--assets", default="soda_can,mug,cereal_box,bowl,bottle", help="comma-separated object names"
    )
    compare.add_argument("--out", type=path_arg, help=DEFAULT_OUT_HELP.format("compare"))
    _add_variants_option(compare)
    _add_composite_options(compare)
    add_renamed(compare, {"--objects": PER_IMAGE, "--n": IMAGES})


def _add_generate(commands) -> None:
    generate = commands.add_parser(
        "generate", help="make a dataset over many scenes, in parallel and resumable (see --config)"
    )
    generate.add_argument("--config", type=path_arg, help="YAML job file with any of the settings below")
    generate.add_argument(
        "--scenes", help="comma-separated scene ids, folders or patterns such as 'nyu_kitchen_*'"
    )
    generate.add_argument("--assets", help="comma-separated object names (default soda_can)")
    generate.add_argument("--images", type=bounded_int(1, MAX_IMAGES), help="composites to make (default 1)")
    generate.add_argument("--out", type=path_arg, help=DEFAULT_OUT_HELP.format("generate"))
    generate.add_argument(
        "--workers", type=bounded_int(1, MAX_WORKERS), default=1, help="worker processes (default 1)"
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
    add_renamed(generate, {"--objects": ASSETS, "--n": IMAGES})


def _add_sequence(commands) -> None:
    defaults = SequenceConfig(sequence="-")
    sequence = commands.add_parser(
        "sequence",
        help="insert objects into an RGB-D video: one world, every frame, tracks (docs/sequences.md)",
    )
    sequence.add_argument(
        "--scene", required=True, type=path_arg, help="a TUM, Redwood/ICL or scene3d sequence folder"
    )
    sequence.add_argument("--out", type=path_arg, help=DEFAULT_OUT_HELP.format("sequence"))
    sequence.add_argument(
        "--trajectory",
        type=path_arg,
        help="poses replacing the sequence's own, Redwood/ICL .log or TUM lines (told by content)",
    )
    sequence.add_argument(
        "--assets",
        default=",".join(defaults.assets),
        help="comma-separated object names (default %(default)s)",
    )
    sequence.add_argument(
        "--workers", type=bounded_int(1, MAX_WORKERS), default=1, help="worker processes (default 1)"
    )
    sequence.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    add_settings(sequence, SequenceConfig, video=True)
    add_renamed(sequence, {"--max-pose-disagreement": "--max-pose-disagreement-m"})


def _config_values(args: argparse.Namespace, base: dict) -> dict:
    """``base`` settings overridden by the command-line options that were given."""
    values = given_settings(args, base)
    for key in ("scenes", "assets", "images"):
        given = getattr(args, key, None)
        if given is not None:
            values[key] = split_list(given) if key in ("scenes", "assets") else given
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
    if summary.get("distractors_placed", 0) < summary.get("distractors_asked", 0):
        print(
            f"scene3d: note: {summary['distractors_placed']} of {summary['distractors_asked']} distractors "
            "placed: the surfaces had no free spot for more",
            file=sys.stderr,
        )
    visibility = summary.get("visibility")
    if visibility is not None:
        low, high = visibility["asked"]
        print(
            f"visible fractions: {visibility['in_range']} of {visibility['objects']} objects in "
            f"{low:g}-{high:g} (histogram by tenths in summary.json)"
        )


def _variants(text: str) -> list[Variant]:
    if text.strip().lower() == "paper":
        return [parse_variant(name) for name in PAPER_VARIANTS]
    return [parse_variant(name) for name in split_list(text)]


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


def _check_comparable(config: JobConfig, command: str) -> None:
    """InputError for settings the comparison with the 2D baseline would not honour."""
    hint = "; add --no-compare" if command == "place" else ""
    if config.distractors:
        raise InputError("--distractors", f"the comparison with the 2D baseline places none{hint}")
    if config.method != "3d":
        raise InputError("--method", f"the comparison runs the 3D compositor against --variants{hint}")
    if command == "compare" and (config.formats != ("coco",) or not config.previews):
        raise InputError("--formats/--no-previews", "compare writes COCO and previews for its report")


def _place(args: argparse.Namespace) -> int:
    check_output_dir(args.out, args.overwrite)
    config = make_config(_config_values(args, {"scenes": [args.scene]}), "command line")
    if args.compare:
        _check_comparable(config, "place")
    check_apart(args.out, _job_inputs(config, args.data_dir))
    variants = _variants(args.variants) if args.compare else []
    with staged_dir(args.out, args.overwrite) as staging:
        summary = generate(config, staging, overwrite=True, data=args.data_dir)
        if summary["objects_placed"] == 0:
            why = next(iter(summary["shortfall_reasons"]), "no free spot on its support surfaces")
            raise InputError(args.scene, f"no object could be placed ({why})")
        _report(summary, args.out)
        if args.compare:
            _comparison(config, variants, staging / "compare", args.data_dir)
    if args.compare:
        print(f"comparison with the 2D baseline: {args.out / 'compare' / 'report.html'}")
    return 0


def _sequence(args: argparse.Namespace) -> int:
    given = {"sequence": str(args.scene), "assets": split_list(args.assets)}
    if args.trajectory is not None:
        given["trajectory"] = str(args.trajectory)
    config = from_mapping(SequenceConfig, given_settings(args, given), "command line")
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
        asked = summary.get("visibility", {}).get("asked")
        why = f"no more free spots {asked[0]:g}-{asked[1]:g} visible in frame 0" if asked else "no free spot"
        print(
            f"scene3d: {summary['objects_placed']} of {summary['objects_asked']} objects placed: "
            f"the surfaces seen had {why} for more",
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
    _check_comparable(config, "compare")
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


def add_commands(commands) -> None:
    """This group's commands, on the subparsers ``commands``."""
    _add_place(commands)
    _add_generate(commands)
    _add_compare(commands)
    _add_sequence(commands)


HANDLERS = {
    "place": _place,
    "generate": _generate,
    "compare": _compare,
    "sequence": _sequence,
}
"""Command name -> the function running it (returns the exit status)."""
