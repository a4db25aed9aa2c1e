"""Shared fixtures: one renderer per test session, the real data folder, scene builders."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from scene3d.camera import Intrinsics
from scene3d.io.images import read_image, read_rgb
from scene3d.render import PyrenderRenderer
from scene3d.scene import Scene

REALDATA = Path(
    os.environ.get("SCENE3D_REALDATA", Path(__file__).resolve().parents[2] / "shared" / "realdata")
)


_TEST_CACHE: list[str] = []


def pytest_configure(config) -> None:
    """Tests keep their cache (scene3d.store.cache) out of the user's home: one folder per run,
    removed at its end."""
    if not os.environ.get("SCENE3D_CACHE", "").strip():
        _TEST_CACHE.append(tempfile.mkdtemp(prefix="scene3d-test-cache-"))
        os.environ["SCENE3D_CACHE"] = _TEST_CACHE[0]


def pytest_unconfigure(config) -> None:
    for folder in _TEST_CACHE:
        shutil.rmtree(folder, ignore_errors=True)


TABLETOP_INTRINSICS = Intrinsics(598.7568, 598.7568, 326.3443, 250.2448, 640, 480)


@pytest.fixture(scope="session")
def renderer():
    engine = PyrenderRenderer()
    yield engine
    engine.close()


@pytest.fixture(scope="session")
def realdata() -> Path:
    if not REALDATA.is_dir():
        pytest.skip(
            f"real RGB-D fixtures not found at {REALDATA} (they live in ../shared/realdata beside the repo)"
        )
    return REALDATA


def tabletop_scene(realdata: Path, frame: int) -> Scene:
    """Frame ``frame`` of misc3d_tabletop: uint16 millimetre depth registered to colour."""
    folder = realdata / "scenes" / "misc3d_tabletop"
    depth = read_image(folder / f"depth_{frame:06d}.png").astype(np.float32) / 1000.0
    rgb = read_rgb(folder / f"color_{frame:06d}.png")
    return Scene(f"misc3d_tabletop_{frame}", rgb, depth, TABLETOP_INTRINSICS)
