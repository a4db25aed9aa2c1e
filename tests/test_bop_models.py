"""`scene3d objects import bop`: BOP model folders into the object library, every problem one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scene3d.io.bop_models import diameter_m
from scene3d.io.catalog import load_objects

from tests_support import run_cli

CUBE_MM = 40.0
CUBE_DIAMETER_MM = CUBE_MM * np.sqrt(3.0)


def _cube_ply(path: Path, colour: tuple[int, int, int] | None = (30, 160, 40)) -> None:
    """A CUBE_MM cube in millimetres as binary PLY, coloured per vertex (uncoloured if None)."""
    mesh = trimesh.creation.box((CUBE_MM, CUBE_MM, CUBE_MM))
    if colour is not None:
        mesh.visual = trimesh.visual.ColorVisuals(
            mesh, vertex_colors=np.tile([*colour, 255], (len(mesh.vertices), 1)).astype(np.uint8)
        )
    path.write_bytes(mesh.export(file_type="ply"))


def _bop_folder(root: Path, ids: tuple[int, ...] = (1, 2)) -> Path:
    """A tiny BOP models folder: vertex-coloured cubes obj_NNNNNN.ply and models_info.json."""
    folder = root / "models"
    folder.mkdir(parents=True)
    info = {}
    for obj_id in ids:
        _cube_ply(folder / f"obj_{obj_id:06d}.ply")
        half = CUBE_MM / 2
        info[str(obj_id)] = {"diameter": CUBE_DIAMETER_MM, "min_x": -half, "min_y": -half, "min_z": -half}
        info[str(obj_id)].update(size_x=CUBE_MM, size_y=CUBE_MM, size_z=CUBE_MM)
    (folder / "models_info.json").write_text(json.dumps(info))
    return folder


def _import(capsys, data: Path, *args: str) -> tuple[int, str, str]:
    return run_cli(capsys, "--data-dir", str(data), "objects", "import", "bop", *args)


def _library(data: Path) -> list[str]:
    objects = data / "objects"
    return sorted(p.name for p in objects.iterdir()) if objects.is_dir() else []


def test_a_bop_folder_imports_with_its_colours_size_and_categories(capsys, tmp_path: Path) -> None:
    data = tmp_path / "data"
    code, out, err = _import(capsys, data, str(_bop_folder(tmp_path)))
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("imported obj_000001 (obj_000001, 0.040 m tall, 0.069 m")
    assets = load_objects(["obj_000001", "obj_000002"], data)
    assert [a.category for a in assets] == ["obj_000001", "obj_000002"]
    cube = assets[0]
    assert cube.height_m == pytest.approx(0.04)
    assert diameter_m(cube.mesh.vertices) == pytest.approx(CUBE_DIAMETER_MM / 1000, rel=1e-6)
    assert np.all(cube.mesh.visual.vertex_colors[:, :3] == [30, 160, 40])
    assert len(cube.resting_poses) >= 2  # upright and the cube's other faces


def test_names_from_a_list_or_a_file_and_ids_pick_models(capsys, tmp_path: Path) -> None:
    folder, data = _bop_folder(tmp_path, (1, 2, 5)), tmp_path / "data"
    assert _import(capsys, data, str(folder), "--ids", "5,1", "--names", "can,ape")[0] == 0
    names = tmp_path / "names.yaml"
    names.write_text("1: ape2\n2: bench\n5: can2\n9: unused\n")
    assert _import(capsys, data, str(folder), "--ids", "2", "--names", str(names))[0] == 0
    assert _library(data) == ["ape", "bench", "can"]
    assert [a.category for a in load_objects(["ape", "can", "bench"], data)] == [
        "obj_000001",
        "obj_000005",
        "obj_000002",
    ]


def test_reimporting_needs_overwrite_as_the_mesh_import_does(capsys, tmp_path: Path) -> None:
    folder, data = _bop_folder(tmp_path), tmp_path / "data"
    assert _import(capsys, data, str(folder), "--ids", "2")[0] == 0
    code, out, err = _import(capsys, data, str(folder))
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "obj_000002" in err and "--overwrite" in err
    assert _library(data) == ["obj_000002"]  # obj_000001 was not written either
    assert _import(capsys, data, str(folder), "--overwrite")[0] == 0
    assert _library(data) == ["obj_000001", "obj_000002"]


def _break_info(folder: Path, text: str) -> None:
    (folder / "models_info.json").write_text(text)


BAD_FOLDERS = {
    "missing folder": (lambda f: f.rename(f.with_name("gone")), [], "models: not a folder"),
    "a file": (lambda f: (f.rename(f.with_name("x")), f.write_text("")), [], "models: not a folder"),
    "no models": (lambda f: [p.unlink() for p in f.glob("*.ply")], [], "has no BOP models"),
    "no models_info.json": (lambda f: (f / "models_info.json").unlink(), [], "models_info.json: not found"),
    "malformed models_info.json": (lambda f: _break_info(f, "{not json"), [], "models_info.json: "),
    "id missing from models_info.json": (
        lambda f: _break_info(f, json.dumps({"1": {"diameter": CUBE_DIAMETER_MM}})),
        [],
        "models_info.json: has no entry for object id 2",
    ),
    "bad diameter": (
        lambda f: _break_info(f, json.dumps({"1": {"diameter": "big"}, "2": {"diameter": 1}})),
        [],
        "object 1: 'diameter' must be a positive number",
    ),
    "wrong unit": (
        lambda f: _break_info(f, json.dumps({"1": {"diameter": 69.3}, "2": {"diameter": 6.93}})),
        [],
        "obj_000002.ply: its diameter is 69.3 mm but models_info.json says 6.93 mm",
    ),
    "id without a file": (lambda f: None, ["--ids", "1,7"], "obj_000007.ply: not found (--ids names 7)"),
    "bad ids": (lambda f: None, ["--ids", "1,x"], "--ids: must be positive integers"),
    "uncoloured mesh": (
        lambda f: _cube_ply(f / "obj_000002.ply", None),
        [],
        "obj_000002.ply: has no vertex colours and no texture: it would render grey (refused)",
    ),
    "mesh without faces": (
        lambda f: (f / "obj_000002.ply").write_text(
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nend_header\n0 0 0\n40 0 0\n0 40 40\n"
        ),
        [],
        "obj_000002.ply: mesh has no faces",
    ),
    "too few names": (lambda f: None, ["--names", "ape"], "--names: gives 1 name(s) for 2 model(s)"),
    "invalid name": (lambda f: None, ["--names", "ape,Bad Name"], "is not a valid name"),
    "same name twice": (lambda f: None, ["--names", "ape,ape"], "gives two models the same name"),
    "names file missing an id": (
        lambda f: (f.parent / "names.json").write_text('{"1": "ape"}'),
        ["--names", "NAMES"],
        "names.json: has no name for object id 2",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FOLDERS))
def test_bad_bop_input_is_one_line_exit_2_and_nothing_written(capsys, tmp_path: Path, case: str) -> None:
    damage, extra, fragment = BAD_FOLDERS[case]
    folder, data = _bop_folder(tmp_path), tmp_path / "data"
    damage(folder)
    extra = [str(tmp_path / "names.json") if arg == "NAMES" else arg for arg in extra]
    code, out, err = _import(capsys, data, str(folder), *extra)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and fragment in err, err
    assert _library(data) == []  # the good model beside a bad one is not written either


def test_an_lmo_model_imports_at_its_real_size(capsys, realdata: Path, tmp_path: Path) -> None:
    models = realdata / "bop" / "lmo_dev" / "models"
    data = tmp_path / "data"
    code, out, err = _import(capsys, data, str(models), "--ids", "1", "--names", "ape")
    assert code == 0, err
    assert out.startswith("imported ape (obj_000001, ")
    (ape,) = load_objects(["ape"], data)
    info = json.loads((models / "models_info.json").read_text())["1"]
    assert ape.category == "obj_000001"
    assert diameter_m(ape.mesh.vertices) == pytest.approx(info["diameter"] / 1000, rel=0.01)
    assert sorted(ape.mesh.extents) == pytest.approx(
        sorted(info[f"size_{axis}"] / 1000 for axis in "xyz"), rel=0.01
    )
    assert ape.mesh.visual.kind == "vertex"
