"""Output safety: nothing is written outside the output folder or through a symbolic link, no input
(a scene, the catalog, the cache, a job file, a training set) is replaced or deleted by an output
over it or by ``--overwrite``, a failed overwrite keeps the old output, and an output that cannot
be written is one line."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

import scene3d.store.atomic

from tests_support import (
    JOB,
    OFFICE,
    SHELF,
    FullDisk,
    data_args,
    edit_spec,
    listing,
    one_line_error,
    run_cli,
    scene_copy,
)


def test_import_folder_writes_a_member_under_the_new_scene_however_its_path_is_spelled(
    capsys, tmp_path: Path
) -> None:
    """``x/../../victim/color.png`` with ``x`` a link two levels deep stays inside the source
    once resolved; joined unresolved to the staging folder it would name another scene's colour."""
    assert run_cli(capsys, *data_args(tmp_path), "import", "folder", str(SHELF), "--id", "victim")[0] == 0
    victim = listing(tmp_path / "data" / "scenes" / "victim")
    source = scene_copy(tmp_path, OFFICE, "attacker")
    (source / "a" / "b").mkdir(parents=True)
    (source / "x").symlink_to(source / "a" / "b")
    (source / "victim").mkdir()
    shutil.copy(source / "color.png", source / "victim" / "color.png")
    edit_spec(source, color="x/../../victim/color.png")
    code, _, err = run_cli(capsys, *data_args(tmp_path), "import", "folder", str(source), "--id", "attacker")
    assert code == 0, err
    assert listing(tmp_path / "data" / "scenes" / "victim") == victim
    imported = tmp_path / "data" / "scenes" / "attacker"
    assert json.loads((imported / "scene.json").read_text())["color"] == "victim/color.png"
    assert (imported / "victim" / "color.png").read_bytes() == (OFFICE / "color.png").read_bytes()
    assert sorted(p.name for p in (tmp_path / "data" / "scenes").iterdir()) == ["attacker", "victim"]


@pytest.mark.slow
def test_resume_never_writes_through_a_symbolic_link_out_of_the_output(capsys, tmp_path: Path) -> None:
    out, outside = tmp_path / "out", tmp_path / "outside"
    args = ["generate", "--scenes", "demo_shelf_0001", *JOB, "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    outside.mkdir()
    (outside / "000000.png").write_bytes(b"not to be touched")
    shutil.rmtree(out / "images")
    (out / "images").symlink_to(outside)
    (out / "records" / "000000.json").unlink()
    code, _, err = run_cli(capsys, *args, "--resume")
    assert code == 2
    one_line_error(err, f"{out / 'images'}: is a symbolic link")
    assert listing(outside) == {"000000.png": b"not to be touched"}


@pytest.mark.slow
def test_an_overwrite_that_fails_keeps_the_old_output(capsys, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "out"
    args = ["generate", "--scenes", "demo_shelf_0001", *JOB, "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    before = listing(out)
    monkeypatch.setattr(scene3d.store.atomic, "os", FullDisk(0))
    code, _, err = run_cli(capsys, *args, "--seed", "4", "--overwrite")
    monkeypatch.undo()
    assert code == 1
    one_line_error(err, "No space left on device", f"{out} is as it was")
    assert listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("command", ["place", "generate"])
def test_an_output_holding_or_inside_an_input_is_refused(capsys, tmp_path: Path, command: str) -> None:
    scene = scene_copy(tmp_path)
    before = listing(scene)
    flags = ["--scene", str(scene), "--no-compare"] if command == "place" else ["--scenes", str(scene)]
    for out in (scene, tmp_path, scene / "out"):
        code, _, err = run_cli(capsys, command, *flags, "--out", str(out), "--overwrite")
        assert code == 2
        one_line_error(err, str(out), "the input", str(scene))
        assert listing(scene) == before


def test_a_training_run_never_replaces_the_data_it_trains_on(capsys, tmp_path: Path) -> None:
    """A run folder inside a training set is fine (it destroys nothing); one holding it is not."""
    data = tmp_path / "sets" / "train"
    data.mkdir(parents=True)
    (data / "coco.json").write_text("{}")
    code, _, err = run_cli(
        capsys, "train", "--train", str(data), "--out", str(tmp_path / "sets"), "--overwrite"
    )
    assert code == 2
    one_line_error(err, "holds the input", str(data))
    assert (data / "coco.json").read_text() == "{}"


def test_an_overwrite_never_deletes_the_job_file_it_reads(capsys, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "job.yaml").write_text("scenes: [demo_shelf_0001]\nimages: 1\nper_image: 1\n")
    code, _, err = run_cli(
        capsys, "generate", "--config", str(out / "job.yaml"), "--out", str(out), "--overwrite"
    )
    assert code == 2
    one_line_error(err, "holds the input", "job.yaml")
    assert (out / "job.yaml").is_file()


def catalog_with_a_scene(capsys, tmp: Path) -> Path:
    """A data folder holding one imported scene, ``mine``; the folder."""
    code, _, err = run_cli(capsys, *data_args(tmp), "import", "folder", str(SHELF), "--id", "mine")
    assert code == 0, err
    return tmp / "data"


@pytest.mark.parametrize("where", ["data", "data/scenes", "data/scenes/mine", "data/objects"])
def test_an_output_over_the_catalog_is_refused_and_the_catalog_kept(
    capsys, tmp_path: Path, where: str
) -> None:
    data = catalog_with_a_scene(capsys, tmp_path)
    before = listing(data)
    place = ["place", "--scene", "demo_shelf_0001", "--per-image", "1", "--no-compare", "--overwrite"]
    code, out, err = run_cli(capsys, *data_args(tmp_path), *place, "--out", str(tmp_path / where))
    assert code == 2 and out == ""
    one_line_error(err, "lies inside" if where == "data/scenes/mine" else "holds the input")
    assert listing(data) == before


def test_an_import_from_inside_the_catalog_is_refused_and_its_source_kept(capsys, tmp_path: Path) -> None:
    data = catalog_with_a_scene(capsys, tmp_path)
    source = data / "objects" / "selfsrc"
    source.mkdir(parents=True)
    cv2.imwrite(str(source / "crop.png"), np.full((60, 40, 3), 120, np.uint8))
    mask = np.full((60, 40), 255, np.uint8)
    mask[10:50, 10:30] = 0
    cv2.imwrite(str(source / "mask.png"), mask)
    before = listing(source)
    args = ["objects", "import", "crop", str(source / "crop.png"), "--mask", str(source / "mask.png")]
    code, _, err = run_cli(capsys, *data_args(tmp_path), *args, "--height-m", "0.2", "--category", "box",
                           "--name", "selfsrc", "--overwrite")  # fmt: skip
    assert code == 2
    one_line_error(err, "crop.png", "lies inside the catalog")
    assert listing(source) == before
    scene = data / "scenes" / "mine"
    code, _, err = run_cli(
        capsys, *data_args(tmp_path), "import", "folder", str(scene), "--id", "mine", "--overwrite"
    )
    assert code == 2 and "lies inside the catalog" in err


@pytest.mark.parametrize("inside", ["cache", "o/cache"])
def test_an_output_holding_the_cache_folder_is_refused(
    capsys, tmp_path: Path, monkeypatch, inside: str
) -> None:
    """The cache folder is an input like the catalog: nothing is cached into an output before
    the output is checked."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path / inside))
    out = tmp_path / ("o" if inside == "o/cache" else "")
    place = ["place", "--scene", "demo_shelf_0001", "--per-image", "1", "--no-compare", "--overwrite"]
    code, _, err = run_cli(capsys, *place, "--out", str(out))
    assert code == 2
    one_line_error(err, "holds the input")


def test_an_output_that_is_a_symbolic_link_is_refused_and_its_target_kept(capsys, tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("keep")
    (tmp_path / "link").symlink_to(elsewhere)
    place = [
        "place",
        "--scene",
        "demo_shelf_0001",
        "--no-compare",
        "--overwrite",
        "--out",
        str(tmp_path / "link"),
    ]
    code, _, err = run_cli(capsys, *data_args(tmp_path), *place)
    assert code == 2
    one_line_error(err, "link", "is a symbolic link")
    assert sorted(p.name for p in elsewhere.iterdir()) == ["keep.txt"]


def unwritable_folder(tmp: Path) -> Path:
    """A folder nothing can be created in: a read-only one, or, for root (who may write
    anywhere else), /sys."""
    if os.geteuid() != 0:
        (tmp / "ro").mkdir()
        (tmp / "ro").chmod(0o555)
        return tmp / "ro"
    probe = Path("/sys") / f"scene3d_probe_{os.getpid()}"
    try:
        probe.mkdir()
    except OSError:
        return Path("/sys")
    probe.rmdir()
    pytest.skip("no folder here refuses root's writes")


@pytest.mark.slow
def test_an_unwritable_output_is_one_line(capsys, tmp_path: Path) -> None:
    target = unwritable_folder(tmp_path) / f"scene3d_out_{os.getpid()}"
    for command in (
        ["place", "--scene", "demo_shelf_0001", "--no-compare"],
        ["generate", "--scenes", "demo_shelf_0001"],
    ):
        code, _, err = run_cli(capsys, *command, "--out", str(target))
        assert code == 1
        one_line_error(err, "cannot create")
        assert not target.exists()
