"""Scene input that is wrong or hostile: scene.json nested too deep or holding a key twice, image
headers declaring more pixels than the budget, numbers that overflow, scene ids that are no ids or
that two scenes of one job share. Each is one line naming the file and the problem, with no
traceback or warning and nothing left behind. A member given as an absolute path inside its folder,
and a gravity whose norm overflows (it is scaled first), are accepted."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from tests_support import (
    JOB,
    SHELF,
    assert_refused_in_one_line,
    data_args,
    edit_spec,
    one_line_error,
    place,
    png_declaring,
    run_cli,
    scene_copy,
)


def nested_scene(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    spec = (scene / "scene.json").read_text()
    (scene / "scene.json").write_text(spec[:-2] + ', "metadata": {"a": ' + "[" * 50000 + "]" * 50000 + "}}")
    return place(tmp, scene), "scene.json", "nested more than"


def huge_header(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    (scene / "color.png").write_bytes(png_declaring(100000, 100000))
    return place(tmp, scene), "color.png", "pixels"


ONE_LINE_NO_WARNING = {
    "deeply-nested-json": nested_scene,
    "png-header-declaring-100000x100000": huge_header,
    "depth-scale-that-overflows": lambda tmp: (
        place(tmp, edit_spec(scene_copy(tmp), depth_scale_m=1e40)),
        "scene.json",
        "depth_scale_m",
    ),
}


@pytest.mark.parametrize("name", sorted(ONE_LINE_NO_WARNING))
def test_no_traceback_and_no_warning_where_one_line_is_promised(
    capsys, tmp_path: Path, monkeypatch, name: str
) -> None:
    monkeypatch.chdir(tmp_path)
    assert_refused_in_one_line(capsys, tmp_path, ONE_LINE_NO_WARNING[name], no_warning=True)


def duplicate_depth_key(tmp: Path) -> tuple[list[str], str, str]:
    scene = scene_copy(tmp)
    text = (scene / "scene.json").read_text()
    (scene / "scene.json").write_text(
        text.replace('"depth": "depth.png"', '"depth": "depth.png", "depth": "labels.png"')
    )
    return place(tmp, scene), "scene.json", "has the key 'depth' twice"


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


WRONG_INPUT = {
    "duplicate-json-key": duplicate_depth_key,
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
@pytest.mark.parametrize("name", sorted(WRONG_INPUT))
def test_wrong_input_is_refused_in_one_line(capsys, tmp_path: Path, name: str) -> None:
    assert_refused_in_one_line(capsys, tmp_path, WRONG_INPUT[name])


@pytest.mark.slow
def test_an_image_over_the_pixel_budget_is_refused_from_its_header(capsys, tmp_path: Path) -> None:
    scene = scene_copy(tmp_path)
    (scene / "color.png").write_bytes(png_declaring(9000, 9000, real=True))  # 81 million pixels
    code, _, err = run_cli(capsys, *place(tmp_path, scene))
    assert code == 2
    one_line_error(err, "color.png: image is 9000x9000, over the")


def overflowing_gravity(tmp: Path) -> tuple[list[str], str, str]:
    """The scene's own gravity times 1e300: finite numbers, whose norm overflows."""
    scene = scene_copy(tmp)
    gravity = json.loads((scene / "scene.json").read_text())["gravity"]
    return place(tmp, edit_spec(scene, gravity=[g * 1e300 for g in gravity])), "", ""


@pytest.mark.slow
def test_a_gravity_whose_norm_overflows_is_scaled_first(capsys, tmp_path: Path) -> None:
    args, _, _ = overflowing_gravity(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", RuntimeWarning)
        code, _, err = run_cli(capsys, *args)
    assert [str(w.message) for w in caught] == []
    assert code == 0, err


def test_a_member_given_as_an_absolute_path_inside_the_folder_imports(capsys, tmp_path: Path) -> None:
    source = scene_copy(tmp_path)
    edit_spec(source, color=str((source / "color.png").resolve()))
    code, _, err = run_cli(capsys, *data_args(tmp_path), "import", "folder", str(source), "--id", "abs")
    assert code == 0, err
    imported = tmp_path / "data" / "scenes" / "abs"
    assert json.loads((imported / "scene.json").read_text())["color"] == "color.png"
    assert (imported / "color.png").read_bytes() == (SHELF / "color.png").read_bytes()
