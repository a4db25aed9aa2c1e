"""The code stays in pieces a maintainer can hold: small signatures, modules of a readable size."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "scene3d"
DATA_TABLES = {"synth/rooms.py", "synth/demo_rooms.py"}
"""The procedural rooms' definitions: tables of furniture, read as data."""
MAX_PARAMETERS = 7
MAX_MODULE_LINES = 800


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_no_function_takes_more_than_seven_parameters() -> None:
    wide = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                a = node.args
                names = [
                    p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs) if p.arg not in ("self", "cls")
                ]
                count = len(names) + (a.vararg is not None) + (a.kwarg is not None)
                if count > MAX_PARAMETERS:
                    wide.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name} ({count})")
    assert wide == []


def test_no_module_is_over_800_lines_but_the_room_tables() -> None:
    long = [
        f"{path.relative_to(PACKAGE)} ({n})"
        for path in _modules()
        if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES
        and path.relative_to(PACKAGE).as_posix() not in DATA_TABLES
    ]
    assert long == []
    assert all((PACKAGE / table).is_file() for table in DATA_TABLES)
