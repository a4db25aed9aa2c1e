"""Object input that is wrong or hostile: meshes with no volume or no centre of mass, textures that
cannot be read or are decompression bombs, sprite heights and categories out of bounds, a built-in
object name taken by an import, BOP model folders with a bad id, diameter or names file. Each is
one line naming the file, with nothing imported; any valid category reads back as itself."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
import yaml
from PIL import Image

from tests_support import (
    assert_refused_in_one_line,
    data_args,
    one_line_error,
    png_declaring,
    run_cli,
)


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
    of mass is NaN, from which its stable-pose search never returns; its hull is a solid tetrahedron."""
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


WRONG_INPUT = {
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
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(WRONG_INPUT))
def test_wrong_input_is_refused_in_one_line(capsys, tmp_path: Path, name: str) -> None:
    assert_refused_in_one_line(capsys, tmp_path, WRONG_INPUT[name])


@pytest.mark.slow
@pytest.mark.parametrize("category", ["no", "yes", "null", "1", "[x]", "a: b"])
def test_any_category_reads_back_from_data_yaml_as_itself(capsys, tmp_path: Path, category: str) -> None:
    assert run_cli(capsys, *crop_import(tmp_path, "0.2", category))[0] == 0
    out = tmp_path / "out"
    job = ["generate", "--scenes", "demo_shelf_0001", "--assets", "crop", "--images", "1", "--per-image", "1"]
    code, _, err = run_cli(capsys, *data_args(tmp_path), *job, "--formats", "yolo", "--out", str(out))
    assert code == 0, err
    assert yaml.safe_load((out / "data.yaml").read_text())["names"] == {0: category}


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


@pytest.mark.parametrize("case", ["ids-superscript", "diameter-inf", "names-id-twice"])
def test_objects_import_bop_refuses_a_bad_id_an_infinite_diameter_or_a_name_given_twice(
    capsys, tmp_path: Path, case: str
) -> None:
    """`--ids ²` is a digit to str.isdigit but no integer to int(); a models_info diameter of
    Infinity would pass a relative size check (every difference is below 2% of infinity); a
    names file naming id 1 as both `1` and `obj_000001` gives it two names."""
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
