"""BOP object models as library objects (``scene3d objects import bop``).

A BOP ``models/`` folder holds ``obj_NNNNNN.ply`` meshes in millimetres, coloured per vertex
(LM/LM-O, T-LESS reconstructions) or textured, and ``models_info.json``: per object id (a
decimal string key) its ``diameter`` (mm, the largest distance between two vertices) and its
box (``min_x``, ``size_x`` ...). Each model becomes an object whose category is
``obj_NNNNNN``, the name the BOP test readers give its ground truth, in metres, with the
mesh import's default up axis (z) and its stable poses.

Everything is checked before anything is written: a missing folder or models_info.json, an
id without its entry or file, a mesh without faces or without colours (no vertex colours
and no texture: refused, it would render grey), a diameter that does not match
models_info.json (another unit or another model), or names that do not fit.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from scene3d.errors import InputError, excerpt
from scene3d.io.files import read_json_object, read_yaml
from scene3d.io.names import is_name
from scene3d.io.objects import import_mesh
from scene3d.objects import ObjectAsset

MODEL_FILE = re.compile(r"obj_(\d{6})\.ply")
"""A BOP model's file name: ``obj_000001.ply``."""
INFO_FILE = "models_info.json"
DIAMETER_TOLERANCE = 0.02
"""Largest relative difference accepted between a mesh's diameter and models_info.json's."""


def bop_category(obj_id: int) -> str:
    """The category (and default name) of BOP object ``obj_id``: ``obj_000001``."""
    return f"obj_{obj_id:06d}"


def diameter_m(vertices: np.ndarray) -> float:
    """The largest distance between two of ``vertices`` (N, 3), in their unit."""
    points = np.asarray(vertices, np.float64)
    with contextlib.suppress(QhullError):  # flat or degenerate: all vertices
        points = points[ConvexHull(points).vertices]
    best = 0.0
    for start in range(0, len(points), 512):  # bounded memory for hulls of many vertices
        chunk = points[start : start + 512]
        distances = np.linalg.norm(chunk[:, None, :] - points[None, :, :], axis=2)
        best = max(best, float(distances.max()))
    return best


def model_ids(models_dir: Path) -> list[int]:
    """The ids of the ``obj_NNNNNN.ply`` files in ``models_dir``, ascending."""
    return sorted(int(m.group(1)) for p in models_dir.iterdir() if (m := MODEL_FILE.fullmatch(p.name)))


def read_models_info(models_dir: Path, ids: list[int]) -> dict[int, float]:
    """The diameter in millimetres of each of ``ids`` from ``models_info.json``; InputError naming
    the file when it is missing or malformed or lacks an id or its positive ``diameter``."""
    path = models_dir / INFO_FILE
    if not path.is_file():
        raise InputError(path, "not found: a BOP models folder needs models_info.json beside the meshes")
    info = read_json_object(path)
    diameters = {}
    for obj_id in ids:
        entry = info.get(str(obj_id))
        if not isinstance(entry, dict):
            raise InputError(path, f"has no entry for object id {obj_id} (key {str(obj_id)!r})")
        diameter = entry.get("diameter")
        if (
            isinstance(diameter, bool)
            or not isinstance(diameter, int | float)
            or not 0 < diameter < float("inf")
        ):
            raise InputError(
                path, f"object {obj_id}: 'diameter' must be a positive number, got {excerpt(diameter)}"
            )
        diameters[obj_id] = float(diameter)
    return diameters


def parse_ids(text: str) -> list[int]:
    """``--ids 1,5,8`` as ids; InputError unless every item is a positive integer, once."""
    items = [item.strip() for item in text.split(",")]
    if not all(item.isascii() and item.isdigit() and int(item) > 0 for item in items):
        raise InputError("--ids", f"must be positive integers separated by commas, got {excerpt(text)}")
    ids = [int(item) for item in items]
    if len(set(ids)) != len(ids):
        raise InputError("--ids", f"names an id twice: {excerpt(text)}")
    return ids


def bop_names(names: str | None, ids: list[int]) -> dict[int, str]:
    """Each id's object name: ``obj_NNNNNN`` by default; from ``names`` a comma list in id order
    (as many as ids), or a JSON/YAML file mapping ids to names (every id named; others ignored)."""
    if names is None:
        chosen = {obj_id: bop_category(obj_id) for obj_id in ids}
        where = "--names"
    elif Path(names).suffix.lower() in {".json", ".yaml", ".yml"} or Path(names).is_file():
        where = names
        mapping = read_yaml(Path(names))
        if not isinstance(mapping, dict):
            raise InputError(names, "must map object ids to names, e.g. {1: ape, 5: can}")
        by_id = {}
        for key, value in mapping.items():
            text = str(key).removeprefix("obj_")
            if not (text.isascii() and text.isdigit()):
                raise InputError(names, f"key {excerpt(key)} is not an object id")
            if int(text) in by_id:
                raise InputError(names, f"names object id {int(text)} twice (key {excerpt(key)})")
            by_id[int(text)] = value
        missing = [obj_id for obj_id in ids if obj_id not in by_id]
        if missing:
            raise InputError(names, f"has no name for object id {missing[0]}")
        chosen = {obj_id: by_id[obj_id] for obj_id in ids}
    else:
        where = "--names"
        listed = [item.strip() for item in names.split(",")]
        if len(listed) != len(ids):
            raise InputError(
                "--names",
                f"gives {len(listed)} name(s) for {len(ids)} model(s) (ids {', '.join(map(str, ids))})",
            )
        chosen = dict(zip(ids, listed, strict=True))
    for obj_id, name in chosen.items():
        if not is_name(name):
            raise InputError(
                where,
                f"object {obj_id}: {excerpt(name)} is not a valid name (lowercase letters, digits, '_', '-')",
            )
    if len(set(chosen.values())) != len(chosen):
        raise InputError(where, "gives two models the same name")
    return chosen


def import_bop_models(
    models_dir: Path, names: str | None = None, ids: list[int] | None = None
) -> list[tuple[ObjectAsset, int, float]]:
    """Every model of a BOP models folder (or those of ``ids``) as (asset, BOP id, diameter in
    metres), all checked before any is returned; InputError naming the file at the first problem."""
    models_dir = Path(models_dir)
    if not models_dir.is_dir():
        raise InputError(models_dir, "not a folder (expected BOP models: obj_NNNNNN.ply, models_info.json)")
    present = model_ids(models_dir)
    if ids is None:
        if not present:
            raise InputError(models_dir, "has no BOP models (obj_NNNNNN.ply files)")
        ids = present
    for obj_id in ids:
        if obj_id not in present:
            raise InputError(models_dir / f"{bop_category(obj_id)}.ply", f"not found (--ids names {obj_id})")
    diameters_mm = read_models_info(models_dir, ids)
    chosen = bop_names(names, ids)
    imported = []
    for obj_id in ids:
        path = models_dir / f"{bop_category(obj_id)}.ply"
        asset = import_mesh(path, "mm", chosen[obj_id], bop_category(obj_id))
        if getattr(asset.mesh.visual, "kind", None) not in ("vertex", "face", "texture"):
            raise InputError(path, "has no vertex colours and no texture: it would render grey (refused)")
        measured = diameter_m(asset.mesh.vertices)
        expected = diameters_mm[obj_id] / 1000.0
        if abs(measured - expected) > DIAMETER_TOLERANCE * expected:
            raise InputError(
                path,
                f"its diameter is {measured * 1000:.1f} mm but {INFO_FILE} says {diameters_mm[obj_id]:g} mm: "
                "not in millimetres, or not that model",
            )
        imported.append((asset, obj_id, measured))
    return imported
