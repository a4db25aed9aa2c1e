"""The package's layers, read from its source (ast, nothing imported): the bottom layer (errors,
settings, what scene3d keeps on disk for itself, the checks of values read back) stands on no
other scene3d module, and the stages of the pipeline never reach up to the edge (the readers
and writers of users' formats), the jobs, the command line or the detectors."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "scene3d"

BOTTOM = ("scene3d.errors", "scene3d.settings", "scene3d.store", "scene3d.checks")
"""Modules (a package: all of its modules) that import from scene3d only each other."""

STAGES = (
    "scene3d.scene",
    "scene3d.camera",
    "scene3d.geometry",
    "scene3d.geometry_records",
    "scene3d.point_cloud",
    "scene3d.plane_fitting",
    "scene3d.gravity",
    "scene3d.support_surfaces",
    "scene3d.placement",
    "scene3d.render",
    "scene3d.compose",
    "scene3d.appearance",
    "scene3d.light",
    "scene3d.annotate",
    "scene3d.pipeline",
    "scene3d.objects",
    "scene3d.library",
    "scene3d.library_drawing",
    "scene3d.library_meshes",
    "scene3d.sensor",
    "scene3d.composite",
    "scene3d.world",
    "scene3d.masks",
    "scene3d.timing",
)
"""The pipeline's stages and the records they pass on (scene3d.timing: the stages' clock)."""

ABOVE_STAGES = (
    "scene3d.io",
    "scene3d.writers",
    "scene3d.reports",
    "scene3d.baseline",
    "scene3d.jobs",
    "scene3d.cli",
    "scene3d.detection",
)
"""What the stages may not import: the edge (scene3d.io reads users' scenes and objects,
scene3d.writers and scene3d.reports write datasets and pictures), the 2D baseline, the jobs, the
command line and the detectors, all of which stand on the stages."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in prefixes)


def _imports(name: str, path: Path) -> set[str]:
    """The dotted names from scene3d that the module ``name`` at ``path`` imports anywhere in it
    (at the top, inside functions, under TYPE_CHECKING), relative imports resolved;
    ``from a.b import c`` gives both ``a.b`` and ``a.b.c`` (c may be a module)."""
    package = (name if path.name == "__init__.py" else name.rpartition(".")[0]).split(".")
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[: len(package) - node.level + 1]) if node.level else ""
            module = ".".join(part for part in (base, node.module) if part)
            found |= {module, *(f"{module}.{alias.name}" for alias in node.names)}
    return {m for m in found if _within(m, ("scene3d",))}


def _module_of(name: str, known: dict[str, Path]) -> str:
    """The module ``name`` is or lies in (scene3d.store.cache.cached_record: scene3d.store.cache)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name


def _scene3d_imports(name: str) -> set[str]:
    """The scene3d modules the module ``name`` imports (the package scene3d itself left out)."""
    known = _modules()
    return {_module_of(m, known) for m in _imports(name, known[name])} - {"scene3d"}


def test_the_rules_name_modules_that_exist() -> None:
    """A module renamed or moved must be named again here, not drop out of its rule unseen."""
    known = _modules()
    for prefix in (*BOTTOM, *STAGES, *ABOVE_STAGES):
        assert any(_within(name, (prefix,)) for name in known), f"{prefix} is no module of scene3d"


@pytest.mark.parametrize("name", sorted(n for n in _modules() if _within(n, BOTTOM)))
def test_the_bottom_layer_stands_on_nothing_else_of_scene3d(name: str) -> None:
    outside = {m for m in _scene3d_imports(name) if not _within(m, BOTTOM)}
    assert not outside, f"{name} (bottom layer) imports {sorted(outside)}"


@pytest.mark.parametrize("name", sorted(n for n in _modules() if _within(n, STAGES)))
def test_no_stage_reaches_up_to_the_edge_jobs_or_command_line(name: str) -> None:
    above = {m for m in _scene3d_imports(name) if _within(m, ABOVE_STAGES)}
    assert not above, f"{name} (a stage) imports {sorted(above)}"


def test_the_rules_see_every_kind_of_import(tmp_path: Path) -> None:
    """The reading above catches imports at the top, in functions and relative ones."""
    source = (
        "import scene3d.io.catalog\n"
        "from scene3d.jobs import generate\n"
        "from ..cli import main\n"
        "def later():\n"
        "    from ..detection.train import train\n"
    )
    path = tmp_path / "scene3d" / "store" / "probe.py"
    path.parent.mkdir(parents=True)
    path.write_text(source)
    known = _modules()
    found = {_module_of(m, known) for m in _imports("scene3d.store.probe", path)}
    assert {"scene3d.io.catalog", "scene3d.jobs.generate", "scene3d.cli", "scene3d.detection.train"} <= found
