"""The bad-input corpus: every case gets one line naming the file (or id) and the problem, exit 2,
and leaves no output behind. Each case builds its broken input in a fresh folder."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from scene3d.io.catalog import assets_dir

from scenes import room_frame
from tests_support import run_cli

DEMO = assets_dir() / "scenes" / "demo_kitchen_0001"

Case = Callable[[Path], tuple[list[str], str, str]]
"""A case: (tmp folder) -> (command line, the file or id the message names, the problem it states)."""


def scene_copy(tmp: Path, damage: Callable[[Path], None]) -> Path:
    folder = tmp / "scene"
    shutil.copytree(DEMO, folder)
    damage(folder)
    return folder


def edit_spec(change: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        spec = json.loads((folder / "scene.json").read_text())
        change(spec)
        (folder / "scene.json").write_text(json.dumps(spec))

    return damage


def place(folder: Path, tmp: Path, *extra: str) -> list[str]:
    return ["place", "--scene", str(folder), "--no-compare", "--out", str(tmp / "out"), *extra]


def scene_case(damage: Callable[[Path], None], names: str, problem: str) -> Case:
    def case(tmp: Path) -> tuple[list[str], str, str]:
        return place(scene_copy(tmp, damage), tmp), names, problem

    return case


def truncate(name: str, keep: int) -> Callable[[Path], None]:
    return lambda f: (f / name).write_bytes((f / name).read_bytes()[:keep])


def write_image(name: str, image: np.ndarray) -> Callable[[Path], None]:
    return lambda f: cv2.imwrite(str(f / name), image)


def set_intrinsic(key: str, value: object) -> Callable[[Path], None]:
    return edit_spec(lambda spec: spec["intrinsics"].__setitem__(key, value))


def mesh_case(write: Callable[[Path], None], unit: str, problem: str) -> Case:
    def case(tmp: Path) -> tuple[list[str], str, str]:
        path = tmp / "thing.obj"
        write(path)
        args = ["--data-dir", str(tmp / "data"), "objects", "import", "mesh", str(path), "--unit", unit]
        return [*args, "--category", "thing"], "thing.obj", problem

    return case


def export(mesh: trimesh.Trimesh) -> Callable[[Path], None]:
    return lambda path: path.write_text(trimesh.exchange.obj.export_obj(mesh))


def crop_case(image: np.ndarray | bytes, mask: np.ndarray, names: str, problem: str) -> Case:
    def case(tmp: Path) -> tuple[list[str], str, str]:
        if isinstance(image, bytes):
            (tmp / "crop.jpg").write_bytes(image)
        else:
            cv2.imwrite(str(tmp / "crop.jpg"), image)
        cv2.imwrite(str(tmp / "mask.png"), mask)
        args = ["--data-dir", str(tmp / "data"), "objects", "import", "crop", str(tmp / "crop.jpg")]
        return (
            [*args, "--mask", str(tmp / "mask.png"), "--height-m", "0.2", "--category", "box"],
            names,
            problem,
        )

    return case


def yaml_case(command: str, text: str, problem: str) -> Case:
    def case(tmp: Path) -> tuple[list[str], str, str]:
        (tmp / "job.yaml").write_text(text)
        return [command, "--config", str(tmp / "job.yaml"), "--out", str(tmp / "out")], "job.yaml", problem

    return case


def walls_only(tmp: Path) -> tuple[list[str], str, str]:
    from scene3d.io.folder import write_scene_folder
    from scene3d.scene import Scene

    frame, _ = room_frame(pitch_deg=-10, known_gravity=True)  # looking up at the walls: no floor, no table
    scene = Scene("walls", frame.rgb, frame.depth_m, frame.intrinsics, gravity=frame.gravity)
    write_scene_folder(scene, tmp / "walls")
    return place(tmp / "walls", tmp), "walls", "no upward-facing level surface"


def broken_checkpoint(tmp: Path) -> tuple[list[str], str, str]:
    (tmp / "model.pt").write_bytes(b"\x80\x04not a checkpoint")
    (tmp / "test").mkdir()
    (tmp / "test" / "coco.json").write_text('{"images": [], "annotations": [], "categories": []}')
    args = [
        "evaluate",
        "--model",
        str(tmp / "model.pt"),
        "--test",
        str(tmp / "test"),
        "--out",
        str(tmp / "out"),
    ]
    return args, "model.pt", "is not a scene3d detector checkpoint"


def resume_nothing(tmp: Path) -> tuple[list[str], str, str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "stray.txt").write_text("x")
    args = ["generate", "--scenes", "demo_shelf_0001", "--out", str(tmp / "out"), "--resume"]
    return args, "out", "no job.json"


FLAT_BOX = trimesh.creation.box((0.1, 0.1, 0.1))
CASES: dict[str, Case] = {
    "truncated-colour-png": scene_case(truncate("color.png", 200), "color.png", "not a readable image"),
    "corrupt-depth-png": scene_case(
        lambda f: (f / "depth.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4),
        "depth.png",
        "not a",
    ),
    "eight-bit-depth": scene_case(
        write_image("depth.png", np.full((480, 640), 90, np.uint8)), "depth.png", "16-bit"
    ),
    "all-holes-depth": scene_case(
        write_image("depth.png", np.zeros((480, 640), np.uint16)), "depth.png", "no valid reading"
    ),
    "depth-size-mismatch": scene_case(
        write_image("depth.png", np.full((240, 320), 900, np.uint16)), "depth.png", "320x240 but intrinsics"
    ),
    "colour-size-mismatch": scene_case(
        write_image("color.png", np.zeros((240, 320, 3), np.uint8)), "color.png", "320x240 but intrinsics"
    ),
    "missing-depth-file": scene_case(lambda f: (f / "depth.png").unlink(), "depth.png", "file not found"),
    "missing-intrinsics": scene_case(
        edit_spec(lambda spec: spec.pop("intrinsics")), "scene.json", "intrinsics"
    ),
    "non-finite-focal-length": scene_case(set_intrinsic("fx", "nan"), "scene.json", "fx"),
    "intrinsics-wider-than-the-image": scene_case(
        set_intrinsic("width", 1280), "color.png", "is 640x480 but intrinsics say 1280x480"
    ),
    "scene-json-not-json": scene_case(lambda f: (f / "scene.json").write_text("{oops"), "scene.json", "JSON"),
    "unknown-scene-field": scene_case(
        edit_spec(lambda spec: spec.update(colour="x.png")), "scene.json", "colour"
    ),
    "member-escapes-the-folder": scene_case(
        edit_spec(lambda spec: spec.update(color="../color.png")),
        "scene.json",
        "points outside the folder",
    ),
    "zero-gravity": scene_case(
        edit_spec(lambda spec: spec.update(gravity=[0, 0, 0])), "scene.json", "gravity"
    ),
    "negative-depth-scale": scene_case(
        edit_spec(lambda spec: spec.update(depth_scale_m=-0.001)), "scene.json", "depth_scale_m"
    ),
    "labels-of-the-wrong-size": scene_case(
        write_image("labels.png", np.zeros((100, 100), np.uint8)), "labels.png", "100x100"
    ),
    "unknown-scene-id": lambda tmp: (place("no_such_room_7", tmp), "no_such_room_7", "unknown scene"),
    "no-support-surface": walls_only,
    "mesh-with-no-faces": mesh_case(
        lambda path: path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "m", "no faces"
    ),
    "millimetre-mesh-declared-metres": mesh_case(
        export(trimesh.creation.box((120.0, 80.0, 200.0))), "m", "mm"
    ),
    "mesh-file-not-a-mesh": mesh_case(
        lambda path: path.write_bytes(b"\x00\x01garbage\xff" * 50), "m", "thing.obj"
    ),
    "crop-mask-of-the-wrong-size": crop_case(
        np.full((100, 80, 3), 200, np.uint8), np.zeros((50, 40), np.uint8), "mask.png", "50"
    ),
    "crop-image-corrupt": crop_case(
        b"\xff\xd8\xff garbage", np.zeros((50, 40), np.uint8), "crop.jpg", "not a readable image"
    ),
    "empty-object-list": lambda tmp: (place(DEMO, tmp, "--assets", ","), "assets", "no object given"),
    "unknown-object": lambda tmp: (place(DEMO, tmp, "--assets", "teapot_9"), "teapot_9", "unknown object"),
    "unknown-format": lambda tmp: (place(DEMO, tmp, "--formats", "coco,kitti"), "formats", "kitti"),
    "yaml-unknown-key": yaml_case(
        "generate", "scenes: [demo_shelf_0001]\nimagess: 3\n", "unknown key(s) imagess"
    ),
    "yaml-wrong-type": yaml_case(
        "generate", "scenes: [demo_shelf_0001]\nseed: seven\n", "seed: expected an integer"
    ),
    "experiment-unknown-key": yaml_case(
        "experiment", "train_sets: {a: b}\ntest: c\nbatchsize: 4\n", "batchsize"
    ),
    "broken-detector-checkpoint": broken_checkpoint,
    "train-folder-without-coco": lambda tmp: (
        ["train", "--train", str(tmp), "--out", str(tmp / "out")],
        str(tmp),
        "has no coco.json",
    ),
    "resume-without-a-job": resume_nothing,
    "negative-object-count": lambda tmp: (
        place(DEMO, tmp, "--per-image", "-3"),
        "--per-image",
        "must be between 1 and 1000, got -3",
    ),
}


def test_the_corpus_has_at_least_25_cases() -> None:
    assert len(CASES) >= 25


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_gets_one_line_exit_2_and_no_output(capsys, tmp_path: Path, name: str) -> None:
    args, names, problem = CASES[name](tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    code, stdout, err = run_cli(capsys, *args)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("scene3d"), err
    assert names in err and problem in err, err
    assert stdout == ""
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert after == before, "bad input must leave nothing behind"
