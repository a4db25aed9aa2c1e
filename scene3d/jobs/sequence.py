"""``scene3d sequence``: a dataset of one RGB-D video with objects inserted in its world.

The output folder is written whole or not at all (staged beside it, then renamed)::

    OUT/images/000000.png ... one composite per frame (and instances/, depth/ as for images)
    OUT/tracks/000000.jpg     the frame with each track's box and number (unless previews are off)
    OUT/records/000000.json   what the dataset files need of frame 0
    OUT/coco.json             COCO with videos and tracks (see scene3d.writers.video)
    OUT/mot/gt.txt            MOT ground truth
    OUT/bop/...               BOP, one scene, world-to-camera poses per frame
    OUT/preview.mp4, OUT/preview_strip.jpg
    OUT/drift.json            where the poses come from, per frame how far its readings land from
                              the frame before's, and per frame and object the base residual (m)
    OUT/summary.json          frames, objects, tracks, drift and (with odometry on a sequence that
                              has a trajectory) the pose error against it
    OUT/manifest.json         the settings, written last

Frame ``i`` is composited with ``numpy.random.default_rng([seed, 1, i])`` and the objects are
placed with ``default_rng([seed, 0])``, so the bytes do not depend on the number of workers.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scene3d import __version__
from scene3d.errors import InputError
from scene3d.io import catalog
from scene3d.io.files import json_bytes, staged_dir, write_member
from scene3d.io.images import encode_jpeg, read_rgb
from scene3d.io.sequences import read_sequence
from scene3d.io.tum import TUM_INTRINSICS
from scene3d.jobs.engines import make_engine
from scene3d.jobs.generate import MAX_OBJECTS_PER_IMAGE, visibility_summary
from scene3d.pipeline import CompositeParams, Compositor
from scene3d.render import PyrenderRenderer
from scene3d.settings import check_ranges, frames_only_changed, nested, plain, setting
from scene3d.world import (
    PreparedSequence,
    Sequence,
    analyse_sequence,
    frame_composite,
    place_in_world,
    pose_disagreement_m,
    sequence_look,
    with_poses,
)
from scene3d.writers.dataset import (
    DatasetSpec,
    EncodedImage,
    RecordFiles,
    encode_image,
    finish_dataset,
    write_encoded,
)
from scene3d.writers.video import (
    draw_tracks,
    mot_lines,
    preview_strip,
    preview_video,
    video_coco,
    world_camera_entry,
)


@dataclass(frozen=True)
class SequenceConfig:
    """What decides a sequence dataset's bytes: the sequence's own settings and, nested, the
    compositor's (the same tree as a job's ``composite``: blend, colour match, shadows, blur and
    noise, sensor depth, and the placement settings that apply in a world).

    Attributes:
        sequence: the sequence folder (TUM, Redwood/ICL or scene3d format; scene3d.io.sequences).
        trajectory: a trajectory file replacing the sequence's own poses.
        assets: object names (a built-in base name means all its variants).
        per_image: objects placed in the world (each frame shows those in its view).
        seed: the dataset's seed (see the module docstring).
        keyframe_step: every this-many-th frame (and the last) is analysed for surfaces.
        odometry: estimate the poses by RGB-D odometry even where the sequence has a trajectory.
        max_pose_disagreement_m: refuse a sequence whose consecutive frames' readings land further
            apart (median) through the poses.
        camera: the intrinsics of sequences that do not carry them (a key of scene3d.io.tum.TUM_INTRINSICS).
        previews: write the track pictures and the preview video.
        composite: the compositor's settings (scene3d.pipeline.CompositeParams).
    """

    sequence: str
    trajectory: str | None = None
    assets: tuple[str, ...] = ("soda_can",)
    per_image: int = setting(
        4, low=1, high=MAX_OBJECTS_PER_IMAGE, help="objects placed in the world (frames show those in view)"
    )
    seed: int = setting(0, low=0, help="random seed")
    keyframe_step: int = setting(
        5, low=1, high=100_000, help="every this-many-th frame is analysed for surfaces"
    )
    odometry: bool = setting(
        False, help="estimate the poses by RGB-D odometry even where the sequence has some"
    )
    max_pose_disagreement_m: float = setting(
        0.05, low=1e-6, high=100.0,
        help="refuse poses under which consecutive frames' readings land this many metres apart (median)",
    )  # fmt: skip
    camera: str = setting(
        "default", choices=tuple(sorted(TUM_INTRINSICS)),
        help="intrinsics of sequences without their own (TUM's sensors; default the PrimeSense one)",
    )  # fmt: skip
    previews: bool = setting(True, help="write the track pictures and the preview video")
    composite: CompositeParams = nested(CompositeParams)

    def __post_init__(self) -> None:
        object.__setattr__(self, "assets", tuple(self.assets))


@dataclass(frozen=True, eq=False)
class _Prepared:
    """Everything every frame's composite shares."""

    video: PreparedSequence
    spec: DatasetSpec
    params: CompositeParams
    seed: int
    previews: bool


_PREPARED: _Prepared | None = None
_COMPOSITOR: Compositor | None = None


def _start(prepared: _Prepared) -> None:
    global _PREPARED, _COMPOSITOR
    _stop()
    _PREPARED, _COMPOSITOR = prepared, Compositor(PyrenderRenderer(), prepared.params)


def _stop() -> None:
    global _PREPARED, _COMPOSITOR
    if _COMPOSITOR is not None:
        _COMPOSITOR.renderer.close()
    _PREPARED, _COMPOSITOR = None, None


def _frame_task(index: int) -> tuple[EncodedImage, list[float | None]]:
    """Frame ``index`` composited and encoded, and its objects' base residuals."""
    p = _PREPARED
    rng = np.random.default_rng([p.seed, 1, index])
    composite, residuals = frame_composite(p.video, index, _COMPOSITOR, rng)
    encoded = encode_image(index, composite, [p.seed, 1, index], p.spec)
    encoded.record["bop"]["camera"].update(world_camera_entry(np.linalg.inv(p.video.sequence.poses[index])))
    if p.previews:
        encoded.files[f"tracks/{index:06d}.jpg"] = encode_jpeg(
            draw_tracks(composite.rgb, list(composite.annotations))
        )
    return encoded, residuals


def load_sequence(config: SequenceConfig) -> tuple[Sequence, np.ndarray | None]:
    """The sequence with its poses (odometry where it has none or the config asks for it), and
    the trajectory's own poses when odometry replaced them (to measure the pose error by)."""
    if config.camera not in TUM_INTRINSICS:
        raise InputError("--camera", f"unknown camera {config.camera!r} (use {', '.join(TUM_INTRINSICS)})")
    files = read_sequence(
        Path(config.sequence),
        None if config.trajectory is None else Path(config.trajectory),
        TUM_INTRINSICS[config.camera],
    )
    if len(files.frames) < 2:
        raise InputError(config.sequence, f"a sequence needs at least 2 frames, got {len(files.frames)}")
    given = files.poses
    poses = None if config.odometry else given
    sequence = with_poses(list(files.frames), poses, files.sequence_id, config.max_pose_disagreement_m)
    if given is not None and sequence.pose_source != "odometry":
        sequence = dataclasses.replace(sequence, pose_source=files.pose_source)
    return sequence, given if sequence.pose_source == "odometry" else None


def pose_errors(estimated: np.ndarray, reference: np.ndarray) -> dict:
    """Translation (m) and rotation (degrees) error per frame of poses against reference ones,
    both taken relative to their first frame (odometry's world is its first camera)."""
    translations, rotations = [], []
    for a, b in zip(estimated, reference, strict=True):
        relative_a = np.linalg.inv(estimated[0]) @ a
        relative_b = np.linalg.inv(reference[0]) @ b
        difference = np.linalg.inv(relative_b) @ relative_a
        translations.append(float(np.linalg.norm(difference[:3, 3])))
        cosine = np.clip((np.trace(difference[:3, :3]) - 1) / 2, -1, 1)
        rotations.append(float(np.degrees(np.arccos(cosine))))
    return {
        "translation_m": [round(v, 5) for v in translations],
        "rotation_deg": [round(v, 4) for v in rotations],
        "max_translation_m": round(max(translations), 5),
        "max_rotation_deg": round(max(rotations), 4),
    }


def run_sequence(
    config: SequenceConfig, out: Path, workers: int = 1, data: Path | None = None, overwrite: bool = False
) -> dict:
    """Make the sequence dataset of ``config`` in ``out`` (see the module docstring); its summary."""
    check_ranges(config, "config")
    config.composite.check_between("config", "composite.")
    changed = frames_only_changed(config)
    if changed:
        raise InputError("config", f"{changed[0]}: does not apply to a sequence (objects stand in its world)")
    sequence, trajectory = load_sequence(config)
    assets = catalog.load_objects(list(config.assets), data)
    params = config.composite
    world = analyse_sequence(sequence, config.keyframe_step)
    renderer = PyrenderRenderer()
    try:
        rng = np.random.default_rng([config.seed, 0])
        objects = place_in_world(world, sequence, assets, config.per_image, rng, params, renderer)
        if not objects:
            visible = params.visibility
            why = f", {visible[0]:g}-{visible[1]:g} visible in the first keyframe" if visible else ""
            where = "the sequence's support surfaces"
            raise InputError(config.sequence, f"no object could be placed on {where}{why}")
        look = sequence_look(sequence, world, objects, renderer, params)
    finally:
        renderer.close()
    spec = DatasetSpec.for_assets(assets, (sequence.sequence_id,), ("coco", "bop"), config.previews)
    video = PreparedSequence(sequence, world, objects, look)
    prepared = _Prepared(video, spec, params, config.seed, config.previews)
    frames = len(sequence.frames)
    residuals: list[list[float | None]] = [[] for _ in range(frames)]
    engine = make_engine("local", _start, _stop, (prepared,), workers)
    with staged_dir(out, overwrite) as staging:
        try:
            for encoded, frame_residuals in engine.imap_unordered(_frame_task, list(range(frames))):
                write_encoded(staging, encoded)
                residuals[encoded.index] = frame_residuals
        finally:
            engine.close()
        summary = _finish(staging, config, video, trajectory, assets, spec, residuals)
    return summary


def _finish(
    folder: Path,
    config: SequenceConfig,
    video: PreparedSequence,
    trajectory: np.ndarray | None,
    assets: list,
    spec: DatasetSpec,
    residuals: list[list[float | None]],
) -> dict:
    """The whole-dataset files of a finished sequence (see the module docstring)."""
    sequence, world, objects = video.sequence, video.world, video.objects
    records = RecordFiles(folder, len(sequence.frames))
    finish_dataset(
        folder, records, spec, assets, f"scene3d {__version__}: {sequence.sequence_id} with objects inserted"
    )
    first = records.read(0)["coco_image"]
    coco = video_coco(
        json.loads((folder / "coco.json").read_text()), sequence.sequence_id, first["width"], first["height"]
    )
    write_member(folder, "coco.json", json_bytes(coco))
    write_member(folder, "mot/gt.txt", mot_lines(coco).encode())
    if config.previews:
        pictures = [read_rgb(folder / "tracks" / f"{i:06d}.jpg") for i in range(len(sequence.frames))]
        write_member(folder, "preview.mp4", preview_video(pictures))
        write_member(folder, "preview_strip.jpg", encode_jpeg(preview_strip(pictures)))
    disagreement = [0.0] + [
        round(
            pose_disagreement_m(
                sequence.frames[i - 1].load(),
                sequence.frames[i].load(),
                sequence.poses[i - 1],
                sequence.poses[i],
            ),
            5,
        )
        for i in range(1, len(sequence.frames))
    ]
    drift = {
        "pose_source": sequence.pose_source,
        "pose_disagreement_m": disagreement,
        "base_residual_m": [[None if v is None else round(v, 5) for v in frame] for frame in residuals],
    }
    write_member(folder, "drift.json", json_bytes(drift))
    seen = [abs(v) for frame in residuals for v in frame if v is not None]
    tracks = {}
    for annotation in coco["annotations"]:
        tracks.setdefault(annotation["track_id"], []).append(annotation["image_id"])
    summary = {
        "sequence": sequence.sequence_id,
        "frames": len(sequence.frames),
        "pose_source": sequence.pose_source,
        "keyframes": list(world.keyframes),
        "objects_placed": len(objects),
        "objects_asked": config.per_image,
        "tracks": {
            str(t): {"asset": objects[t - 1].asset.name, "frames_visible": len(f)}
            for t, f in sorted(tracks.items())
        },
        "annotations": len(coco["annotations"]),
        "base_residual_m": {
            "median": round(float(np.median(seen)), 5) if seen else None,
            "max": round(float(np.max(seen)), 5) if seen else None,
        },
        "max_pose_disagreement_m": max(disagreement),
    }
    if trajectory is not None:
        summary["pose_error_against_the_trajectory"] = pose_errors(sequence.poses, trajectory)
    if config.composite.visibility is not None:
        first = [a["visib_fract"] for a in records.read(world.keyframes[0])["coco_annotations"]]
        summary["visibility"] = {
            "measured_on_frame": world.keyframes[0],
            **visibility_summary(first, config.composite.visibility),
        }
    if config.composite.light != "overhead":
        summary["light"] = {"asked": config.composite.light, **video.look.light.record()}
    write_member(folder, "summary.json", json_bytes(summary))
    manifest = {
        "scene3d_version": __version__,
        "config": plain(config),
        "counts": {"frames": len(sequence.frames), "annotations": len(coco["annotations"])},
    }
    write_member(folder, "manifest.json", json_bytes(manifest))
    return summary
