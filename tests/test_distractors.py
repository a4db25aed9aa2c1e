"""Distractors: unannotated objects placed and rendered like the others (they occlude, appear in the
depth and instance maps) and written to no annotation file, only as their own mask."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_objects, load_scene
from scene3d.io.images import read_image
from scene3d.pipeline import CompositeParams, Compositor

from tests_support import assert_refused_in_one_line, run_cli

pytestmark = pytest.mark.slow  # composites (see docs/testing.md)


def test_distractors_hide_annotated_objects_and_are_not_annotated(renderer) -> None:
    scene = load_scene("demo_kitchen_0001")
    compositor = Compositor(
        renderer, CompositeParams(distractors_per_image=6), tuple(load_objects(["cereal_box", "bottle"]))
    )
    prepared = compositor.prepare(scene, analyse_scene(scene))
    assets = load_objects(["soda_can", "mug"])
    hidden_by_distractors = 0
    for index in range(4):
        composite = compositor.make(prepared, assets, 4, np.random.default_rng([2, index]))
        first = composite.distractors
        assert first >= 3 and len(composite.placements) == first + 4
        assert {p.asset.category for p in composite.placements[:first]} <= {"cereal_box", "bottle"}
        assert {a.category for a in composite.annotations} <= {"can", "mug"}
        assert all(a.instance_id > first for a in composite.annotations)
        assert np.isin(np.arange(1, first + 1), composite.instances).any()  # they are drawn
        distractor_pixels = (composite.instances > 0) & (composite.instances <= first)
        for annotation in composite.annotations:
            hidden = annotation.amodal_mask & ~annotation.mask
            hidden_by_distractors += int(np.count_nonzero(hidden & distractor_pixels) > 0)
    assert hidden_by_distractors >= 1, "some annotated object is partly hidden by a distractor"


def test_distractors_are_in_no_annotation_file_but_their_own_mask(capsys, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["place", "--scene", "demo_kitchen_0001", "--assets", "soda_can,mug", "--images", "2"]
    args += ["--per-image", "3", "--distractors", "bottle", "--distractors-per-image", "4"]
    code, printed, _ = run_cli(
        capsys, *args, "--formats", "coco,yolo,voc,bop", "--no-compare", "--out", str(out)
    )
    assert code == 0 and "of 6 objects placed" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["distractors_placed"] >= 4 and set(summary["instances_per_category"]) <= {"can", "mug"}
    coco = json.loads((out / "coco.json").read_text())
    assert {c["name"] for c in coco["categories"]} == {"can", "mug"}
    assert all(a["asset"] != "bottle" for a in coco["annotations"])
    assert "bottle" not in (out / "data.yaml").read_text()
    assert all("bottle" not in p.read_text() for p in (out / "voc").iterdir())
    models = json.loads((out / "bop" / "models" / "models_info.json").read_text())
    assert len(models) == len(load_objects(["soda_can", "mug"]))
    for index in range(2):
        instances = read_image(out / "instances" / f"{index:06d}.png")
        mask = read_image(out / "distractors" / f"{index:06d}.png") > 0
        record = json.loads((out / "records" / f"{index:06d}.json").read_text())
        first = record["distractors_placed"]
        assert np.array_equal(mask, (instances > 0) & (instances <= first))
        assert min(a["instance_id"] for a in record["coco_annotations"]) > first


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        (["--distractors", "mug"], "distractors: mug is also an annotated object"),
        (["--distractors", "bottle", "--method", "SP-BL-SS"], "the 2D method pastes no distractors"),
        (["--distractors", "no_such_thing"], "object 'no_such_thing': unknown object"),
        (["--distractors", "soda_can_1"], "has the category 'can' of an annotated object"),
    ],
)
def test_a_distractor_that_cannot_be_used_is_one_line(capsys, tmp_path: Path, extra, problem) -> None:
    args = ["place", "--scene", "demo_kitchen_0001", "--assets", "soda_can,mug", "--no-compare"]
    code, _, err = run_cli(capsys, *args, *extra, "--out", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1 and problem in err
    assert not (tmp_path / "o").exists()


def test_the_comparison_refuses_what_it_would_not_honour(capsys, tmp_path: Path) -> None:
    base = ["--scene", "demo_kitchen_0001", "--assets", "soda_can", "--distractors", "bottle"]
    code, _, err = run_cli(capsys, "place", *base, "--out", str(tmp_path / "a"))
    assert code == 2 and "places none; add --no-compare" in err
    code, _, err = run_cli(capsys, "compare", *base, "--out", str(tmp_path / "b"))
    assert code == 2 and err.count("\n") == 1 and "--distractors" in err
    code, _, err = run_cli(
        capsys, "compare", "--scene", "demo_kitchen_0001", "--formats", "yolo", "--out", str(tmp_path / "c")
    )
    assert code == 2 and "compare writes COCO and previews" in err
    assert not any((tmp_path / n).exists() for n in "abc")


def test_more_distractors_than_fit_are_counted_and_said(capsys, tmp_path: Path) -> None:
    args = ["place", "--scene", "demo_kitchen_0001", "--assets", "soda_can", "--per-image", "1"]
    args += ["--distractors", "mug", "--distractors-per-image", "300", "--no-compare"]
    code, _, err = run_cli(capsys, *args, "--out", str(tmp_path / "o"))
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert code == 0 and summary["distractors_asked"] == 300 > summary["distractors_placed"] > 10
    assert f"{summary['distractors_placed']} of 300 distractors placed" in err


def _clutter_folder(root: Path) -> Path:
    """A folder of objects: a mesh file (a 12 cm block) and a subfolder with one mesh (a tin)."""
    import trimesh

    folder = root / "clutter"
    (folder / "tin").mkdir(parents=True)
    trimesh.creation.box(extents=(0.12, 0.08, 0.1)).export(folder / "block.ply")
    trimesh.creation.cylinder(radius=0.04, height=0.11).export(folder / "tin" / "tin.glb")
    (folder / "notes.txt").write_text("not a mesh: left alone")
    return folder


def test_a_folder_of_meshes_gives_the_distractors(capsys, tmp_path: Path) -> None:
    folder = _clutter_folder(tmp_path)
    out = tmp_path / "out"
    args = [
        "place",
        "--scene",
        "demo_kitchen_0001",
        "--assets",
        "soda_can",
        "--images",
        "2",
        "--per-image",
        "2",
    ]
    args += ["--distractors", str(folder), "--distractors-per-image", "3", "--no-compare", "--out", str(out)]
    code, _, err = run_cli(capsys, *args)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["distractors_placed"] >= 4 and set(summary["instances_per_category"]) == {"can"}
    job = json.loads((out / "job.json").read_text())
    assert job["config"]["distractors"] == [str(folder)]


@pytest.mark.parametrize(
    ("make", "problem"),
    [
        (lambda root: root, "holds no object"),
        (lambda root: root / "missing", "is not a folder of objects"),
        (lambda root: _two_meshes(root), "holds 2 mesh files"),
    ],
)
def test_a_folder_that_holds_no_objects_is_refused(capsys, tmp_path: Path, make, problem) -> None:
    def case(tmp: Path):
        folder = make(tmp / "empty")
        args = ["place", "--scene", "demo_kitchen_0001", "--distractors", f"{folder}/", "--no-compare"]
        return [*args, "--out", str(tmp / "out")], str(tmp / "empty"), problem

    (tmp_path / "empty").mkdir()
    make(tmp_path / "empty")
    assert_refused_in_one_line(capsys, tmp_path, case)


def _two_meshes(root: Path) -> Path:
    import trimesh

    (root / "pair").mkdir(exist_ok=True)
    for name in ("a.ply", "b.ply"):
        if not (root / "pair" / name).exists():
            trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(root / "pair" / name)
    return root
