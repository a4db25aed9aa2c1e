"""The catalog: built-in and imported scenes and objects.

Built-in scenes live under ``assets/scenes``, built-in objects are made by
:mod:`scene3d.library`; imported ones live in a data folder.

A scene id is lowercase letters, digits, ``_`` and ``-`` (at most 64; see
:mod:`scene3d.io.names`), so an id can never name a path outside the catalog. The data
folder is ``--data-dir``, else ``$SCENE3D_DATA``, else ``$XDG_DATA_HOME/scene3d`` (default
``~/.local/share/scene3d``); imported scenes live in its ``scenes/<id>/`` subfolders, in the
scene folder format, imported objects in ``objects/<name>/`` (see :mod:`scene3d.io.objects`).
"""

from __future__ import annotations

import difflib
import functools
import hashlib
import json
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from tqdm import tqdm

from scene3d.errors import InputError, excerpt
from scene3d.io.files import (
    check_output_dir,
    file_sha256,
    read_json_object,
    read_limited,
    spec_member,
    staged_dir,
    write_member,
)
from scene3d.io.folder import load_scene_folder, write_scene_folder
from scene3d.io.images import MAX_IMAGE_BYTES
from scene3d.io.names import is_name, to_name
from scene3d.io.objects import OBJECT_FILE_FIELD, import_mesh, load_object, save_object
from scene3d.library import BUILTIN_OBJECTS, TEXTURE_VARIANTS
from scene3d.objects import ObjectAsset
from scene3d.scene import Scene

SCENE_MEMBERS = ("color", "depth", "labels")
"""The fields of scene.json that name files of the folder."""


def assets_dir() -> Path:
    """The built-in assets: ``scene3d/assets`` (in a clone a link to the repository's ``assets/``,
    in an installed wheel a copy of its scenes); ``$SCENE3D_ASSETS`` overrides it."""
    override = os.environ.get("SCENE3D_ASSETS")
    return Path(override) if override else (Path(__file__).resolve().parents[1] / "assets").resolve()


def data_dir(explicit: Path | None = None) -> Path:
    """The user's data folder (see the module docstring for the order of precedence);
    InputError if that names something other than a folder."""
    if explicit is not None:
        folder = Path(explicit)
    elif os.environ.get("SCENE3D_DATA"):
        folder = Path(os.environ["SCENE3D_DATA"])
    else:
        folder = Path(os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")) / "scene3d"
    if folder.exists() and not folder.is_dir():
        raise InputError(folder, "the data folder (--data-dir, $SCENE3D_DATA) is not a folder")
    return folder


def _scene_folders(root: Path) -> dict[str, Path]:
    if not root.is_dir():
        return {}
    return {p.name: p for p in sorted(root.iterdir()) if is_name(p.name) and (p / "scene.json").is_file()}


def list_scenes(data: Path | None = None) -> dict[str, Path]:
    """Scene id -> folder for built-in scenes, then imported ones (an import never shadows a built-in)."""
    imported = _scene_folders(data_dir(data) / "scenes")
    builtin = _scene_folders(assets_dir() / "scenes")
    return {**builtin, **{scene_id: path for scene_id, path in imported.items() if scene_id not in builtin}}


def _unknown(ref: str, known: dict[str, Path]) -> InputError:
    near = difflib.get_close_matches(ref, list(known), n=3, cutoff=0.5)
    hint = f"did you mean {', '.join(near)}? " if near else ""
    available = ", ".join(known) or "none"
    if ref.startswith("nyu_"):
        how = (
            "NYU Depth v2 frames are not shipped with scene3d: run `scene3d fetch nyu-labeled` to download "
            "and import the labeled set, or `scene3d import nyu-labeled FILE.mat` if you have it. "
        )
    else:
        how = f"import a scene folder with `scene3d import folder DIR --id {ref}`. "
    return InputError(f"scene {excerpt(ref)}", f"unknown scene id; {how}{hint}Available scenes: {available}")


def resolve_scene(ref: str, data: Path | None = None) -> Path:
    """The folder of a scene given by id or by a path to a scene folder."""
    candidate = Path(ref)
    if os.sep in ref or ref.startswith(".") or (candidate / "scene.json").is_file():
        if not candidate.is_dir():
            raise InputError(candidate, "no such scene folder")
        return candidate
    if not is_name(ref):
        raise InputError(
            f"scene {excerpt(ref)}", "not a valid scene id (lowercase letters, digits, '_' and '-')"
        )
    known = list_scenes(data)
    if ref not in known:
        raise _unknown(ref, known)
    return known[ref]


def load_scene(ref: str, data: Path | None = None) -> Scene:
    """Load a scene by id or folder path."""
    return load_scene_folder(resolve_scene(ref, data))


def import_scene_folder(
    source: Path, scene_id: str, data: Path | None = None, overwrite: bool = False
) -> Path:
    """Validate a scene folder and copy its files unchanged into the catalog under ``scene_id``.

    Each member file is copied to its place relative to the source folder, resolved (so
    ``x/../color.png`` becomes ``color.png``, and scene.json says so), and written through
    the checked path of scene3d.io.files: nothing lands outside the new scene's folder.
    """
    if not is_name(scene_id):
        raise InputError(
            f"scene {excerpt(scene_id)}", "not a valid scene id (lowercase letters, digits, '_' and '-')"
        )
    if scene_id in _scene_folders(assets_dir() / "scenes"):
        raise InputError(f"scene {scene_id!r}", "is a built-in scene id; choose another id")
    source = Path(source)
    load_scene_folder(source)
    spec_path = source / "scene.json"
    spec = read_json_object(spec_path)
    spec["id"] = scene_id
    root = source.resolve()
    members = {key: spec_member(source, spec_path, key, spec[key]) for key in SCENE_MEMBERS if key in spec}
    target = data_dir(data) / "scenes" / scene_id
    with staged_dir(target, overwrite) as staging:
        for key, path in members.items():
            relative = path.relative_to(root)
            spec[key] = relative.as_posix()
            write_member(staging, relative, read_limited(path, MAX_IMAGE_BYTES))
        write_member(staging, "scene.json", (json.dumps(spec, indent=2) + "\n").encode())
    return target


def scene_fingerprint(folder: Path) -> str:
    """A SHA-256 (hex) over a scene folder's scene.json and the files it names: it changes
    whenever the scene does (re-imported, edited)."""
    folder = Path(folder)
    spec_path = folder / "scene.json"
    spec = read_json_object(spec_path)
    digest = hashlib.sha256(f"scene.json {file_sha256(spec_path)}\n".encode())
    for key in SCENE_MEMBERS:
        if key in spec:
            digest.update(f"{key} {file_sha256(spec_member(folder, spec_path, key, spec[key]))}\n".encode())
    return digest.hexdigest()


MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply")
"""The mesh files a folder of objects may hold (see folder_objects)."""


def is_folder_ref(entry: str) -> bool:
    """Whether an object list's entry names a folder of objects (a path: it holds a slash)
    rather than one object of the catalog (a name never does)."""
    return "/" in entry or os.sep in entry


def folder_objects(folder: Path) -> list[tuple[str, Path, bool]]:
    """The objects of a folder, as (name, path, is an object folder), by name: every subfolder
    holding an ``object.json`` (as ``scene3d objects import`` writes them), every mesh file in
    the folder and every other subfolder holding exactly one mesh file at its top (named after the
    subfolder); meshes are read in metres. InputError naming the folder or subfolder otherwise."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "is not a folder of objects (a path names a folder; an object is a name)")
    found: list[tuple[str, Path, bool]] = []
    for entry in sorted(folder.iterdir()):
        if entry.is_dir() and (entry / "object.json").is_file():
            found.append((entry.name, entry, True))
        elif entry.is_dir():
            meshes = sorted(p for p in entry.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
            if len(meshes) != 1:
                raise InputError(
                    entry, f"holds {len(meshes)} mesh files at its top: a subfolder of a folder of objects "
                    "holds one (or is an object folder with object.json)",
                )  # fmt: skip
            found.append((entry.name, meshes[0], False))
        elif entry.suffix.lower() in MESH_SUFFIXES:
            found.append((entry.stem, entry, False))
    if not found:
        raise InputError(folder, f"holds no object (object folders, or meshes {', '.join(MESH_SUFFIXES)})")
    for name, path, _ in found:
        if not is_name(name):
            raise InputError(
                path, f"{excerpt(name)} is not usable as an object name ({to_name(name)!r} would be)"
            )
    return found


def _folder_fingerprint(folder: Path) -> str:
    """A SHA-256 (hex) over every file under a folder of objects (names and bytes)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
        digest.update(f"{path.relative_to(folder).as_posix()} {file_sha256(path)}\n".encode())
    return digest.hexdigest()


def object_fingerprint(name: str, data: Path | None = None) -> str:
    """``built-in`` for a built-in object (made by this version's code), else a SHA-256 (hex)
    over the imported object's object.json and its model or sprite; for a folder of objects, over
    every file in it."""
    if is_folder_ref(name):
        return _folder_fingerprint(Path(name))
    if name in TEXTURE_VARIANTS or name in _builtin_object_names():
        return "built-in"
    folder = _imported_objects(data)[name]
    spec_path = folder / "object.json"
    spec = read_json_object(spec_path)
    model = spec_member(folder, spec_path, OBJECT_FILE_FIELD, spec.get(OBJECT_FILE_FIELD))
    return hashlib.sha256(
        f"object.json {file_sha256(spec_path)}\nfile {file_sha256(model)}\n".encode()
    ).hexdigest()


def object_folder(name: str, data: Path | None = None) -> Path | None:
    """The catalog folder of an imported object, or the folder a folder of objects is (None for a
    built-in or unknown object)."""
    if is_folder_ref(name):
        return Path(name)
    if name in TEXTURE_VARIANTS or name in _builtin_object_names():
        return None
    return _imported_objects(data).get(name)


def _builtin_object_names() -> dict[str, tuple[str, int]]:
    """Built-in asset name (``soda_can_0``) -> (library maker name, texture variant)."""
    return {f"{base}_{v}": (base, v) for base, count in TEXTURE_VARIANTS.items() for v in range(count)}


def _imported_objects(data: Path | None) -> dict[str, Path]:
    root = data_dir(data) / "objects"
    if not root.is_dir():
        return {}
    return {p.name: p for p in sorted(root.iterdir()) if is_name(p.name) and (p / "object.json").is_file()}


def list_objects(data: Path | None = None) -> dict[str, str]:
    """Object name -> where it comes from ("built-in" or its folder), built-ins first."""
    builtin = {name: "built-in" for name in _builtin_object_names()}
    imported = {name: str(path) for name, path in _imported_objects(data).items() if name not in builtin}
    return {**builtin, **imported}


@functools.cache
def builtin_object(base: str, variant: int) -> ObjectAsset:
    """A built-in object (``soda_can``, variant 0), built once per process: the library is a pure
    function of its arguments, and building the textures takes a noticeable part of a second."""
    return BUILTIN_OBJECTS[base](variant)


def load_objects(names: list[str], data: Path | None = None) -> list[ObjectAsset]:
    """Assets by name; a built-in base name (``soda_can``) stands for all its texture variants, a
    path for every object of that folder (folder_objects)."""
    builtin = _builtin_object_names()
    imported = _imported_objects(data)
    assets: list[ObjectAsset] = []
    for name in names:
        if is_folder_ref(name):
            assets.extend(
                load_object(path) if is_object else import_mesh(path, "m", object_name, object_name)
                for object_name, path, is_object in folder_objects(Path(name))
            )
        elif name in TEXTURE_VARIANTS:
            assets.extend(builtin_object(name, v) for v in range(TEXTURE_VARIANTS[name]))
        elif name in builtin:
            assets.append(builtin_object(*builtin[name]))
        elif name in imported:
            assets.append(load_object(imported[name]))
        else:
            known = [*TEXTURE_VARIANTS, *builtin, *imported]
            near = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
            hint = f"did you mean {', '.join(near)}? " if near else ""
            raise InputError(
                f"object {excerpt(name)}",
                f"unknown object; {hint}see `scene3d objects list`, or add one with `scene3d objects import`",
            )
    if not assets:
        raise InputError("objects", "the object list is empty")
    return assets


def object_target(name: str, data: Path | None = None, overwrite: bool = False) -> Path:
    """The catalog folder an imported object ``name`` goes to; InputError if the name is
    invalid or built-in, or (without ``overwrite``) already taken."""
    if not is_name(name):
        raise InputError(
            f"object {excerpt(name)}", "not a valid name (lowercase letters, digits, '_' and '-')"
        )
    if name in _builtin_object_names() or name in TEXTURE_VARIANTS:
        raise InputError(f"object {name!r}", "is a built-in object name; choose another name")
    target = data_dir(data) / "objects" / name
    check_output_dir(target, overwrite)
    return target


def import_object(
    asset: ObjectAsset, source: dict, data: Path | None = None, overwrite: bool = False
) -> Path:
    """Store an imported asset in the catalog under its name."""
    target = object_target(asset.name, data, overwrite)
    with staged_dir(target, overwrite) as staging:
        save_object(asset, staging, source)
    return target


def object_name_from(path: Path) -> str:
    """A valid object name made from a file name: ``Honey Bunches.JPG`` -> ``honey_bunches``."""
    return to_name(Path(path).stem, "object")


def import_scenes(
    scenes: Iterable[Scene], data: Path | None = None, overwrite: bool = False, total: int | None = None
) -> list[str]:
    """Write scenes (from any reader) into the catalog, one complete folder each; their ids.

    Each scene is staged and renamed into place on its own, so an interrupted import
    keeps the scenes finished before it and no partial one.
    """
    builtin = _scene_folders(assets_dir() / "scenes")
    written = []
    with tqdm(
        total=total, unit="scene", disable=not sys.stderr.isatty() or (total or 0) < 2, file=sys.stderr
    ) as bar:
        for scene in scenes:
            if not is_name(scene.scene_id) or scene.scene_id in builtin:
                raise InputError(
                    f"scene {excerpt(scene.scene_id)}", "not usable as a catalog id (invalid or built-in)"
                )
            with staged_dir(data_dir(data) / "scenes" / scene.scene_id, overwrite) as staging:
                write_scene_folder(scene, staging)
            written.append(scene.scene_id)
            bar.update()
    return written
