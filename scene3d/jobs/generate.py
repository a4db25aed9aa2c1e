"""Dataset generation: many composites over many scenes, in parallel, resumable.

A job is a :class:`JobConfig`; its output folder holds ``job.json`` (the config, and the
content hash of every scene and imported object it uses) from the start, one record per
finished image (see scene3d.writers.dataset), and, once every image is done, the dataset
files, ``summary.json`` and last ``manifest.json``. A folder without ``manifest.json`` is an
unfinished job: ``resume=True`` finishes it, after checking that the config and every input
are unchanged, and redoes each image whose files are missing or damaged.

The output folder must not hold, or lie inside, any of the job's inputs. With ``overwrite``,
a folder that is not empty is replaced only by a complete new dataset: the job runs in a
staging folder beside it, and the old one is deleted once the new one is in place.

Image ``i`` uses the random generator ``numpy.random.default_rng([seed, i])`` and the
scene ``usable[i % len(usable)]`` (the job's scenes that have a support surface, in
order), so its bytes do not depend on the number of workers, on the engine (local
processes or Ray, see scene3d.jobs.engines), on the order images finish in, or on
interruptions. Workers compute and encode images; this process writes every file.
"""

from __future__ import annotations

import collections
import dataclasses
import fnmatch
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from scene3d import __version__
from scene3d.baseline.paste import ObjectView, PasteParams, object_views, parse_variant, paste_composite
from scene3d.composite import Composite
from scene3d.errors import InputError, excerpt
from scene3d.geometry import SceneGeometry
from scene3d.io import catalog
from scene3d.io.analyses import analysed_scene, prepared_scene
from scene3d.io.files import (
    check_apart,
    folder_is_empty,
    json_bytes,
    make_folder,
    read_json,
    read_settings,
    staged_dir,
    write_member,
)
from scene3d.jobs.engines import make_engine
from scene3d.objects import ObjectAsset
from scene3d.pipeline import CompositeParams, Compositor, PreparedScene
from scene3d.render import PyrenderRenderer
from scene3d.scene import Scene
from scene3d.settings import changed_keys, check_ranges, from_mapping, nested, plain, setting, user_settings
from scene3d.timing import stage
from scene3d.writers.dataset import (
    FORMATS,
    DatasetSpec,
    EncodedImage,
    RecordFiles,
    encode_image,
    finish_dataset,
    record_path,
    write_encoded,
)

MAX_OBJECTS_PER_IMAGE = 1000
"""Most objects one composite may ask for (far more than an image holds: placement stops when
no spot is left, see CompositeParams.rejection_budget)."""
MAX_IMAGES = 10**7
"""Most composites one job makes (its records and summary are held in memory)."""
MAX_WORKERS = 256
"""Most worker processes one job starts."""


@dataclass(frozen=True)
class JobConfig:
    """Everything that decides a dataset's bytes (and nothing that does not, such as workers):
    the job's own settings and, nested, those of the stages (the YAML job file is this tree).

    Attributes:
        scenes: scene ids, scene folders, or shell patterns over catalog ids (``nyu_kitchen_*``).
        assets: object names; a built-in base name (``soda_can``) means all its variants.
        images: composites to make.
        per_image: objects asked for in each composite.
        seed: the job's seed (see the module docstring).
        formats: annotation formats besides COCO (see scene3d.writers.dataset.FORMATS).
        previews: write preview pictures with boxes.
        method: "3d" (the compositor) or a 2D baseline variant such as "SP-BL-SS" (see
            scene3d.baseline.paste; then ``paste`` applies, ``composite`` does not).
        distractors: object names (as ``assets``) or folders of objects (paths, see
            scene3d.io.catalog.folder_objects) placed unannotated in every image, as many as
            ``composite.distractors_per_image`` (3D compositor only; see scene3d.pipeline.Compositor).
        composite: the 3D compositor's settings (scene3d.pipeline.CompositeParams).
        paste: the 2D baseline's settings (scene3d.baseline.paste.PasteParams).
    """

    scenes: tuple[str, ...]
    assets: tuple[str, ...] = ("soda_can",)
    images: int = setting(1, low=1, high=MAX_IMAGES)
    per_image: int = setting(4, low=1, high=MAX_OBJECTS_PER_IMAGE, help="objects per composite")
    seed: int = setting(0, low=0, help="random seed; image i uses the seed (SEED, i)")
    formats: tuple[str, ...] = setting(
        ("coco",), help=f"comma-separated annotation formats among {', '.join(FORMATS)} (COCO is always "
        "written)",
    )  # fmt: skip
    previews: bool = setting(True, help="write preview pictures with boxes")
    method: str = setting(
        "3d", help="3d (the compositor) or a 2D baseline variant such as SP-BL-SS (see `compare`)"
    )
    distractors: tuple[str, ...] = setting(
        (), frames_only=True,
        help="comma-separated object names, or folders of objects (a path: object folders or meshes "
        "in metres), placed in every image as unannotated clutter and occluders (their count: "
        "--distractors-per-image)",
    )  # fmt: skip
    composite: CompositeParams = nested(CompositeParams)
    paste: PasteParams = nested(PasteParams, option_prefix="paste")

    def __post_init__(self) -> None:
        for name in ("scenes", "assets", "formats", "distractors"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def validate(self, where: str, between: bool = True) -> None:
        """InputError (about ``where``, the config file or the command line) for bad values; with
        ``between``, also for settings that contradict one another (checked once a job file's
        values and the command line's options are merged)."""

        def fail(key: str, reason: str) -> None:
            raise InputError(where, f"{key}: {reason}")

        if not self.scenes:
            fail("scenes", "no scene given")
        if not self.assets:
            fail("assets", "no object given")
        check_ranges(self, where)
        if between:
            self.composite.check_between(where, "composite.")
        unknown = sorted(set(self.formats) - set(FORMATS))
        if unknown:
            fail("formats", f"unknown format(s) {', '.join(unknown)} (use {', '.join(FORMATS)})")
        if self.method != "3d":
            try:
                parse_variant(self.method)
            except InputError as error:
                fail("method", f"{error.reason}, or 3d")
            if self.distractors:
                fail("distractors", "the 2D method pastes no distractors (use --method 3d)")
            changed = changed_keys(self.composite, CompositeParams())
            if changed:
                fail(f"composite.{changed[0]}", "a 3D compositor setting; the 2D method takes only paste.*")
        both = sorted(set(self.distractors) & set(self.assets))
        if both:
            fail("distractors", f"{', '.join(both)} is also an annotated object (in assets)")

    def to_json(self) -> dict:
        """The config as plain JSON values (the job file's tree)."""
        return plain(self)


RENAMED_KEYS = {
    "objects_per_image": "per_image",
    "blend": "composite.blend",
    "upright": "composite.placement.upright",
    "positions": "composite.placement.positions",
    "colour_match": "composite.colour_match",
    "hole_policy": "composite.occlusion.hole_policy",
    "scene_occlusion": "composite.occlusion.scene_occlusion",
    "min_visib_fract": "composite.min_visible",
    "max_overlap": "composite.max_overlap (and paste.max_overlap for a 2D method)",
    "shadow_strength": "composite.shadow",
    "sensor_effects": "composite.blur_noise",
    "sensor_depth": "composite.sensor_depth",
    "antialias": "composite.antialias",
}
"""The flat keys of earlier job files -> where the setting is in the tree (refused, named)."""

_LIST_KEYS = ("scenes", "assets", "formats", "distractors")


def read_config(path: Path) -> dict:
    """The settings of a YAML job file, every key and value checked (InputError naming the file),
    also those a command-line flag will override: a mistake in the file is never hidden."""
    fields = {f.name for f in dataclasses.fields(JobConfig)}
    placed = {item.name: item.key for item in user_settings(JobConfig) if len(item.path) > 1}
    values = read_settings(path, fields | set(RENAMED_KEYS) | set(placed), "job settings", shown=fields)
    for key in values:
        if key in RENAMED_KEYS and key not in fields:
            new = RENAMED_KEYS[key]
            raise InputError(path, f"{key}: is now {new} (the job file is a tree, see docs/cli.md)")
        if key in placed and key not in fields:
            raise InputError(
                path, f"{key}: belongs at {placed[key]} (the job file is a tree, see docs/cli.md)"
            )
    for key in _LIST_KEYS:
        if isinstance(values.get(key), str):
            values[key] = [item.strip() for item in values[key].split(",") if item.strip()]
    # every value now; the rules between settings once the command line's options are in
    config = from_mapping(JobConfig, {"scenes": ["(given on the command line)"], **values}, str(path))
    config.validate(str(path), between=False)
    return values


def make_config(values: dict, where: str) -> JobConfig:
    """A validated JobConfig from settings (YAML values or command-line flags), typed by
    scene3d.settings.from_mapping; InputError naming ``where`` and the key."""
    if "scenes" not in values:
        raise InputError(where, "scenes: no scene given")
    config = from_mapping(JobConfig, values, where)
    config.validate(where)
    return config


def expand_scenes(refs: tuple[str, ...], data: Path | None) -> tuple[str, ...]:
    """Scene references with shell patterns replaced by the catalog ids they match (sorted);
    a reference to a folder already named (by id or path) is left out."""
    expanded: dict[Path, str] = {}
    for ref in refs:
        if any(ch in ref for ch in "*?["):
            matches = sorted(fnmatch.filter(catalog.list_scenes(data), ref))
            if not matches:
                raise InputError(excerpt(ref), "matches no scene in the catalog (see `scene3d scenes list`)")
        else:
            matches = [ref]
        for match in matches:
            expanded.setdefault(catalog.resolve_scene(match, data).resolve(), match)
    return tuple(expanded.values())


def input_folders(refs: tuple[str, ...], assets: tuple[str, ...], data: Path | None) -> list[Path]:
    """The folders a job reads: its scenes' and its imported objects'."""
    objects = (catalog.object_folder(name, data) for name in assets)
    return [*(catalog.resolve_scene(ref, data) for ref in refs), *(f for f in objects if f is not None)]


def _fingerprints(refs: tuple[str, ...], assets: tuple[str, ...], data: Path | None) -> dict:
    """The content hash of every scene and object of a job (see catalog.scene_fingerprint)."""
    return {
        "scenes": {ref: catalog.scene_fingerprint(catalog.resolve_scene(ref, data)) for ref in refs},
        "objects": {name: catalog.object_fingerprint(name, data) for name in assets},
    }


@dataclass(eq=False)
class _UsableScene:
    """An analysed scene with a support surface; ``prepared`` (3D compositor only) is made at
    its first image, so a job's scene checks before the first image only analyse."""

    scene: Scene
    geometry: SceneGeometry
    prepared: PreparedScene | None = None


@dataclass(frozen=True)
class _UnusableScene:
    scene_id: str
    reason: str


SCENES_KEPT = 4
"""Analysed scenes a worker keeps: memory stays flat over any number of scenes."""


class _Worker:
    """What one process keeps between images: the assets, its renderer, analysed scenes."""

    def __init__(self, config: JobConfig, data: Path | None) -> None:
        self.config = config
        self.data = data
        self.assets: list[ObjectAsset] = catalog.load_objects(list(config.assets), data)
        self.distractors = (
            tuple(catalog.load_objects(list(config.distractors), data)) if config.distractors else ()
        )
        if config.method == "3d":
            for asset in (*self.assets, *self.distractors):  # stable poses, once per worker
                asset.resting_poses  # noqa: B018
        self.compositor: Compositor | None = None
        self.scenes: collections.OrderedDict[str, _UsableScene | _UnusableScene] = collections.OrderedDict()
        self.views: dict[str, tuple[ObjectView, ...]] = {}

    def prepare(self, ref: str) -> _UsableScene | _UnusableScene:
        """The analysed scene, or why it has nowhere to place objects. The last
        SCENES_KEPT analysed scenes are kept (images come grouped by scene)."""
        if ref in self.scenes:
            self.scenes.move_to_end(ref)
            return self.scenes[ref]
        scene = catalog.load_scene(ref, self.data)
        with stage("planes"):
            try:
                geometry = analysed_scene(scene)
            except InputError as error:
                prepared = _UnusableScene(scene.scene_id, error.reason)
            else:
                prepared = _UsableScene(scene, geometry)
        self.scenes[ref] = prepared
        while len(self.scenes) > SCENES_KEPT:
            self.scenes.popitem(last=False)
        return prepared

    def prepared(self, usable: _UsableScene) -> PreparedScene:
        """The scene prepared for the 3D compositor, made (or read from the cache) once."""
        if usable.prepared is None:
            with stage("planes"):
                usable.prepared = prepared_scene(usable.scene, usable.geometry, self.config.composite)
        return usable.prepared

    def spec(self, scene_ids: tuple[str, ...]) -> DatasetSpec:
        return DatasetSpec.for_assets(self.assets, scene_ids, self.config.formats, self.config.previews)

    def make_image(self, index: int, ref: str, scene_ids: tuple[str, ...]) -> EncodedImage:
        """Composite image ``index`` on scene ``ref``, encoded as the dataset's files."""
        prepared = self.prepare(ref)
        assert isinstance(prepared, _UsableScene), "only usable scenes get images"
        if self.compositor is None:
            self.compositor = Compositor(PyrenderRenderer(), self.config.composite, self.distractors)
        seed = [self.config.seed, index]
        rng = np.random.default_rng(seed)
        if self.config.method == "3d":
            composite = self.compositor.make(self.prepared(prepared), self.assets, self.config.per_image, rng)
        else:
            composite = self.paste(prepared, rng)
        with stage("encode"):
            return encode_image(index, composite, seed, self.spec(scene_ids))

    def paste(self, prepared: _UsableScene, rng: np.random.Generator) -> Composite:
        """A 2D baseline composite: objects drawn uniformly, pasted as the config's variant."""
        for asset in self.assets:
            if asset.name not in self.views:
                self.views[asset.name] = object_views(asset, self.compositor.renderer)
        draws = rng.integers(len(self.assets), size=self.config.per_image)
        targets = prepared.geometry.targets
        return paste_composite(
            prepared.scene,
            [s.mask for s in targets],
            [s.kind for s in targets],
            [self.views[self.assets[int(d)].name] for d in draws],
            parse_variant(self.config.method),
            rng,
            self.config.paste,
        )

    def close(self) -> None:
        if self.compositor is not None:
            self.compositor.renderer.close()
            self.compositor = None


_WORKER: _Worker | None = None
"""This process's worker (engines set it up once per process)."""


def _start_worker(config: JobConfig, data: Path | None) -> None:
    global _WORKER
    _stop_worker()
    _WORKER = _Worker(config, data)


def _stop_worker() -> None:
    global _WORKER
    if _WORKER is not None:
        _WORKER.close()
        _WORKER = None


def _check_scene(task: tuple[str, bool]) -> tuple[str, str | None]:
    """The scene's id, and why it is unusable (None if it is usable). With ``task`` = (ref,
    True), a usable scene is also prepared for the 3D compositor, once for all workers: they
    read the preparation from the cache (scene3d.io.analyses) rather than each making it."""
    ref, prepare_now = task
    prepared = _WORKER.prepare(ref)
    if isinstance(prepared, _UnusableScene):
        return prepared.scene_id, prepared.reason
    if prepare_now and _WORKER.config.method == "3d":
        _WORKER.prepared(prepared)
    return prepared.scene.scene_id, None


def _image_task(task: tuple[int, str, tuple[str, ...]]) -> EncodedImage:
    return _WORKER.make_image(*task)


def _remove_partial_files(out: Path) -> None:
    """Delete the temporary files a killed run left (atomic writes leave ``.name.XXXX``)."""
    for path in out.rglob(".*"):
        if path.is_file():
            path.unlink()


def _check_resumable(job_file: Path, config: JobConfig, inputs: dict) -> None:
    """InputError unless ``job_file`` was written for this config and these inputs."""
    try:
        started = read_json(job_file)
    except InputError as error:
        raise InputError(
            job_file, f"{error.reason}; the job cannot be resumed, start again with --overwrite"
        ) from None
    started = started if isinstance(started, dict) else {}
    if {key: started.get(key) for key in ("scene3d_version", "config")} != _job_json(config):
        raise InputError(job_file, "was written for a different config; resume with the same settings")
    recorded = started.get("inputs") if isinstance(started.get("inputs"), dict) else {}
    for kind, what in (("scenes", "scene"), ("objects", "object")):
        hashes = recorded.get(kind) if isinstance(recorded.get(kind), dict) else {}
        for name, digest in inputs[kind].items():
            if hashes.get(name) != digest:
                raise InputError(
                    f"{what} {name}",
                    "is not what the job started with (its files changed since), so a resumed dataset "
                    "would mix two versions of it; start again with --overwrite",
                )


def _prepare_output(out: Path, config: JobConfig, inputs: dict, resume: bool, bop_records: bool) -> list:
    """Make ``out`` ready for the job and return, per image, the brief of its intact record
    (resume) or None (to be made). A resumed job's damaged or incomplete images lose their
    records, and its manifest is removed until the job is finished again."""
    job_file = out / "job.json"
    if resume:
        if not job_file.is_file():
            raise InputError(out, "has no job.json, so there is no job to resume")
        _check_resumable(job_file, config, inputs)
        _check_layout(out)
        stored = RecordFiles(out, config.images)
        records = [stored.checked(index, bop_records) for index in range(config.images)]
        _remove_partial_files(out)
        (out / "manifest.json").unlink(missing_ok=True)
        for index, record in enumerate(records):
            if record is None:
                record_path(out, index).unlink(missing_ok=True)
        return [None if record is None else _Brief.of(record) for record in records]
    if not folder_is_empty(out):
        hint = "pass --resume to finish it" if job_file.is_file() else "pass --overwrite to replace it"
        raise InputError(out, f"already exists and is not empty ({hint})")
    make_folder(out)
    write_member(out, "job.json", json_bytes({**_job_json(config), "inputs": inputs}))
    return [None] * config.images


_FILE_SUFFIXES = (".json", ".png", ".jpg", ".txt", ".xml", ".yaml", ".ply")
"""What the dataset's files end with: a folder so named stands where a file belongs."""


def _check_layout(out: Path) -> None:
    """InputError naming the first thing in a dataset to resume that the job could never write
    over: ``records`` that is not a folder, or a folder named like one of its files."""
    records = out / "records"
    if records.exists() and not records.is_dir():
        raise InputError(records, "is not a folder; remove it and --resume again (its images are redone)")
    for folder in sorted(p for p in out.rglob("*") if p.is_dir() and not p.is_symlink()):
        if folder.suffix.lower() in _FILE_SUFFIXES:
            raise InputError(folder, "is a folder where the dataset keeps a file; remove it, then --resume")


def _job_json(config: JobConfig) -> dict:
    return {"scene3d_version": __version__, "config": config.to_json()}


def writes_in_place(out: Path, resume: bool, overwrite: bool) -> bool:
    """Whether a job writes straight into ``out`` (where ``--resume`` can finish it) rather
    than into a staging folder beside it: all jobs but an overwrite of a folder not empty."""
    return resume or not overwrite or folder_is_empty(out)


@dataclass(frozen=True)
class _Brief:
    """What the summary and the manifest need of one image (its record stays on disk)."""

    index: int
    scene_id: str
    seed: list[int]
    objects_placed: int
    shortfall_reason: str | None
    placement_refusals: dict[str, int]
    category_ids: tuple[int, ...]
    visible_fractions: tuple[float, ...]
    distractors: int
    light: dict | None

    @classmethod
    def of(cls, record: dict) -> _Brief:
        return cls(
            record["index"],
            record["scene_id"],
            record["seed"],
            record["objects_placed"],
            record["shortfall_reason"],
            record["placement_refusals"],
            tuple(a["category_id"] for a in record["coco_annotations"]),
            tuple(a["visib_fract"] for a in record["coco_annotations"]),
            record.get("distractors_placed", 0),
            record.get("light"),
        )


def visibility_summary(fractions: list[float], asked: tuple[float, float]) -> dict:
    """The visible fractions reached against the range asked: counts per tenth (``0.3-0.4``
    holds 0.3 up to 0.4; 1.0 in the last) and the share inside the range."""
    tenths = Counter(min(int(f * 10), 9) for f in fractions)
    inside = sum(asked[0] <= f <= asked[1] for f in fractions)
    return {
        "asked": list(asked),
        "objects": len(fractions),
        "in_range": inside,
        "in_range_share": round(inside / len(fractions), 4) if fractions else None,
        "histogram": {f"{t / 10:.1f}-{(t + 1) / 10:.1f}": tenths.get(t, 0) for t in range(10)},
    }


def _summary(records: list[_Brief], spec: DatasetSpec, config: JobConfig, skipped: dict[str, str]) -> dict:
    per_category: Counter[str] = Counter()
    names = {index + 1: name for index, name in enumerate(spec.categories)}
    for record in records:
        per_category.update(names[c] for c in record.category_ids)
    shortfalls = Counter(
        r.shortfall_reason.split(": ", 1)[-1] for r in records if r.shortfall_reason is not None
    )
    refusals: Counter[str] = Counter()
    for record in records:
        refusals.update(record.placement_refusals)
    summary = {
        "images": len(records),
        "objects_asked": len(records) * config.per_image,
        "objects_placed": sum(r.objects_placed for r in records),
        "instances": sum(per_category.values()),
        "instances_per_category": dict(sorted(per_category.items())),
        "images_per_scene": dict(sorted(Counter(r.scene_id for r in records).items())),
        "images_short_of_objects": sum(shortfalls.values()),
        "shortfall_reasons": dict(sorted(shortfalls.items())),
        "positions_refused": dict(sorted(refusals.items())),
        "scenes_skipped": dict(sorted(skipped.items())),
    }
    if config.distractors:
        summary["distractors_asked"] = len(records) * config.composite.distractors_per_image
        summary["distractors_placed"] = sum(r.distractors for r in records)
    lit = [r for r in records if r.light is not None]
    if lit:
        summary["light"] = {
            "asked": config.composite.light,
            "images_by_kind": dict(sorted(Counter(r.light["kind"] for r in lit).items())),
            "per_scene": {r.scene_id: r.light["source"] for r in sorted(lit, key=lambda r: r.scene_id)},
        }
    if config.composite.visibility is not None and config.method == "3d":
        fractions = [f for r in records for f in r.visible_fractions]
        summary["visibility"] = visibility_summary(fractions, config.composite.visibility)
    return summary


@dataclass(frozen=True)
class Execution:
    """How a job runs, which never changes its bytes.

    Attributes:
        workers: processes computing images.
        engine: local processes or Ray (see scene3d.jobs.engines.ENGINES).
        address: the Ray cluster to join (None: a new local one, or "auto").
        progress: show a progress bar (None: when stderr is a terminal).
    """

    workers: int = 1
    engine: str = "local"
    address: str | None = None
    progress: bool | None = None


@dataclass(frozen=True, eq=False)
class _Job:
    """A job's config with its inputs resolved once: scene references, objects, data folder."""

    config: JobConfig
    refs: tuple[str, ...]
    assets: list[ObjectAsset]
    data: Path | None
    execution: Execution


def generate(
    config: JobConfig,
    out: Path,
    execution: Execution = Execution(),
    resume: bool = False,
    overwrite: bool = False,
    data: Path | None = None,
) -> dict:
    """Run a dataset job into ``out`` and return its summary (see the module docstring).

    ``execution`` says how the images are computed (processes or Ray; workers only compute,
    this process writes every file). InputError before anything is written if a scene or
    object cannot be loaded, no scene has a support surface, two scenes share an id, or ``out``
    holds or lies in an input; JobError if the disk refuses a file (what was written is
    complete: resume later, or, for an overwrite, ``out`` is as it was).
    """
    config.validate("config")
    refs = expand_scenes(config.scenes, data)
    assets = catalog.load_objects(list(config.assets), data)
    if config.distractors:  # every name known and none annotated, before anything is written
        annotated = {a.category for a in assets}
        for distractor in catalog.load_objects(list(config.distractors), data):
            if distractor.category in annotated:
                raise InputError(
                    "distractors",
                    f"{distractor.name} has the category {distractor.category!r} of an annotated object "
                    "(a distractor must be what the detector is not asked to find)",
                )
    check_apart(out, input_folders(refs, (*config.assets, *config.distractors), data))
    job = _Job(config, refs, assets, data, execution)
    if writes_in_place(out, resume, overwrite):
        return _generate_into(Path(out), resume, job)
    with staged_dir(out, overwrite=True) as staging:
        return _generate_into(staging, False, job)


def _generate_into(out: Path, resume: bool, job: _Job) -> dict:
    """The job of :func:`generate`, written into the folder ``out``."""
    config, refs, data, run = job.config, job.refs, job.data, job.execution
    runner = make_engine(run.engine, _start_worker, _stop_worker, (config, data), run.workers, run.address)
    try:
        # several workers: each scene is analysed and prepared by one, at the same time as the
        # others, and read from the cache by the rest (one worker prepares a scene at its first image)
        checks = runner.map(_check_scene, [(ref, run.workers > 1 or run.engine == "ray") for ref in refs])
        skipped = {scene_id: reason for scene_id, reason in checks if reason is not None}
        usable = [ref for ref, (_, reason) in zip(refs, checks, strict=True) if reason is None]
        if len(refs) == 1 and not usable:
            raise InputError(refs[0], skipped[checks[0][0]])
        if not usable:
            reasons = "; ".join(f"{scene_id}: {reason}" for scene_id, reason in skipped.items())
            raise InputError("scenes", f"no usable scene ({reasons})")
        first: dict[str, str] = {}
        for ref, (scene_id, _) in zip(refs, checks, strict=True):
            if first.setdefault(scene_id, ref) != ref:
                raise InputError(
                    ref,
                    f"has the id {scene_id!r}, as {first[scene_id]} has: a job's scenes need distinct ids",
                )
        scene_ids = tuple(scene_id for scene_id, _ in checks)
        inputs = _fingerprints(refs, (*config.assets, *config.distractors), data)
        done = _prepare_output(out, config, inputs, resume, "bop" in config.formats)
        # grouped by scene, so each worker analyses a scene once per group (the bytes do not
        # depend on the order)
        order = sorted(range(config.images), key=lambda i: (i % len(usable), i))
        tasks = [(i, usable[i % len(usable)], scene_ids) for i in order if done[i] is None]
        show = sys.stderr.isatty() if run.progress is None else run.progress
        with tqdm(
            total=config.images, initial=config.images - len(tasks), unit="image", disable=not show
        ) as bar:
            for encoded in runner.imap_unordered(_image_task, tasks):
                with stage("write"):
                    done[encoded.index] = _Brief.of(write_encoded(out, encoded))
                bar.update()
    except BaseException:
        runner.close(abort=True)
        raise
    runner.close()
    return _finish(out, config, job.assets, scene_ids, done, skipped)


def _finish(
    out: Path,
    config: JobConfig,
    assets: list[ObjectAsset],
    scene_ids: tuple[str, ...],
    done: list[_Brief],
    skipped: dict[str, str],
) -> dict:
    """Write the dataset files, the summary and the manifest (last) of a job whose images are done."""
    spec = DatasetSpec.for_assets(assets, scene_ids, config.formats, config.previews)
    finish_dataset(
        out, RecordFiles(out, len(done)), spec, assets, f"scene3d {__version__}: {len(done)} composites"
    )
    summary = _summary(done, spec, config, skipped)
    write_member(out, "summary.json", json_bytes(summary))
    manifest = {
        **_job_json(config),
        "seeds": "image i: numpy.random.default_rng([config.seed, i])",
        "scenes": list(scene_ids),
        "images": [
            {"index": r.index, "scene_id": r.scene_id, "seed": r.seed, "objects": len(r.category_ids)}
            for r in done
        ],
        "counts": {k: summary[k] for k in ("images", "objects_asked", "objects_placed", "instances")},
    }
    write_member(out, "manifest.json", json_bytes(manifest))
    return summary
