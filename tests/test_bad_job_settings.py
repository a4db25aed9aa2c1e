"""Command-line options and job files that are wrong: abbreviated or renamed options, negative seeds,
path arguments of the wrong kind (a file where a folder belongs and the other way round, an empty
``--out`` or the current folder), YAML with a key twice or an alias bomb. Each is one line, exit 2,
no traceback or warning, nothing written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests_support import (
    SHELF,
    assert_refused_in_one_line,
    data_args,
    one_line_error,
    place,
    run_cli,
)


@pytest.mark.parametrize(
    "args, problem",
    [
        (["place", "--scene", "demo_shelf_0001", "--n", "2"], "--n is now --images"),
        (["place", "--scene", "demo_shelf_0001", "--per", "2"], "unrecognized arguments: --per"),
        (["sequence", "--scene", "x", "--max-pose-disagreement-m", "nan"], "expected a number, got 'nan'"),
        (["sequence", "--scene", "x", "--max-pose-disagreement-m", "0"], "must be between 1e-06 and 100"),
        (["sequence", "--scene", "x", "--max-pose-disagreement", "1"], "is now --max-pose-disagreement-m"),
        (["place", "--scene", "demo_shelf_0001", "--no-sensor-effects"], "is now --no-blur-noise"),
        (["place", "--scene", "demo_shelf_0001", "--shadow", "1.5"], "must be between 0 and 1, got 1.5"),
        (["place", "--scene", "demo_shelf_0001", "--upright", "x"], "expected a number, got 'x'"),
        (["sequence", "--scene", "x", "--min-visible", "0.5"], "unrecognized arguments: --min-visible"),
    ],
    ids=[
        "old-n-in-place",
        "abbreviated-option",
        "nan-pose-limit",
        "zero-pose-limit",
        "old-pose-limit",
        "old-sensor-effects",
        "shadow-beyond-one",
        "upright-not-a-number",
        "frame-only-setting-in-a-video",
    ],
)
def test_option_mistakes_are_one_line(capsys, tmp_path: Path, args: list[str], problem: str) -> None:
    code, out, err = run_cli(capsys, *args, "--out", str(tmp_path / "out"))
    assert code == 2 and out == ""
    one_line_error(err, problem)
    assert not (tmp_path / "out").exists()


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
        "seed: must be at least 0",
    )


def out_here(tmp: Path) -> tuple[list[str], str, str]:
    """``--out .`` run in an empty folder (the test runs in ``tmp``)."""
    (tmp / "here").mkdir()
    os.chdir(tmp / "here")
    return ["place", "--scene", "demo_shelf_0001", "--no-compare", "--out", "."], ".", "the current folder"


ONE_LINE_NO_WARNING = {
    "negative-seed": lambda tmp: (
        place(tmp, "demo_shelf_0001", "--seed", "-1"),
        "--seed",
        "must be at least 0",
    ),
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
}


@pytest.mark.parametrize("name", sorted(ONE_LINE_NO_WARNING))
def test_no_traceback_and_no_warning_where_one_line_is_promised(
    capsys, tmp_path: Path, monkeypatch, name: str
) -> None:
    monkeypatch.chdir(tmp_path)
    assert_refused_in_one_line(capsys, tmp_path, ONE_LINE_NO_WARNING[name], no_warning=True)


WRONG_INPUT = {
    "duplicate-yaml-key": lambda tmp: (
        ((tmp / "job.yaml").write_text("scenes: [demo_shelf_0001]\nseed: 1\nseed: 2\n") and None)
        or ["generate", "--config", str(tmp / "job.yaml"), "--out", str(tmp / "out")],
        "job.yaml",
        "duplicate key 'seed'",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(WRONG_INPUT))
def test_wrong_input_is_refused_in_one_line(capsys, tmp_path: Path, name: str) -> None:
    assert_refused_in_one_line(capsys, tmp_path, WRONG_INPUT[name])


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
