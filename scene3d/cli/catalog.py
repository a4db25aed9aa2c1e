"""``planes``, ``scenes``, ``import``, ``fetch`` and ``objects``: the catalog of scenes and objects."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from scene3d.cli.options import (
    check_source_outside_catalog,
    path_arg,
)
from scene3d.errors import (
    InputError,
    excerpt,
)
from scene3d.io import catalog, nyu_labeled
from scene3d.io.analyses import analysed_scene
from scene3d.io.bop_models import import_bop_models, parse_ids
from scene3d.io.fetch import NYU_LABELED_URL, download
from scene3d.io.files import (
    check_apart,
    check_output_dir,
    json_bytes,
    staged_dir,
    write_member,
)
from scene3d.io.images import encode_png
from scene3d.io.names import is_name
from scene3d.io.nyu_raw import read_nyu_raw
from scene3d.io.objects import UNITS_M, UP_AXES, import_crop, import_mesh, import_notes, import_views
from scene3d.io.sunrgbd import frame_folders, frame_scene_id, read_sunrgbd_frame
from scene3d.io.tum import TUM_INTRINSICS, read_tum_pair, read_tum_sequence
from scene3d.reports.planes import draw_planes, planes_summary
from scene3d.scene import Scene


def _add_planes(commands) -> None:
    planes = commands.add_parser(
        "planes", help="find gravity and support surfaces; write a JSON summary and a picture"
    )
    planes.add_argument("--scene", required=True, help="scene id or scene folder")
    planes.add_argument(
        "--out", type=path_arg, required=True, help="output folder (must not exist, or be empty)"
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
    folder.add_argument("path", type=path_arg)
    folder.add_argument("--id", required=True, dest="scene_id")
    labeled = formats.add_parser(
        "nyu-labeled", help="NYU Depth v2 nyu_depth_v2_labeled.mat (ids nyu_<type>_NNNN)"
    )
    labeled.add_argument("path", type=path_arg)
    labeled.add_argument("--inpainted-depth", action="store_true", help="use the in-painted depths, not raw")
    raw = formats.add_parser(
        "nyu-raw",
        help="an NYU raw Kinect dump pair: r-<stamp>.ppm colour and d-<stamp>.pgm disparity",
    )
    raw.add_argument("rgb", type=path_arg)
    raw.add_argument("depth", type=path_arg)
    raw.add_argument("--id", required=True, dest="scene_id")
    tum = formats.add_parser(
        "tum",
        help="a TUM RGB-D sequence folder (rgb.txt, depth.txt, rgb/*.png, depth/*.png) or one PNG pair",
    )
    tum.add_argument("path", type=path_arg, help="sequence folder, or a colour PNG with --depth")
    tum.add_argument("--depth", type=path_arg, help="the depth PNG of a single pair")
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
    sun.add_argument("path", type=path_arg, help="a frame folder, or a folder of frame folders")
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
    bop_test.add_argument(
        "path", type=path_arg, help="BOP dataset root, split folder (test/) or scene folder"
    )
    bop_test.add_argument("--out", type=path_arg, required=True, help="the COCO folder to write")
    bop_test.add_argument(
        "--all-images", action="store_true", help="every image of the split, not only the targets' images"
    )
    bop_test.add_argument("--overwrite", action="store_true", help="replace an existing output folder")

    fetch = commands.add_parser("fetch", help="download a public dataset, then import it")
    fetch.add_argument("dataset", choices=["nyu-labeled"])
    fetch.add_argument("--to", type=path_arg, help="download folder (default: DATA_DIR/downloads)")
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
    mesh.add_argument("path", type=path_arg)
    mesh.add_argument("--unit", required=True, choices=list(UNITS_M), help="the unit the mesh is written in")
    mesh.add_argument("--up", default="z", choices=list(UP_AXES), help="the mesh's up axis (default z)")
    crop = kinds.add_parser("crop", help="a photographed crop and its mask (BigBird: JPEG + PBM)")
    crop.add_argument("path", type=path_arg, help="the colour image")
    crop.add_argument("--mask", type=path_arg, required=True, help="the object mask image")
    views = kinds.add_parser(
        "views",
        help="BigBird photographs of one object from several cameras: a multi-view sprite",
        description="A folder of BigBird photographs NPk_A.jpg (camera k = 1-5, turntable angle A "
        "degrees), each with its mask NPk_A.pbm beside it or masks/NPk_A_mask.pbm; the cameras' "
        "elevations are 13, 32, 51, 70 and 89 degrees. Placement draws the view nearest the "
        "camera's elevation over the object.",
    )
    views.add_argument("path", type=path_arg, help="the folder of photographs and masks")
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
    bop.add_argument("path", type=path_arg, help="the models folder (obj_000001.ply ..., models_info.json)")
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
    check_source_outside_catalog(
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
    check_source_outside_catalog([args.path, *([args.mask] if args.kind == "crop" else [])], args.data_dir)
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


def add_commands(commands) -> None:
    """This group's commands, on the subparsers ``commands``."""
    _add_planes(commands)
    _add_scenes(commands)
    _add_objects(commands)


HANDLERS = {
    "planes": _planes,
    "scenes": _scenes,
    "import": _import,
    "objects": _objects,
    "fetch": _fetch,
}
"""Command name -> the function running it (returns the exit status)."""
