"""Fuzzing the loaders: damaged versions of real, valid inputs either load or raise InputError
naming the file, never anything else; JSON and YAML files with a key twice, nested deeper
than MAX_NESTING or larger than their limit get that InputError. Each loader gets a bounded
number of examples (FUZZ_EXAMPLES, fixed ones: the run is repeatable), so the module takes
well under a minute in CI; SCENE3D_FUZZ_EXAMPLES=2000 (and SCENE3D_FUZZ_RANDOM=1 for new
examples) fuzzes longer."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scene3d.io.files
from scene3d.errors import InputError
from scene3d.io.catalog import assets_dir
from scene3d.io.files import MAX_NESTING, nesting, read_settings
from scene3d.io.folder import load_scene_folder
from scene3d.io.images import encode_png, read_image
from scene3d.io.nyu_raw import read_disparity_pgm
from scene3d.io.objects import import_mesh, load_object, save_object
from scene3d.io.sunrgbd import read_intrinsics, read_rtilt
from scene3d.io.tum import read_file_list
from scene3d.library import soda_can

FUZZ_EXAMPLES = int(os.environ.get("SCENE3D_FUZZ_EXAMPLES", "60"))
FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    derandomize=os.environ.get("SCENE3D_FUZZ_RANDOM") != "1",
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
DEMO = assets_dir() / "scenes" / "demo_kitchen_0001"


@st.composite
def damaged(draw, original: bytes) -> bytes:
    """``original`` cut short, overwritten, spliced with junk or with a span removed (1-3 times)."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.integers(0, max(0, len(data) - 1)))
        kind = draw(st.sampled_from(["truncate", "overwrite", "insert", "delete"]))
        junk = draw(st.binary(min_size=1, max_size=16))
        if kind == "truncate":
            del data[where:]
        elif kind == "overwrite":
            data[where : where + len(junk)] = junk
        elif kind == "insert":
            data[where:where] = junk
        else:
            del data[where : where + draw(st.integers(1, 64))]
    return bytes(data)


def loads_or_says_why(load: Callable[[], object], where: Path) -> None:
    """``load()`` succeeds, or raises InputError about ``where`` (or a file inside it)."""
    try:
        load()
    except InputError as error:
        assert error.where.startswith(str(where)), f"the error names {error.where}, not {where}"
        assert "\n" not in error.reason


@pytest.fixture(scope="module")
def scratch():
    folder = Path(tempfile.mkdtemp(prefix="fuzz_"))
    yield folder
    shutil.rmtree(folder)


def copy_with_field(source: Path, folder: Path, description: str, key: str, value: object) -> Path:
    """``source`` copied to ``folder`` with field ``key`` of its JSON ``description`` set to ``value``."""
    shutil.copytree(source, folder)
    spec = json.loads((folder / description).read_text())
    spec[key] = value
    (folder / description).write_text(json.dumps(spec))
    return folder


def fresh(scratch: Path, name: str) -> Path:
    path = scratch / name
    shutil.rmtree(path, ignore_errors=True)
    return path


@FUZZ
@given(st.data())
def test_png_images(scratch: Path, data) -> None:
    original = encode_png(np.arange(48 * 64, dtype=np.uint16).reshape(48, 64) * 20)
    path = scratch / "depth.png"
    path.write_bytes(data.draw(damaged(original)))
    loads_or_says_why(lambda: read_image(path), path)


@FUZZ
@given(st.data())
def test_scene_folder_json(scratch: Path, data) -> None:
    folder = fresh(scratch, "scene_json")
    shutil.copytree(DEMO, folder)
    spec = folder / "scene.json"
    spec.write_bytes(data.draw(damaged(spec.read_bytes())))
    loads_or_says_why(lambda: load_scene_folder(folder), folder)


# no subnormal floats: torch, once imported by other tests, sets the CPU to flush them to zero
JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**40), 2**40)
    | st.floats(allow_subnormal=False)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


@FUZZ
@given(
    st.sampled_from(["id", "color", "depth", "depth_scale_m", "intrinsics", "labels", "gravity"]), JSON_VALUES
)
def test_scene_folder_field_values(scratch: Path, key: str, value: object) -> None:
    folder = copy_with_field(DEMO, fresh(scratch, "scene_values"), "scene.json", key, value)
    loads_or_says_why(lambda: load_scene_folder(folder), folder)


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(["color.png", "depth.png", "labels.png"]), st.data())
def test_scene_folder_images(scratch: Path, name: str, data) -> None:
    folder = fresh(scratch, "scene_images")
    shutil.copytree(DEMO, folder)
    image = folder / name
    image.write_bytes(data.draw(damaged(image.read_bytes()[:4096])))  # the header and first rows
    loads_or_says_why(lambda: load_scene_folder(folder), folder)


@FUZZ
@given(st.text(max_size=200))
def test_yaml_settings(scratch: Path, text: str) -> None:
    path = scratch / "job.yaml"
    path.write_text(text, encoding="utf-8")
    loads_or_says_why(lambda: read_settings(path, {"scenes", "images"}, "job settings"), path)


@FUZZ
@given(st.data())
def test_tum_file_lists(scratch: Path, data) -> None:
    original = (
        b"# timestamp filename\n1305031102.175304 rgb/1305031102.175304.png\n1305031102.211214 rgb/b.png\n"
    )
    path = scratch / "rgb.txt"
    path.write_bytes(data.draw(damaged(original)))
    loads_or_says_why(lambda: read_file_list(path), path)


@FUZZ
@given(st.data())
def test_kinect_disparity_pgm(scratch: Path, data) -> None:
    disparity = (np.arange(48 * 64, dtype=np.uint16).reshape(48, 64) % 2047).astype(">u2")
    original = b"P5\n64 48\n65535\n" + disparity.tobytes()
    path = scratch / "d.pgm"
    path.write_bytes(data.draw(damaged(original)))
    loads_or_says_why(lambda: read_disparity_pgm(path), path)


@FUZZ
@given(st.data())
def test_sunrgbd_text_files(scratch: Path, data) -> None:
    intrinsics = scratch / "intrinsics.txt"
    intrinsics.write_bytes(
        data.draw(damaged(b"518.857901 0.000000 284.582449\n0 519.469611 208.736166\n0 0 1\n"))
    )
    loads_or_says_why(lambda: read_intrinsics(intrinsics, 640, 480), intrinsics)
    rtilt = scratch / "rtilt.txt"
    rtilt.write_bytes(data.draw(damaged(b"0.979 0.012 -0.201\n0.012 0.993 0.117\n0.201 -0.117 0.973\n")))
    loads_or_says_why(lambda: read_rtilt(rtilt), rtilt)


@pytest.fixture(scope="module")
def object_folder(scratch: Path) -> Path:
    folder = scratch / "object_original"
    save_object(soda_can(), folder, {"kind": "test"})
    return folder


@FUZZ
@given(st.data())
def test_object_folders(scratch: Path, object_folder: Path, data) -> None:
    folder = fresh(scratch, "object")
    shutil.copytree(object_folder, folder)
    spec = folder / "object.json"
    spec.write_bytes(data.draw(damaged(spec.read_bytes())))
    loads_or_says_why(lambda: load_object(folder), folder)


@pytest.mark.slow
@FUZZ
@given(st.sampled_from(["obj", "ply"]), st.data())
def test_meshes(scratch: Path, suffix: str, data) -> None:
    original = scratch / f"original.{suffix}"
    if not original.exists():
        soda_can().mesh.export(original)
    path = scratch / f"mesh.{suffix}"
    path.write_bytes(data.draw(damaged(original.read_bytes()[:20000])))
    loads_or_says_why(lambda: import_mesh(path, "m", "can", "can"), path)


@FUZZ
@given(st.sampled_from(["format", "version", "kind", "file", "name", "category", "height_m"]), JSON_VALUES)
def test_object_folder_field_values(scratch: Path, object_folder: Path, key: str, value: object) -> None:
    folder = copy_with_field(object_folder, fresh(scratch, "object_values"), "object.json", key, value)
    loads_or_says_why(lambda: load_object(folder), folder)


@FUZZ
@given(JSON_VALUES)
def test_object_folder_description_of_any_shape(scratch: Path, object_folder: Path, value: object) -> None:
    folder = fresh(scratch, "object_shape")
    shutil.copytree(object_folder, folder)
    (folder / "object.json").write_text(json.dumps(value))
    loads_or_says_why(lambda: load_object(folder), folder)


SCENE_KEYS = ["format", "version", "id", "color", "depth", "depth_scale_m", "intrinsics", "labels", "gravity"]


@FUZZ
@given(st.sampled_from(SCENE_KEYS), JSON_VALUES, st.booleans())
def test_scene_json_with_a_key_twice_is_refused(scratch: Path, key: str, value: object, first: bool) -> None:
    """However the second value looks, a key given twice is an error, not a silent last-one-wins."""
    folder = fresh(scratch, "scene_duplicate")
    shutil.copytree(DEMO, folder)
    spec = folder / "scene.json"
    text = spec.read_text().strip()
    extra = f"{json.dumps(key)}: {json.dumps(value)}"
    spec.write_text("{" + extra + ", " + text[1:] if first else text[:-1] + ", " + extra + "}")
    with pytest.raises(InputError, match=f"has the key {key!r} twice") as error:
        load_scene_folder(folder)
    assert error.value.where == str(spec)


@FUZZ
@given(st.integers(1, 3000), st.sampled_from(["[", '{"k": ']))
def test_scene_json_nesting_is_bounded(scratch: Path, depth: int, opener: str) -> None:
    """Metadata nested ``depth`` levels: loaded within MAX_NESTING, one InputError beyond (never a
    RecursionError, whatever the depth)."""
    folder = fresh(scratch, "scene_nesting")
    shutil.copytree(DEMO, folder)
    spec = folder / "scene.json"
    closer = "]" if opener == "[" else "}"
    text = json.dumps({**json.loads(spec.read_text()), "metadata": {"m": "@"}})
    spec.write_text(text.replace('"@"', opener * depth + "0" + closer * depth))
    if 2 + depth > MAX_NESTING:  # the description and its metadata hold the nested values
        with pytest.raises(InputError, match="nested more than") as error:
            load_scene_folder(folder)
        assert error.value.where == str(spec)
    else:
        assert nesting(load_scene_folder(folder).metadata) == 1 + depth


@pytest.mark.slow
@FUZZ
@given(st.integers(-64, 64))
def test_json_files_are_read_only_up_to_their_size_limit(scratch: Path, monkeypatch, margin: int) -> None:
    """A description padded to ``margin`` bytes around the limit loads exactly when it fits."""
    limit = 4096
    monkeypatch.setattr(scene3d.io.files, "MAX_JSON_BYTES", limit)
    folder = fresh(scratch, "scene_size")
    shutil.copytree(DEMO, folder)
    spec = folder / "scene.json"
    text = spec.read_text().strip()
    spec.write_text(text + " " * (limit + margin - len(text.encode())))
    if margin > 0:
        with pytest.raises(InputError, match=f"more than the {limit} accepted"):
            load_scene_folder(folder)
    else:
        assert load_scene_folder(folder).scene_id == "demo_kitchen_0001"


YAML_KEYS = st.sampled_from(["scenes", "images", "seed"])


@FUZZ
@given(st.lists(YAML_KEYS, min_size=1, max_size=6), st.integers(0, 60), st.booleans())
def test_yaml_duplicates_nesting_and_aliases(scratch: Path, keys: list[str], depth: int, alias: bool) -> None:
    """A YAML file's duplicate key, nesting beyond MAX_NESTING or alias each get one InputError."""
    value = "[" * depth + "1" + "]" * depth
    lines = [f"{key}: {'&a ' if alias and i == 0 else ''}{value}" for i, key in enumerate(keys)]
    if alias:
        lines.append("more: *a")
    path = scratch / "job.yaml"
    path.write_text("\n".join(lines) + "\n")
    if 1 + depth > MAX_NESTING:  # found first: while the file is read, before it is built
        expected = "nested more than"
    elif alias:
        expected = "aliases"
    elif len(set(keys)) < len(keys):
        expected = "duplicate key"
    else:
        assert set(read_settings(path, {"scenes", "images", "seed"}, "job settings")) == set(keys)
        return
    with pytest.raises(InputError, match=expected) as error:
        read_settings(path, {"scenes", "images", "seed", "more"}, "job settings")
    assert error.value.where == str(path) and "\n" not in error.value.reason
