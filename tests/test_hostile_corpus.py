"""The hostile corpus: input a hostile or an unlucky user gives, one section per class of
issue 14, each case checked for what the README promises (one line naming the file and the
problem, nothing written where it does not belong, no input lost, nothing hanging)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
import yaml
from PIL import Image

import scene3d.io.files
from scene3d.cli import main
from scene3d.errors import InputError
from scene3d.io.catalog import assets_dir
from scene3d.io.fetch import download

from tests_support import FullDisk, assert_same_tree, run_cli, serve_bytes, tree_bytes, wait_until

SHELF = assets_dir() / "scenes" / "demo_shelf_0001"
OFFICE = assets_dir() / "scenes" / "demo_office_0001"
JOB = ["--assets", "soda_can", "--images", "2", "--per-image", "1", "--seed", "3", "--no-previews"]
"""A small job on whatever --scenes names: two images of one can each."""


def one_line_error(err: str, *fragments: str) -> None:
    """``err`` is one scene3d line holding every fragment."""
    assert err.count("\n") == 1 and err.startswith("scene3d"), err
    for fragment in fragments:
        assert fragment in err, err


def listing(root: Path) -> dict[str, bytes]:
    """Every file under ``root``, hidden ones included, by relative path."""
    return tree_bytes(root)


def scene_copy(tmp: Path, source: Path = SHELF, name: str = "scene") -> Path:
    folder = tmp / name
    shutil.copytree(source, folder)
    return folder


def edit_spec(folder: Path, **changes: object) -> Path:
    spec = json.loads((folder / "scene.json").read_text())
    spec.update(changes)
    (folder / "scene.json").write_text(json.dumps(spec))
    return folder


def data_args(tmp: Path) -> list[str]:
    return ["--data-dir", str(tmp / "data")]


# -- writes outside their folder ------------------------------------------------------------


def test_import_folder_writes_a_member_under_the_new_scene_however_its_path_is_spelled(
    capsys, tmp_path: Path
) -> None:
    """``x/../../victim/color.png`` with ``x`` a link two levels deep stays inside the source
    once resolved; joined unresolved to the staging folder it named another scene's colour."""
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


# -- data loss by --overwrite ---------------------------------------------------------------


@pytest.mark.slow
def test_an_overwrite_that_fails_keeps_the_old_output(capsys, tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "out"
    args = ["generate", "--scenes", "demo_shelf_0001", *JOB, "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    before = listing(out)
    monkeypatch.setattr(scene3d.io.files, "os", FullDisk(0))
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
    (out / "job.yaml").write_text("scenes: [demo_shelf_0001]\nimages: 1\nobjects_per_image: 1\n")
    code, _, err = run_cli(
        capsys, "generate", "--config", str(out / "job.yaml"), "--out", str(out), "--overwrite"
    )
    assert code == 2
    one_line_error(err, "holds the input", "job.yaml")
    assert (out / "job.yaml").is_file()


# -- a hang, and meshes that are no objects ---------------------------------------------------


def write_obj(path: Path, vertices: list, faces: list) -> Path:
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("vertices", "faces", "problem"),
    [
        ([(0, 0, 0), (0.1, 0, 0), (0.1, 0.1, 0), (0, 0.1, 0)], [(1, 2, 3), (1, 3, 4)], "flat or degenerate"),
        (
            [(0, 0, 0), (0.1, 0, 0.1), (0.1, 0.1, 0.1), (0, 0.1, 0)],
            [(1, 2, 3), (1, 3, 4)],
            "flat or degenerate",
        ),
        ([(0, 0, 0), (0.05, 0, 0), (0.1, 0, 0)], [(1, 2, 3)], "no area"),
    ],
    ids=["flat", "flat-and-tilted", "collinear"],
)
def test_a_mesh_without_volume_is_refused_at_import(
    capsys, tmp_path: Path, vertices: list, faces: list, problem: str
) -> None:
    path = write_obj(tmp_path / "sheet.obj", vertices, faces)
    code, out, err = run_cli(
        capsys, *data_args(tmp_path), "objects", "import", "mesh", str(path), "--unit", "m", "--category", "x"
    )
    assert code == 2 and out == ""
    one_line_error(err, "sheet.obj", problem)
    assert not (tmp_path / "data").exists()


@pytest.mark.slow
def test_resting_poses_of_a_mesh_with_no_centre_of_mass_are_found_in_bounded_time(tmp_path: Path) -> None:
    """A tent of two triangles, each also facing the other way: zero volume, so trimesh's centre
    of mass is NaN and its stable-pose search looped for ever; its hull is a solid tetrahedron."""
    program = (
        "import numpy as np, trimesh\n"
        "from scene3d.objects import ObjectAsset\n"
        "v = np.array([[-0.05, 0, 0], [0.05, 0, 0], [0, -0.04, 0.08], [0, 0.04, 0.001]])\n"
        "f = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 3], [0, 1, 3]])\n"
        "asset = ObjectAsset.from_mesh('tent', 'tent', trimesh.Trimesh(v, f, process=False))\n"
        "print(len(asset.resting_poses), asset.resting_note)\n"
    )
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    count, note = done.stdout.split(maxsplit=1)
    assert int(count) >= 2 and note.strip() == "None"


# -- resume that lies or cannot start ---------------------------------------------------------


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished two-image job (BOP too, so records name the BOP files)."""
    out = tmp_path_factory.mktemp("hostile") / "finished"
    assert (
        main(["generate", "--scenes", "demo_shelf_0001", *JOB, "--formats", "coco,bop", "--out", str(out)])
        == 0
    )
    return out


def resume_args(out: Path) -> list[str]:
    return [
        "generate",
        "--scenes",
        "demo_shelf_0001",
        *JOB,
        "--formats",
        "coco,bop",
        "--out",
        str(out),
        "--resume",
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    "damage",
    ["delete-image", "truncate-image", "truncate-record", "delete-bop-mask"],
)
def test_resume_redoes_what_is_missing_or_damaged(
    capsys, tmp_path: Path, finished: Path, damage: str
) -> None:
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    if damage == "delete-image":
        (out / "images" / "000001.png").unlink()
    elif damage == "truncate-image":
        (out / "images" / "000000.png").write_bytes((out / "images" / "000000.png").read_bytes()[:100])
    elif damage == "truncate-record":
        (out / "records" / "000001.json").write_bytes((out / "records" / "000001.json").read_bytes()[:50])
    else:
        next((out / "bop" / "train" / "000000" / "mask_visib").iterdir()).unlink()
    code, _, err = run_cli(capsys, *resume_args(out))
    assert code == 0, err
    assert_same_tree(finished, out)


@pytest.mark.slow
def test_a_damaged_job_file_is_one_line(capsys, tmp_path: Path, finished: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(finished, out)
    (out / "job.json").write_bytes((out / "job.json").read_bytes()[:40])
    code, _, err = run_cli(capsys, *resume_args(out))
    assert code == 2
    one_line_error(err, "job.json: not valid JSON", "start again with --overwrite")


@pytest.mark.slow
def test_resume_refuses_a_scene_changed_since_the_job_started(capsys, tmp_path: Path) -> None:
    data, out = data_args(tmp_path), tmp_path / "out"
    assert run_cli(capsys, *data, "import", "folder", str(SHELF), "--id", "room")[0] == 0
    args = [*data, "generate", "--scenes", "room", *JOB, "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    (out / "manifest.json").unlink()  # as if the job had been killed before its end
    (out / "records" / "000001.json").unlink()
    assert run_cli(capsys, *data, "import", "folder", str(OFFICE), "--id", "room", "--overwrite")[0] == 0
    before = listing(out)
    code, _, err = run_cli(capsys, *args, "--resume")
    assert code == 2
    one_line_error(err, "scene room: is not what the job started with")
    assert listing(out) == before


# -- signals ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_sigterm_during_place_leaves_no_staging_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    command = [sys.executable, "-m", "scene3d", "place", "--scene", "demo_shelf_0001", "--images", "400"]
    process = subprocess.Popen(
        [*command, "--no-compare", "--out", str(out)],
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
    )
    staged = lambda: any((s / "records").is_dir() for s in tmp_path.glob(".out.partial-*"))  # noqa: E731
    assert wait_until(staged, 180), "place must have started writing"
    os.kill(process.pid, signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert err.splitlines() == ["scene3d: interrupted by SIGTERM"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_place_on_a_full_disk_does_not_offer_a_resume_it_lacks(capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scene3d.io.files, "os", FullDisk(20_000))
    code, _, err = run_cli(
        capsys, "place", "--scene", "demo_shelf_0001", "--no-compare", "--out", str(tmp_path / "o")
    )
    monkeypatch.undo()
    assert code == 1
    one_line_error(err, "No space left on device")
    assert "resume" not in err
    assert list(tmp_path.iterdir()) == []


# -- tracebacks where one line is promised ----------------------------------------------------


def png_declaring(width: int, height: int, real: bool = False) -> bytes:
    """A PNG whose header declares ``width`` x ``height`` grey pixels: a real, black image
    (small once compressed), or just the header and a few bytes of pixels."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    pixels = zlib.compress(bytes((width + 1) * height if real else 4096))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", pixels) + chunk(b"IEND", b"")


def place(tmp: Path, scene: Path | str, *extra: str, out: str | None = None) -> list[str]:
    """``place`` of ``scene`` into ``tmp/out`` (or ``out``), without the comparison."""
    return [
        "place",
        "--scene",
        str(scene),
        "--no-compare",
        "--out",
        str(tmp / "out") if out is None else out,
        *extra,
    ]


def nested_scene(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    spec = (scene / "scene.json").read_text()
    (scene / "scene.json").write_text(spec[:-2] + ', "metadata": {"a": ' + "[" * 50000 + "]" * 50000 + "}}")
    return place(tmp, scene), "scene.json", "nested more than"


def huge_header(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    (scene / "color.png").write_bytes(png_declaring(100000, 100000))
    return place(tmp, scene), "color.png", "pixels"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def wrong_kind(tmp: Path, what: str) -> tuple[list[str], str, str]:
    """A path argument naming a file where a folder belongs, or the other way round."""
    file = write(tmp / "file", "x")
    if what == "data-dir":
        return ["--data-dir", str(file), "import", "folder", str(SHELF), "--id", "a"], "file", "not a folder"
    if what == "fetch-to":
        args = ["fetch", "nyu-labeled", "--to", str(file), "--url", "http://127.0.0.1:9/x"]
        return [*data_args(tmp), *args], "file", "not a folder"
    if what == "out":
        return place(tmp, "demo_shelf_0001", out=str(file / "out")), "file", "not a folder"
    (tmp / "folder").mkdir()
    return ["generate", "--config", str(tmp / "folder"), "--out", str(tmp / "o")], "folder", "is a folder"


def seed_in_yaml(tmp: Path) -> tuple[list[str], str, str]:
    config = write(tmp / "job.yaml", "scenes: [demo_shelf_0001]\nseed: -1\n")
    return (
        ["generate", "--config", str(config), "--out", str(tmp / "out")],
        "job.yaml",
        "seed: must be 0 or more",
    )


def out_here(tmp: Path) -> tuple[list[str], str, str]:
    """``--out .`` run in an empty folder (the test runs in ``tmp``)."""
    (tmp / "here").mkdir()
    os.chdir(tmp / "here")
    return ["place", "--scene", "demo_shelf_0001", "--no-compare", "--out", "."], ".", "the current folder"


def overflowing_gravity(tmp: Path) -> tuple[list[str], str, str]:
    """The scene's own gravity times 1e300: finite numbers, whose norm overflows."""
    scene = scene_copy(tmp)
    gravity = json.loads((scene / "scene.json").read_text())["gravity"]
    return place(tmp, edit_spec(scene, gravity=[g * 1e300 for g in gravity])), "", ""


TRACEBACKS = {
    "negative-seed": lambda tmp: (place(tmp, "demo_shelf_0001", "--seed", "-1"), "--seed", "0 or more"),
    "negative-seed-in-yaml": seed_in_yaml,
    "out-is-the-current-folder": out_here,
    "out-is-empty-text": lambda tmp: (
        place(tmp, "demo_shelf_0001", out=""),
        "--out",
        "must not be empty",
    ),
    "out-inside-a-file": lambda tmp: wrong_kind(tmp, "out"),
    "data-dir-is-a-file": lambda tmp: wrong_kind(tmp, "data-dir"),
    "config-is-a-folder": lambda tmp: wrong_kind(tmp, "config"),
    "fetch-to-a-file": lambda tmp: wrong_kind(tmp, "fetch-to"),
    "deeply-nested-json": nested_scene,
    "png-header-declaring-100000x100000": huge_header,
    "depth-scale-that-overflows": lambda tmp: (
        place(tmp, edit_spec(scene_copy(tmp), depth_scale_m=1e40)),
        "scene.json",
        "depth_scale_m",
    ),
}


@pytest.mark.parametrize("name", sorted(TRACEBACKS))
def test_no_traceback_and_no_warning_where_one_line_is_promised(
    capsys, tmp_path: Path, monkeypatch, name: str
) -> None:
    monkeypatch.chdir(tmp_path)
    args, names, problem = TRACEBACKS[name](tmp_path)
    before = listing(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", RuntimeWarning)  # numpy's overflow warnings
        code, out, err = run_cli(capsys, *args)
    assert [str(w.message) for w in caught] == []
    assert code == 2 and out == "", err
    one_line_error(err, names, problem)
    assert listing(tmp_path) == before, "bad input must leave nothing behind"


@pytest.mark.slow
def test_a_gravity_whose_norm_overflows_is_scaled_first(capsys, tmp_path: Path) -> None:
    args, _, _ = overflowing_gravity(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", RuntimeWarning)
        code, _, err = run_cli(capsys, *args)
    assert [str(w.message) for w in caught] == []
    assert code == 0, err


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


def test_a_member_given_as_an_absolute_path_inside_the_folder_imports(capsys, tmp_path: Path) -> None:
    source = scene_copy(tmp_path)
    edit_spec(source, color=str((source / "color.png").resolve()))
    code, _, err = run_cli(capsys, *data_args(tmp_path), "import", "folder", str(source), "--id", "abs")
    assert code == 0, err
    imported = tmp_path / "data" / "scenes" / "abs"
    assert json.loads((imported / "scene.json").read_text())["color"] == "color.png"
    assert (imported / "color.png").read_bytes() == (SHELF / "color.png").read_bytes()


# -- silent acceptance of wrong input ---------------------------------------------------------


def duplicate_depth_key(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    text = (scene / "scene.json").read_text()
    (scene / "scene.json").write_text(
        text.replace('"depth": "depth.png"', '"depth": "depth.png", "depth": "labels.png"')
    )
    return place(tmp, scene), "scene.json", "has the key 'depth' twice"


def textured_box(path: Path, texture: bytes | None = None) -> Path:
    """A textured 10 cm box as OBJ (texture file replaced by ``texture``) or GLB (texture
    bytes spliced over the embedded PNG)."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    uv = np.random.default_rng(0).random((len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(
        uv=uv, image=Image.fromarray(np.full((16, 16, 3), 200, np.uint8))
    )
    if path.suffix == ".glb":
        data = box.export(file_type="glb")
        start = data.index(b"\x89PNG")
        path.write_bytes(data[: start + 8] + bytes(40) + data[start + 48 :])
        return path
    text, files = trimesh.exchange.obj.export_obj(box, include_texture=True, return_texture=True)
    path.write_text(text)
    for name, content in files.items():
        (path.parent / name).write_bytes(texture if name.endswith(".png") and texture else content)
    return path


def bomb_png() -> bytes:
    """A black 20000 x 20000 PNG: 400 million pixels in a few hundred kB."""
    return png_declaring(20000, 20000, real=True)


def mesh_import(tmp: Path, path: Path, *extra: str) -> list[str]:
    return [
        *data_args(tmp),
        "objects",
        "import",
        "mesh",
        str(path),
        "--unit",
        "m",
        "--category",
        "box",
        *extra,
    ]


def crop_import(tmp: Path, height: str, category: str = "box") -> list[str]:
    image = np.full((60, 40, 3), 180, np.uint8)
    mask = np.full((60, 40), 255, np.uint8)
    mask[10:50, 10:30] = 0
    cv2.imwrite(str(tmp / "crop.png"), image)
    cv2.imwrite(str(tmp / "mask.png"), mask)
    return [
        *data_args(tmp), "objects", "import", "crop", str(tmp / "crop.png"), "--mask", str(tmp / "mask.png"),
        "--height-m", height, "--category", category, "--no-refine",
    ]  # fmt: skip


def same_id_twice(tmp: Path) -> tuple[list[str], str, str]:
    first = edit_spec(scene_copy(tmp, SHELF, "first"), id="same")
    second = edit_spec(scene_copy(tmp, SHELF, "second"), id="same")
    args = [
        "generate",
        "--scenes",
        f"{first},{second}",
        *JOB,
        "--formats",
        "coco,bop",
        "--out",
        str(tmp / "o"),
    ]
    return args, str(second), "distinct ids"


SILENT = {
    "duplicate-json-key": duplicate_depth_key,
    "duplicate-yaml-key": lambda tmp: (
        ((tmp / "job.yaml").write_text("scenes: [demo_shelf_0001]\nseed: 1\nseed: 2\n") and None)
        or ["generate", "--config", str(tmp / "job.yaml"), "--out", str(tmp / "out")],
        "job.yaml",
        "duplicate key 'seed'",
    ),
    "sprite-a-billion-metres-tall": lambda tmp: (crop_import(tmp, "1e9"), "crop.png", "height must be"),
    "sprite-infinitely-tall": lambda tmp: (crop_import(tmp, "inf"), "crop.png", "height must be"),
    "sprite-nan-tall": lambda tmp: (crop_import(tmp, "nan"), "crop.png", "height must be"),
    "category-with-a-newline": lambda tmp: (
        crop_import(tmp, "0.2", "can\nnames: {0: x}"),
        "crop.png",
        "category",
    ),
    "category-with-spaces-around": lambda tmp: (crop_import(tmp, "0.2", " can"), "crop.png", "category"),
    "glb-with-a-corrupt-texture": lambda tmp: (
        mesh_import(tmp, textured_box(tmp / "box.glb")),
        "box.glb",
        "texture or material cannot be read",
    ),
    "obj-with-a-decompression-bomb-texture": lambda tmp: (
        mesh_import(tmp, textured_box(tmp / "box.obj", bomb_png())),
        "box.obj",
        "texture or material cannot be read",
    ),
    "two-scenes-with-one-id": same_id_twice,
    "id-with-a-trailing-newline": lambda tmp: (
        [*data_args(tmp), "import", "folder", str(SHELF), "--id", "room\n"],
        "room",
        "not a valid scene id",
    ),
    "scene-id-that-forges-a-line": lambda tmp: (
        place(tmp, edit_spec(scene_copy(tmp), id="x\nscene3d: wrote 1000 composite(s)")),
        "scene.json",
        "'id' must be",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SILENT))
def test_wrong_input_is_refused_in_one_line(capsys, tmp_path: Path, name: str) -> None:
    args, names, problem = SILENT[name](tmp_path)
    before = listing(tmp_path)
    code, out, err = run_cli(capsys, *args)
    assert code == 2 and out == "", err
    one_line_error(err, names, problem)
    assert listing(tmp_path) == before


@pytest.mark.slow
@pytest.mark.parametrize("category", ["no", "yes", "null", "1", "[x]", "a: b"])
def test_any_category_reads_back_from_data_yaml_as_itself(capsys, tmp_path: Path, category: str) -> None:
    assert run_cli(capsys, *crop_import(tmp_path, "0.2", category))[0] == 0
    out = tmp_path / "out"
    job = ["generate", "--scenes", "demo_shelf_0001", "--assets", "crop", "--images", "1", "--per-image", "1"]
    code, _, err = run_cli(capsys, *data_args(tmp_path), *job, "--formats", "yolo", "--out", str(out))
    assert code == 0, err
    assert yaml.safe_load((out / "data.yaml").read_text())["names"] == {0: category}


# -- resource abuse ---------------------------------------------------------------------------


def test_a_yaml_alias_bomb_is_refused_in_a_short_line(capsys, tmp_path: Path) -> None:
    levels = ['a0: &a0 ["xxxxxxxx", "xxxxxxxx", "xxxxxxxx", "xxxxxxxx", "xxxxxxxx", "xxxxxxxx"]']
    levels += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 6)}]" for i in range(1, 6)]
    (tmp_path / "job.yaml").write_text("\n".join(levels) + "\nscenes: *a5\n")
    code, _, err = run_cli(
        capsys, "generate", "--config", str(tmp_path / "job.yaml"), "--out", str(tmp_path / "o")
    )
    assert code == 2
    one_line_error(err, "job.yaml", "aliases")
    assert len(err) < 300


@pytest.mark.slow
def test_an_image_over_the_pixel_budget_is_refused_from_its_header(capsys, tmp_path: Path) -> None:
    scene = scene_copy(tmp_path)
    (scene / "color.png").write_bytes(png_declaring(9000, 9000, real=True))  # 81 million pixels
    code, _, err = run_cli(capsys, *place(tmp_path, scene))
    assert code == 2
    one_line_error(err, "color.png: image is 9000x9000, over the")


def test_a_resume_reply_from_the_wrong_byte_never_grows_the_partial_file(tmp_path: Path) -> None:
    payload = bytes(range(256)) * 400
    target, partial = tmp_path / "data.bin", tmp_path / "data.bin.part"
    with serve_bytes(payload) as server:
        server.cut_after = 30_000
        with pytest.raises(InputError, match="resume"):
            download(f"{server.url}/file", target, progress=False)
        server.ignore_range = True  # a 206 from byte 0, whatever the Range asked
        with pytest.raises(InputError, match="does not continue at byte 30000") as error:
            download(f"{server.url}/file", target, progress=False)
        assert "\n" not in str(error.value)
        assert not partial.exists()
        assert download(f"{server.url}/file", target, progress=False).read_bytes() == payload


def test_a_redirect_loop_is_one_line(capsys, tmp_path: Path) -> None:
    with serve_bytes(b"") as server:
        code, _, err = run_cli(
            capsys, *data_args(tmp_path), "fetch", "nyu-labeled", "--url", f"{server.url}/loop"
        )
    assert code == 2
    one_line_error(err, "/loop: download failed: HTTP 302")


# -- found by the second hostile pass (2026-12-15) --------------------------------------------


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


@pytest.mark.parametrize("base", ["mug", "soda_can"])
def test_a_built_in_base_name_is_shown_whole_and_cannot_be_taken_by_an_import(
    capsys, tmp_path: Path, base: str
) -> None:
    code, out, err = run_cli(capsys, *data_args(tmp_path), "objects", "show", base)
    assert code == 0, err
    shown = json.loads(out)
    assert [s["name"] for s in shown] == [f"{base}_{v}" for v in range(len(shown))] and len(shown) >= 3
    crop = tmp_path / "crop.png"
    cv2.imwrite(str(crop), np.full((60, 40, 3), 120, np.uint8))
    mask = np.full((60, 40), 255, np.uint8)
    mask[10:50, 10:30] = 0
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    args = ["objects", "import", "crop", str(crop), "--mask", str(tmp_path / "mask.png"), "--height-m", "0.2"]
    code, _, err = run_cli(capsys, *data_args(tmp_path), *args, "--category", "box", "--name", base)
    assert code == 2
    one_line_error(err, base, "is a built-in object name")


@pytest.mark.parametrize("damage", ["records-is-a-file", "image-is-a-folder"])
def test_resume_over_a_folder_where_a_file_belongs_names_it_in_one_line(
    capsys, tmp_path: Path, damage: str
) -> None:
    out = tmp_path / "out"
    job = ["generate", "--scenes", "demo_shelf_0001", *JOB, "--out", str(out)]
    code, _, err = run_cli(capsys, *job)
    assert code == 0, err
    if damage == "records-is-a-file":
        shutil.rmtree(out / "records")
        (out / "records").write_text("x")
        named = "records"
    else:
        (out / "images" / "000001.png").unlink()
        (out / "images" / "000001.png").mkdir()
        named = "000001.png"
    code, _, err = run_cli(capsys, *job, "--resume")
    assert code == 2
    one_line_error(err, named, "--resume")


@pytest.mark.parametrize(
    "args, problem",
    [
        (["place", "--scene", "demo_shelf_0001", "--n", "2"], "--n is now --images"),
        (["place", "--scene", "demo_shelf_0001", "--per", "2"], "unrecognized arguments: --per"),
        (
            ["sequence", "--scene", "x", "--max-pose-disagreement", "nan"],
            "must be a positive number of metres",
        ),
    ],
    ids=["old-n-in-place", "abbreviated-option", "nan-pose-limit"],
)
def test_option_mistakes_are_one_line(capsys, tmp_path: Path, args: list[str], problem: str) -> None:
    code, out, err = run_cli(capsys, *args, "--out", str(tmp_path / "out"))
    assert code == 2 and out == ""
    one_line_error(err, problem)
    assert not (tmp_path / "out").exists()


def test_a_sequence_id_that_is_no_id_is_refused(capsys, tmp_path: Path) -> None:
    from scene3d.io.sequences import read_sequence_folder, write_sequence_folder
    from scene3d.scene import Scene

    from scenes import NYU, room_frame

    frame, _ = room_frame()
    write_sequence_folder("walk", [Scene("walk_0", frame.rgb, frame.depth_m, NYU)], None, tmp_path / "walk")
    spec = json.loads((tmp_path / "walk" / "sequence.json").read_text())
    (tmp_path / "walk" / "sequence.json").write_text(json.dumps({**spec, "id": "Bad\nId"}))
    with pytest.raises(InputError, match="'id' must be a valid id"):
        read_sequence_folder(tmp_path / "walk")


@pytest.mark.slow
def test_a_sequence_asked_for_more_objects_than_fit_stops_and_says_so(
    capsys, tmp_path: Path, realdata
) -> None:
    scene = realdata / "sequences" / "icl_livingroom"
    args = [
        "sequence",
        "--scene",
        str(scene),
        "--per-image",
        "100000",
        "--no-previews",
        "--out",
        str(tmp_path / "o"),
    ]
    code, _, err = run_cli(capsys, *args)
    assert code == 0, err
    assert "of 100000 objects placed: the surfaces seen had no free spot for more" in err


# -- found by the third hostile pass (2026-12-15, the speed work) ----------------------------


def test_more_objects_per_image_than_any_image_holds_is_one_line(capsys, tmp_path: Path) -> None:
    """place compared the 3D composites with 2D pastes of a list that long (7 TiB)."""
    place = [
        "place",
        "--scene",
        "demo_shelf_0001",
        "--per-image",
        "1000000000000",
        "--out",
        str(tmp_path / "o"),
    ]
    code, out, err = run_cli(capsys, *place)
    assert code == 2 and out == ""
    one_line_error(err, "objects_per_image: must be at most 1000")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("inside", ["cache", "o/cache"])
def test_an_output_holding_the_cache_folder_is_refused(
    capsys, tmp_path: Path, monkeypatch, inside: str
) -> None:
    """The cache was written into the output before the output was checked."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path / inside))
    out = tmp_path / ("o" if inside == "o/cache" else "")
    place = ["place", "--scene", "demo_shelf_0001", "--per-image", "1", "--no-compare", "--overwrite"]
    code, _, err = run_cli(capsys, *place, "--out", str(out))
    assert code == 2
    one_line_error(err, "holds the input")


# --- Eighth hostile pass: BOP imports, checkpoints, experiment and augmentation bounds ---


def _bop_with_image_key(root: Path, key: str) -> Path:
    """test_bop_test_set's BOP root with image 0's entries copied under ``key`` in all three files."""
    from test_bop_test_set import make_bop

    scene = make_bop(root) / "test" / "000001"
    for name in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
        value = json.loads((scene / name).read_text())
        value[key] = value[next(iter(value))]
        (scene / name).write_text(json.dumps(value))
    return root


@pytest.mark.parametrize(
    ("key", "fragment"),
    [("²", "is not an image id"), ("0000", "name the same image")],
    ids=["superscript", "0000"],
)
def test_a_bop_image_key_that_is_no_id_or_names_an_image_twice_is_one_line(
    capsys, tmp_path: Path, key: str, fragment: str
) -> None:
    """'²' passed str.isdigit and int() raised (a traceback); '0000' beside '0' gave two COCO
    images with one id, which train and evaluate then refused."""
    from test_bop_test_set import OBJECTS

    first = next(iter(OBJECTS))
    key = key if key == "²" else f"{first:04d}"
    root = _bop_with_image_key(tmp_path / "bop", key)
    out = tmp_path / "coco"
    code, _, err = run_cli(capsys, "import", "bop-test", str(root), "--out", str(out))
    assert code == 2
    one_line_error(err, "scene_gt_info.json", fragment)
    assert not out.exists()


@pytest.mark.parametrize("case", ["ids-superscript", "diameter-inf", "names-id-twice"])
def test_objects_import_bop_refuses_what_it_took_or_tracebacked_on(capsys, tmp_path: Path, case: str) -> None:
    """`--ids ²` was a traceback; a models_info diameter of Infinity passed the diameter check
    (every difference is below 2% of infinity); a names file naming id 1 as `1` and
    `obj_000001` silently took the last."""
    from test_bop_models import _bop_folder

    models = _bop_folder(tmp_path / "bop", ids=(1,))
    data = tmp_path / "data"
    args = [str(models)]
    if case == "ids-superscript":
        args += ["--ids", "²"]
    elif case == "diameter-inf":
        (models / "models_info.json").write_text('{"1": {"diameter": Infinity}}')
    else:
        names = tmp_path / "names.yaml"
        names.write_text("1: ape\nobj_000001: can\n")
        args += ["--names", str(names)]
    code, _, err = run_cli(capsys, "--data-dir", str(data), "objects", "import", "bop", *args)
    assert code == 2
    one_line_error(
        err, {"ids-superscript": "--ids", "diameter-inf": "models_info.json"}.get(case, "names.yaml")
    )
    assert not (data / "objects").exists() or not any((data / "objects").iterdir())


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A model.pt of a one-iteration CenterNet, written as save_model writes it."""
    import torch

    from scene3d.detection.backends import backend
    from scene3d.detection.params import TrainParams
    from scene3d.detection.train import save_model

    params = TrainParams(iterations=1, batch=1, width=4)
    model = backend(params.model, params.width, None).build(2)
    path = tmp_path_factory.mktemp("ckpt") / "model.pt"
    save_model(model, ("a", "b"), params, path)
    assert torch.load(path, weights_only=True)["categories"]
    return path


@pytest.mark.parametrize(
    "case",
    ["tensor", "int-categories", "newline-category", "same-category", "resolution-1e9", "no-such-model"],
)
def test_a_checkpoint_with_wrong_contents_is_one_line_naming_it(
    capsys, tmp_path: Path, tiny_checkpoint: Path, case: str
) -> None:
    """Each was a traceback (IndexError, a join of ints, OpenCV's resize) or was believed
    (a category with a line break, two categories of one name), or blamed `--model`."""
    import torch

    from scene3d.detection.train import load_model

    saved = torch.load(tiny_checkpoint, weights_only=True)
    if case == "tensor":
        saved = torch.zeros(3)
    elif case == "int-categories":
        saved["categories"] = [0, 1]
    elif case == "newline-category":
        saved["categories"] = ["a\nb", "b"]
    elif case == "same-category":
        saved["categories"] = ["a", "a"]
    elif case == "resolution-1e9":
        saved["params"]["augment"] = {**saved["params"]["augment"], "resolution": 1e9}
    else:
        saved["params"]["model"] = "resnet9000"
    path = tmp_path / "model.pt"
    torch.save(saved, path)
    with pytest.raises(InputError) as error:
        load_model(path)
    assert error.value.where == str(path)
    assert "\n" not in error.value.reason.replace("'a\\nb'", "")


@pytest.mark.parametrize(
    ("training", "extra", "key"),
    [
        ("augment: {resolution: 0}", "", "training.augment.resolution"),
        ("augment: {resolution: -1}", "", "training.augment.resolution"),
        ("augment: {resolution: 1.0e+9}", "", "training.augment.resolution"),
        ("augment: {blur_sigma: -1}", "", "training.augment.blur_sigma"),
        ("augment: {hue: 1000}", "", "training.augment.hue"),
        ("augment: {scale: [-1, 0]}", "", "training.augment.scale"),
        ("seed: 0", "seeds_of: {A: [1180591620717411303424]}", "seeds_of.A"),
        ("seed: 0", "difference: [A, B]\nbootstrap_resamples: 1000000000000", "bootstrap_resamples"),
        ("seed: 0", "difference: [A, B]\nagainst: [A]", "against"),
    ],
    ids=[
        "res0",
        "res-neg",
        "res-1e9",
        "blur-neg",
        "hue-1000",
        "scale-neg",
        "seed-2^70",
        "resamples-1e12",
        "against-A",
    ],
)
def test_an_experiment_out_of_bounds_is_one_line_before_training(
    capsys, tmp_path: Path, training: str, extra: str, key: str
) -> None:
    """Resolution 0 or below and a negative scale were tracebacks after training began (a
    division by zero, numpy's uniform), 1e9 one in OpenCV, a seed of 2^70 one in torch,
    10^12 bootstrap resamples ran for ever and `against: [A]` compared A with itself."""
    data = tmp_path / "set"
    data.mkdir()
    config = tmp_path / "x.yaml"
    config.write_text(
        f"train_sets: {{A: {data}, B: {data}}}\ntests: {{real: {data}}}\n"
        f"training: {{iterations: 1, batch: 1, {training}}}\n{extra}\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "experiment", "--config", str(config), "--out", str(out))
    assert code == 2
    one_line_error(err, "x.yaml", key)
    assert not out.exists()


def test_a_training_seed_beyond_64_bits_is_one_line(capsys, tmp_path: Path) -> None:
    """torch.manual_seed raised an OverflowError-like ValueError (a traceback)."""
    code, _, err = run_cli(
        capsys, "train", "--train", str(tmp_path), "--out", str(tmp_path / "run"), "--seed", str(2**70)
    )
    assert code == 2
    one_line_error(err, "--seed")
    assert not (tmp_path / "run").exists()
