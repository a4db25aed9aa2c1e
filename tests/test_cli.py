"""The command line end to end: outputs pycocotools reads, determinism, one-line errors."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO

from scene3d.cli import main
from scene3d.io.catalog import assets_dir
from scene3d.io.folder import write_scene_folder
from scene3d.scene import Scene

from scenes import room_frame
from tests_support import run_cli

DEMO = assets_dir() / "scenes" / "demo_kitchen_0001"
DEMO_ARGS = ["place", "--scene", "demo_kitchen_0001", "--per-image", "6", "--images", "2", "--seed", "5"]


def digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "demo"
    assert main([*DEMO_ARGS, "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_place_writes_a_dataset_pycocotools_reads(demo_out: Path) -> None:
    for sub, suffix in (("images", "png"), ("instances", "png"), ("depth", "png"), ("previews", "jpg")):
        assert sorted(p.name for p in (demo_out / sub).iterdir()) == [f"000000.{suffix}", f"000001.{suffix}"]
    coco = COCO(str(demo_out / "coco.json"))
    assert [c["name"] for c in coco.loadCats(coco.getCatIds())] == ["can"]
    assert len(coco.getAnnIds()) >= 8
    for image in coco.loadImgs(coco.getImgIds()):
        instances = cv2.imread(str(demo_out / image["instances_file"]), cv2.IMREAD_UNCHANGED)
        assert instances.dtype == np.uint16 and instances.shape == (480, 640)
        annotations = coco.loadAnns(coco.getAnnIds(imgIds=image["id"]))
        assert sorted(a["instance_id"] for a in annotations) == sorted(set(np.unique(instances)) - {0})
        for annotation in annotations:
            mask = coco.annToMask(annotation).astype(bool)
            np.testing.assert_array_equal(mask, instances == annotation["instance_id"])
            ys, xs = np.nonzero(mask)
            assert annotation["bbox"] == [
                xs.min(),
                ys.min(),
                xs.max() - xs.min() + 1,
                ys.max() - ys.min() + 1,
            ]
            assert annotation["area"] == mask.sum() == annotation["px_count_visib"]
            assert annotation["visib_fract"] == pytest.approx(
                mask.sum() / annotation["px_count_all"], abs=1e-6
            )
            assert annotation["iscrowd"] == int(annotation["visib_fract"] < 0.1) == int(annotation["ignore"])
            assert 0.0 <= annotation["truncation"] <= 1.0
            rotation = np.array(annotation["pose"]["R"]).reshape(3, 3)
            np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
            assert 0.3 < annotation["pose"]["t_m"][2] < 5.0


def test_depth_output_is_millimetres_with_objects_in_it(demo_out: Path) -> None:
    scene_depth = cv2.imread(str(DEMO / "depth.png"), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(demo_out / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(demo_out / "instances" / "000000.png"), cv2.IMREAD_UNCHANGED)
    objects = instances > 0
    assert (depth[objects] > 300).mean() > 0.8  # read with the sensor's dropouts on the objects
    # elsewhere the scene's depth, but for the projector's shadow: holes a few pixels beside objects
    beside = cv2.dilate(objects.astype(np.uint8), np.ones((31, 31), np.uint8)) > 0
    changed = (depth != scene_depth) & ~objects
    assert not (changed & ~beside).any() and np.all(depth[changed] == 0)


MEASURED = {"compare/timing.json", "compare/timing.html"}
"""The measured throughput of the comparison: the only files that differ run to run."""


@pytest.mark.slow
def test_same_seed_same_bytes(demo_out: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert main([*DEMO_ARGS, "--out", str(again)]) == 0
    first, second = digest(demo_out), digest(again)
    assert sorted(first) == sorted(second) and set(first) >= MEASURED
    assert {k: v for k, v in first.items() if k not in MEASURED} == {
        k: v for k, v in second.items() if k not in MEASURED
    }


def test_existing_output_needs_overwrite(capsys, demo_out: Path) -> None:
    before = digest(demo_out)
    code, _, err = run_cli(capsys, "place", "--scene", "demo_kitchen_0001", "--out", str(demo_out))
    assert code == 2
    assert "already exists" in err and "--overwrite" in err
    assert digest(demo_out) == before


def broken_copy(tmp_path: Path, damage) -> Path:
    folder = tmp_path / "scene"
    shutil.copytree(DEMO, folder)
    damage(folder)
    return folder


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (lambda f: (f / "depth.png").unlink(), "depth.png: file not found"),
        (
            lambda f: cv2.imwrite(str(f / "depth.png"), np.full((240, 320), 900, np.uint16)),
            "320x240 but intrinsics",
        ),
        (lambda f: cv2.imwrite(str(f / "depth.png"), np.zeros((480, 640), np.uint16)), "no valid reading"),
        (lambda f: (f / "color.png").write_bytes(b"\x89PNG garbage"), "color.png: not a readable image"),
    ],
    ids=["missing-depth", "size-mismatch", "all-zero-depth", "corrupt-colour"],
)
def test_bad_scene_gives_one_line_and_no_output(capsys, tmp_path: Path, damage, fragment: str) -> None:
    folder = broken_copy(tmp_path, damage)
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "place", "--scene", str(folder), "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and fragment in err and err.startswith("scene3d: error: ")
    assert stdout == ""
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["scene"]


def test_unknown_nyu_scene_says_how_to_import(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys,
        "--data-dir",
        str(tmp_path / "data"),
        "place",
        "--scene",
        "nyu_kitchen_0001",
        "--out",
        str(tmp_path / "out"),
    )
    assert code == 2
    assert err.count("\n") == 1
    assert "nyu_kitchen_0001" in err and "scene3d import" in err and "demo_kitchen_0001" in err
    assert not (tmp_path / "out").exists()


def test_a_scene_with_no_floor_or_table_names_gravity_and_the_fix(capsys, tmp_path: Path) -> None:
    wall_only, _ = room_frame(pitch_deg=-10)  # looking up at the walls: no floor, no table in view
    visible = Scene("walls", wall_only.rgb, wall_only.depth_m, wall_only.intrinsics)
    write_scene_folder(visible, tmp_path / "walls")
    code, _, err = run_cli(
        capsys, "place", "--scene", str(tmp_path / "walls"), "--out", str(tmp_path / "out")
    )
    assert code == 2
    assert err.count("\n") == 1 and "walls: gravity could not be estimated" in err
    assert "give 'gravity'" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_import_then_place_by_id(capsys, tmp_path: Path) -> None:
    data = tmp_path / "data"
    code, out, _ = run_cli(
        capsys, "--data-dir", str(data), "import", "folder", str(DEMO), "--id", "my_kitchen"
    )
    assert code == 0 and "my_kitchen" in out
    spec = json.loads((data / "scenes" / "my_kitchen" / "scene.json").read_text())
    assert spec["id"] == "my_kitchen"
    code, out, _ = run_cli(capsys, "--data-dir", str(data), "scenes", "list")
    ids = [line.split("\t")[0] for line in out.splitlines()]
    assert "demo_kitchen_0001" in ids and ids[-1] == "my_kitchen"
    code, out, _ = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "place",
        "--scene",
        "my_kitchen",
        "--per-image",
        "2",
        "--no-compare",
        "--out",
        str(tmp_path / "out"),
    )
    assert code == 0 and (tmp_path / "out" / "coco.json").is_file()


def test_ids_cannot_name_paths(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys, "--data-dir", str(tmp_path), "import", "folder", str(DEMO), "--id", "../escape"
    )
    assert code == 2 and "not a valid scene id" in err
    assert not (tmp_path.parent / "escape").exists()


@pytest.mark.slow
def test_console_script_prints_no_traceback(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "scene3d",
            "place",
            "--scene",
            "nyu_kitchen_0001",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        env={"SCENE3D_DATA": str(tmp_path / "data"), "PATH": "/usr/bin:/bin"},
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and result.stderr.count("\n") == 1


BUILTIN_SCENES = ["demo_dining_0001", "demo_kitchen_0001", "demo_office_0001", "demo_shelf_0001"]


def test_scenes_list_shows_the_built_in_scenes(capsys, tmp_path: Path) -> None:
    code, out, _ = run_cli(capsys, "--data-dir", str(tmp_path / "empty"), "scenes", "list")
    assert code == 0
    assert [line.split("\t")[0] for line in out.splitlines()] == BUILTIN_SCENES


@pytest.mark.slow
@pytest.mark.parametrize("scene_id", BUILTIN_SCENES)
def test_place_works_on_every_built_in_scene(capsys, tmp_path: Path, scene_id: str) -> None:
    code, _, err = run_cli(
        capsys,
        "place",
        "--scene",
        scene_id,
        "--per-image",
        "5",
        "--assets",
        "soda_can,mug,cereal_box,bowl,bottle",
        "--no-compare",
        "--out",
        str(tmp_path / "out"),
    )
    assert code == 0, err
    coco = json.loads((tmp_path / "out" / "coco.json").read_text())
    assert len(coco["annotations"]) >= 3
    assert {c["name"] for c in coco["categories"]} == {"can", "mug", "cereal_box", "bowl", "bottle"}


def test_planes_writes_a_summary_and_a_picture(capsys, tmp_path: Path) -> None:
    out = tmp_path / "planes"
    code, stdout, _ = run_cli(capsys, "planes", "--scene", "demo_shelf_0001", "--out", str(out))
    assert code == 0 and "shelves" in stdout
    summary = json.loads((out / "planes.json").read_text())
    assert summary["gravity"]["source"] == "known, refined on the level planes"
    kinds = {(s["kind"], s["label"]) for s in summary["surfaces"]}
    assert ("floor", "floor") in kinds and ("elevated", "shelves") in kinds
    boards = sorted(s["height_above_floor_m"] for s in summary["surfaces"] if s["label"] == "shelves")
    assert boards == pytest.approx([0.4, 0.8, 1.2], abs=0.01)
    # the two lower boards have a board above them, 0.4 m up less its thickness
    assert [s["free_height_m"] is not None for s in summary["surfaces"] if s["label"] == "shelves"].count(
        True
    ) >= 2
    picture = cv2.imread(str(out / "planes.png"))
    scene = cv2.imread(str(DEMO.parent / "demo_shelf_0001" / "color.png"))
    changed = np.any(picture != scene, axis=-1).mean()
    assert picture.shape == (480, 640, 3) and 0.2 < changed < 0.9


@pytest.mark.parametrize(
    "command, old, new",
    [
        ("place", "--objects", "--per-image"),
        ("compare", "--objects", "--per-image"),
        ("compare", "--n", "--images"),
        ("generate", "--objects", "--assets"),
        ("generate", "--n", "--images"),
    ],
)
def test_an_old_option_spelling_names_the_new_one_in_one_line(
    capsys, tmp_path: Path, command: str, old: str, new: str
) -> None:
    scene = ["--scenes" if command == "generate" else "--scene", "demo_shelf_0001"]
    code, out, err = run_cli(capsys, command, *scene, old, "3", "--out", str(tmp_path / "out"))
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"{old} is now {new}" in err, err
    assert not (tmp_path / "out").exists()
