"""The catalog commands end to end: dataset imports, fetch, the object library."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_io_nyu_labeled import make_frames, write_labeled_mat

from tests_support import run_cli, serve_bytes

BIGBIRD = "objects/bigbird/honey_bunches"


@pytest.fixture
def data(tmp_path: Path) -> Path:
    return tmp_path / "data"


def test_fetch_downloads_resumes_and_imports_the_labeled_set(capsys, tmp_path: Path, data: Path) -> None:
    mat = write_labeled_mat(tmp_path / "small.mat", make_frames())
    with serve_bytes(mat.read_bytes()) as server:
        server.cut_after = mat.stat().st_size // 2
        code, _, err = run_cli(
            capsys, "--data-dir", str(data), "fetch", "nyu-labeled", "--url", f"{server.url}/file"
        )
        assert code == 2 and "run the same command to resume" in err
        code, out, _ = run_cli(
            capsys, "--data-dir", str(data), "fetch", "nyu-labeled", "--url", f"{server.url}/file"
        )
        assert code == 0, out
        assert server.requests[-1].startswith("bytes=")
    assert (data / "downloads" / "nyu_depth_v2_labeled.mat").read_bytes() == mat.read_bytes()
    _, out, _ = run_cli(capsys, "--data-dir", str(data), "scenes", "list")
    ids = [line.split("\t")[0] for line in out.splitlines()]
    for expected in ("nyu_kitchen_0001", "nyu_kitchen_0002", "nyu_bedroom_0001", "nyu_bedroom_0002"):
        assert expected in ids
    _, out, _ = run_cli(capsys, "--data-dir", str(data), "scenes", "show", "nyu_bedroom_0002")
    shown = json.loads(out)
    assert shown["metadata"]["scene"] == "bedroom_0012" and shown["metadata"]["frame_index"] == 3
    assert set(shown["labels"]) == {"wall", "floor", "cabinet"}


def test_fetch_of_a_file_that_is_not_hdf5(capsys, tmp_path: Path, data: Path) -> None:
    with serve_bytes(b"<html>not found</html>" * 10) as server:
        code, _, err = run_cli(
            capsys, "--data-dir", str(data), "fetch", "nyu-labeled", "--url", f"{server.url}/file"
        )
    assert code == 2 and err.count("\n") == 1 and "nyu_depth_v2_labeled.mat" in err and "removed" in err
    assert not (data / "scenes").exists()
    assert list((data / "downloads").iterdir()) == []


def test_unknown_nyu_id_names_the_fetch_command(capsys, data: Path, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys, "--data-dir", str(data), "place", "--scene", "nyu_kitchen_0001", "--out", str(tmp_path / "o")
    )
    assert code == 2 and "scene3d fetch nyu-labeled" in err


def test_import_nyu_raw_and_tum_frames(capsys, realdata: Path, data: Path) -> None:
    scenes = realdata / "scenes"
    code, _, _ = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "import",
        "nyu-raw",
        str(scenes / "nyu_raw_basement/rgb.ppm"),
        str(scenes / "nyu_raw_basement/depth_raw.pgm"),
        "--id",
        "nyu_raw_basement",
    )
    assert code == 0
    _, out, _ = run_cli(capsys, "--data-dir", str(data), "scenes", "show", "nyu_raw_basement")
    assert json.loads(out)["depth_m"]["median"] == pytest.approx(3.3, abs=0.15)
    code, _, _ = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "import",
        "tum",
        str(scenes / "tum_office/rgb.png"),
        "--depth",
        str(scenes / "tum_office/depth.png"),
        "--id",
        "tum_office",
    )
    assert code == 0
    _, out, _ = run_cli(capsys, "--data-dir", str(data), "scenes", "show", "tum_office")
    shown = json.loads(out)
    assert shown["depth_m"]["median"] == pytest.approx(2.4, abs=0.1)
    assert shown["holes"] == pytest.approx(0.19, abs=0.01)


def test_objects_list_on_a_fresh_clone(capsys, data: Path) -> None:
    code, out, _ = run_cli(capsys, "--data-dir", str(data), "objects", "list")
    names = [line.split("\t")[0] for line in out.splitlines()]
    assert code == 0
    for base in ("soda_can", "cereal_box", "mug", "bowl", "bottle"):
        assert f"{base}_0" in names and f"{base}_2" in names
    code, out, _ = run_cli(capsys, "--data-dir", str(data), "objects", "show", "mug_1")
    shown = json.loads(out)
    assert (
        shown["category"] == "mug" and shown["kind"] == "mesh" and shown["height_m"] == pytest.approx(0.095)
    )


@pytest.mark.slow
def test_imported_mesh_and_crop_are_placed(capsys, realdata: Path, data: Path, tmp_path: Path) -> None:
    banana = realdata / "meshes/ycb_banana/textured_simple_reoriented.obj"
    code, out, _ = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "objects",
        "import",
        "mesh",
        str(banana),
        "--unit",
        "m",
        "--category",
        "banana",
        "--name",
        "ycb_banana",
    )
    assert code == 0 and "ycb_banana" in out
    crop = realdata / BIGBIRD
    code, out, _ = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "objects",
        "import",
        "crop",
        str(crop / "NP1_123.jpg"),
        "--mask",
        str(crop / "NP1_123.pbm"),
        "--height-m",
        "0.27",
        "--category",
        "cereal_box",
        "--name",
        "honey_bunches",
    )
    assert code == 0 and "0.270 m tall" in out
    _, out, _ = run_cli(capsys, "--data-dir", str(data), "objects", "show", "ycb_banana")
    assert max(json.loads(out)["extents_m"]) == pytest.approx(0.196, abs=0.002)
    code, out, err = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "place",
        "--scene",
        "demo_kitchen_0001",
        "--per-image",
        "4",
        "--assets",
        "ycb_banana,honey_bunches,mug",
        "--no-compare",
        "--out",
        str(tmp_path / "out"),
    )
    assert code == 0, err
    coco = json.loads((tmp_path / "out" / "coco.json").read_text())
    assert {c["name"] for c in coco["categories"]} == {"banana", "cereal_box", "mug"}


def test_unknown_object_is_one_line(capsys, data: Path, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "place",
        "--scene",
        "demo_kitchen_0001",
        "--assets",
        "soda_cna",
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 2 and err.count("\n") == 1 and "did you mean soda_can" in err
    assert not (tmp_path / "o").exists()


def test_zero_face_mesh_import_is_one_line(capsys, data: Path, tmp_path: Path) -> None:
    (tmp_path / "empty.obj").write_text("v 0 0 0\n")
    code, _, err = run_cli(
        capsys,
        "--data-dir",
        str(data),
        "objects",
        "import",
        "mesh",
        str(tmp_path / "empty.obj"),
        "--unit",
        "m",
        "--category",
        "x",
    )
    assert code == 2 and err.count("\n") == 1 and "empty.obj: mesh has no faces" in err
    assert not (data / "objects").exists()
