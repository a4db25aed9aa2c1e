"""``--resume`` over an output that was damaged or no longer matches its job: missing or truncated
images, records and BOP masks are made again, to the bytes of the uninterrupted job; a damaged
job.json, a scene changed since the job started, or a folder where a file belongs is one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from scene3d.cli import main

from tests_support import JOB, OFFICE, SHELF, assert_same_tree, data_args, listing, one_line_error, run_cli


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished two-image job (BOP too, so records name the BOP files)."""
    out = tmp_path_factory.mktemp("resume") / "finished"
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
