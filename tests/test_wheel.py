"""The wheel is what a user outside the clone gets: it must hold the built-in scenes."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_a_wheel_installed_outside_the_clone_lists_and_places_the_built_in_scenes(tmp_path: Path) -> None:
    """``pip wheel .`` installed into a fresh virtualenv (its dependencies taken from this one's
    site-packages, without the editable scene3d) runs ``scenes list`` and ``place`` from /tmp."""
    build = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(REPO)]
    subprocess.run([*build, "-w", str(tmp_path / "dist")], check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("scene3d-*.whl")
    fresh = tmp_path / "venv"
    venv.create(fresh, with_pip=True)
    python = fresh / "bin" / "python"
    install = [str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)]
    subprocess.run(install, check=True, capture_output=True)
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    # the dependencies, as a plain path: .pth files there (the editable scene3d) are not run
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SCENE3D_ASSETS", "SCENE3D_DATA")}
    env["SCENE3D_DATA"] = str(tmp_path / "data")
    scene3d = [str(fresh / "bin" / "scene3d")]
    listed = subprocess.run([*scene3d, "scenes", "list"], cwd="/tmp", env=env, capture_output=True, text=True)
    assert listed.returncode == 0, listed.stderr
    kitchen = dict(line.split("\t") for line in listed.stdout.splitlines())["demo_kitchen_0001"]
    assert Path(kitchen).is_relative_to(Path(site)) and not Path(kitchen).is_relative_to(REPO)
    out = tmp_path / "out"
    place = [*scene3d, "place", "--scene", "demo_kitchen_0001", "--no-compare", "--out", str(out)]
    placed = subprocess.run(place, cwd="/tmp", env=env, capture_output=True, text=True)
    assert placed.returncode == 0, placed.stderr
    assert (out / "coco.json").is_file() and (out / "images" / "000000.png").is_file()
