"""Sequence input that is wrong or asks too much: a sequence.json id that is no id, and more objects
per frame than the surfaces seen can hold (placement stops and says how many were placed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scene3d.errors import InputError

from tests_support import run_cli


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
        "1000",
        "--no-previews",
        "--out",
        str(tmp_path / "o"),
    ]
    code, _, err = run_cli(capsys, *args)
    assert code == 0, err
    assert "of 1000 objects placed: the surfaces seen had no free spot for more" in err
