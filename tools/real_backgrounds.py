"""Import every usable real RGB-D frame of ../shared/realdata as scene3d scenes (training backgrounds).

Reads the frames of ``scenes/`` and ``backgrounds/`` (see ../shared/realdata/README.md and each
source's PROVENANCE.txt for the depth encodings and intrinsics used here) and imports each one
into the catalog of a data folder through scene3d's own command line (``import folder``,
``import tum``, ``import nyu-raw``, always with ``--overwrite``, so a second run just replaces
the same scenes). A frame whose depth is not a uint16 PNG the scene-folder importer reads (the
slambook2 16-bit PGMs, the ClearGrasp half-float OpenEXR metres) gets a converted copy, uint16
PNG millimetres, under ``work``; the real data folder is only read. Every imported scene is then
analysed (``scene3d.load_scene`` + ``scene3d.analyse_scene``, what ``scene3d planes`` runs): a
scene with a support surface objects can stand on is usable, one without is reported skipped.

Scene ids are ``real_<source>_<frame>``, e.g. ``real_nvidia_ucn_000003``.

    .venv/bin/python tools/real_backgrounds.py --realdata ../shared/realdata --data-dir DIR
        [--work DIR] [--only SOURCE_OR_ID ...] [--no-planes]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import struct
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from scene3d.cli import main as scene3d

MIN_MEDIAN_M = 0.2
MAX_MEDIAN_M = 10.0
"""A frame whose median valid depth falls outside this range has a wrong scale or byte order."""


@dataclass(frozen=True)
class Frame:
    """One real RGB-D frame and how to import it.

    ``kind`` is ``folder`` (a scene folder written under ``work``), ``tum`` (``import tum``
    with ``camera``) or ``nyu-raw`` (``import nyu-raw``). For ``folder`` frames ``read_depth``
    gives the depth in metres (0 or NaN = no reading) and ``intrinsics`` is
    ``(fx, fy, cx, cy)``."""

    scene_id: str
    source: str
    color: Path
    depth: Path
    kind: str = "folder"
    intrinsics: tuple[float, float, float, float] | None = None
    read_depth: Callable[[Path], np.ndarray] | None = None
    camera: str = "default"
    notes: dict[str, str] = field(default_factory=dict)


# --- depth readers (metres) ----------------------------------------------------------------


def _uint16(path: Path) -> np.ndarray:
    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
        raise ValueError(f"not a single-channel 16-bit image ({None if depth is None else depth.dtype})")
    return depth


def millimetres(path: Path) -> np.ndarray:
    """uint16 PNG or 16-bit PGM in millimetres (OpenCV reads a PGM's big-endian samples right)."""
    return _uint16(path).astype(np.float32) / 1000.0


def tum_5000(path: Path) -> np.ndarray:
    """uint16 PNG, metres = value / 5000."""
    return _uint16(path).astype(np.float32) / 5000.0


def read_exr(path: Path) -> dict[str, np.ndarray]:
    """The channels of a single-part scanline OpenEXR file (no, ZIPS or ZIP compression), by name.

    A small reader in numpy and zlib, since the OpenCV build here has no EXR codec and no
    other EXR reader is installed: ZIP blocks are inflated, the byte predictor undone
    (``t[i] = t[i-1] + t[i] - 128``) and the two interleaved halves put back together."""
    data = path.read_bytes()
    if data[:4] != b"\x76\x2f\x31\x01":
        raise ValueError("not an OpenEXR file")
    if struct.unpack_from("<I", data, 4)[0] & 0x1E00:
        raise ValueError("tiled, deep or multi-part OpenEXR is not supported")
    pos, attributes = 8, {}
    while data[pos] != 0:
        end = data.index(b"\0", pos)
        name, pos = data[pos:end].decode(), end + 1
        end = data.index(b"\0", pos)
        pos = end + 1
        size = struct.unpack_from("<i", data, pos)[0]
        attributes[name], pos = data[pos + 4 : pos + 4 + size], pos + 4 + size
    pos += 1
    channels, raw, p = [], attributes["channels"], 0
    while raw[p] != 0:
        end = raw.index(b"\0", p)
        name, p = raw[p:end].decode(), end + 1
        pixel_type, _, x_sampling, y_sampling = struct.unpack_from("<iB3xii", raw, p)
        p += 16
        if (x_sampling, y_sampling) != (1, 1):
            raise ValueError("subsampled OpenEXR channels are not supported")
        channels.append((name, pixel_type))
    compression = attributes["compression"][0]
    lines = {0: 1, 2: 1, 3: 16}.get(compression)
    if lines is None:
        raise ValueError(f"OpenEXR compression {compression} is not supported (only none, ZIPS, ZIP)")
    x_min, y_min, x_max, y_max = struct.unpack("<4i", attributes["dataWindow"])
    width, height = x_max - x_min + 1, y_max - y_min + 1
    sizes, dtypes = {0: 4, 1: 2, 2: 4}, {0: "<u4", 1: "<f2", 2: "<f4"}
    out = {name: np.zeros((height, width), dtypes[kind]) for name, kind in channels}
    row_bytes = width * sum(sizes[kind] for _, kind in channels)
    for offset in struct.unpack_from(f"<{-(-height // lines)}Q", data, pos):
        y, size = struct.unpack_from("<ii", data, offset)
        block = data[offset + 8 : offset + 8 + size]
        count = min(lines, y_max + 1 - y)
        if compression != 0 and size < count * row_bytes:
            deltas = np.frombuffer(zlib.decompress(block), np.uint8).astype(np.int64)
            deltas[1:] -= 128
            t = (np.cumsum(deltas) & 0xFF).astype(np.uint8)
            half = (len(t) + 1) // 2
            joined = np.empty_like(t)
            joined[0::2], joined[1::2] = t[:half], t[half:]
            block = joined.tobytes()
        p = 0
        for row in range(count):
            for name, kind in channels:
                out[name][y - y_min + row] = np.frombuffer(block, dtypes[kind], width, p)
                p += width * sizes[kind]
    return out


def exr_metres(path: Path) -> np.ndarray:
    """ClearGrasp depth: OpenEXR, half-float metres in R (= G = B); 0 or NaN = no reading."""
    channels = read_exr(path)
    return channels["R" if "R" in channels else sorted(channels)[0]].astype(np.float32)


# --- the frames -----------------------------------------------------------------------------


def _yaml_intrinsics(path: Path) -> tuple[float, float, float, float]:
    """fx, fy, cx, cy of an OpenCV calibration YAML (``camera_matrix``)."""
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        node = storage.getNode("camera_matrix").getNode("data")  # rtabmap's: a plain list, no dt
        k = np.array([node.at(i).real() for i in range(node.size())], dtype=np.float64).reshape(3, 3)
    finally:
        storage.release()
    return float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])


def _key_values(path: Path) -> dict[str, str]:
    """``key: value`` lines of a flat YAML file, comments dropped."""
    pairs = (line.split("#")[0].split(":", 1) for line in path.read_text().splitlines())
    return {p[0].strip(): p[1].strip().strip("'\"") for p in pairs if len(p) == 2}


def frames(realdata: Path) -> Iterator[Frame]:
    """Every real frame of ``realdata``, with the intrinsics of the README and PROVENANCE files."""
    scenes, bg = realdata / "scenes", realdata / "backgrounds"
    misc = scenes / "misc3d_tabletop"
    for i in range(5):
        yield Frame(
            f"real_misc3d_tabletop_{i:06d}",
            "misc3d_tabletop",
            misc / f"color_{i:06d}.png",
            misc / f"depth_{i:06d}.png",
            intrinsics=(598.7568, 598.7568, 326.3443, 250.2448),
            read_depth=millimetres,
        )
    tum = scenes / "tum_office"
    yield Frame("real_tum_office", "tum_office", tum / "rgb.png", tum / "depth.png", kind="tum")
    nyu = scenes / "nyu_raw_basement"
    yield Frame(
        "real_nyu_raw_basement", "nyu_raw_basement", nyu / "rgb.ppm", nyu / "depth_raw.pgm", kind="nyu-raw"
    )
    dining = scenes / "nyu_dining_cropped"
    yield Frame(
        "real_nyu_dining_cropped",
        "nyu_dining_cropped",
        dining / "color.png",
        dining / "depth_raw.png",
        intrinsics=(518.8579, 519.4696, 285.58, 208.74),
        read_depth=millimetres,
    )
    copyroom = scenes / "bundlefusion_copyroom"
    yield Frame(
        "real_bundlefusion_copyroom",
        "bundlefusion_copyroom",
        copyroom / "color.jpg",
        copyroom / "depth.png",
        intrinsics=(583.0, 583.0, 320.0, 240.0),
        read_depth=millimetres,
    )

    ucn = bg / "nvidia_ucn_tabletop" / "data" / "demo"
    params = json.loads((ucn / "camera_params.json").read_text())
    ucn_k = (float(params["fx"]), float(params["fy"]), float(params["x_offset"]), float(params["y_offset"]))
    for i in range(9):
        yield Frame(
            f"real_nvidia_ucn_{i:06d}",
            "nvidia_ucn_tabletop",
            ucn / f"{i:06d}-color.png",
            ucn / f"{i:06d}-depth.png",
            intrinsics=ucn_k,
            read_depth=millimetres,
        )
    ch5 = bg / "slambook2" / "ch5" / "rgbd"
    for i in range(1, 6):
        yield Frame(
            f"real_slambook2_ch5_{i:06d}",
            "slambook2_ch5",
            ch5 / "color" / f"{i}.png",
            ch5 / "depth" / f"{i}.pgm",
            intrinsics=(518.0, 519.0, 325.5, 253.5),
            read_depth=millimetres,
        )
    ch7 = bg / "slambook2" / "ch7"
    for i in (1, 2):
        yield Frame(
            f"real_slambook2_ch7_{i:06d}",
            "slambook2_ch7",
            ch7 / f"{i}.png",
            ch7 / f"{i}_depth.png",
            kind="tum",
            camera="fr2",
        )
    o3d = bg / "open3d_tum" / "examples" / "test_data" / "RGBD" / "other_formats"
    yield Frame(
        "real_open3d_tum_000000",
        "open3d_tum",
        o3d / "TUM_color.png",
        o3d / "TUM_depth.png",
        "tum",
        camera="fr3",
    )
    gx = bg / "rgbd_slam_tutorial_gx" / "part III" / "data"
    for i in (1, 2):
        yield Frame(
            f"real_rgbd_slam_gx_{i:06d}",
            "rgbd_slam_tutorial_gx",
            gx / f"rgb{i}.png",
            gx / f"depth{i}.png",
            intrinsics=(518.0, 519.0, 325.5, 253.5),
            read_depth=millimetres,
        )
    uni = bg / "unidepth_nyu" / "assets" / "demo"
    if (uni / "intrinsics.npy").is_file():
        k = np.load(uni / "intrinsics.npy")
        yield Frame(
            "real_unidepth_nyu_000000",
            "unidepth_nyu",
            uni / "rgb.png",
            uni / "depth.png",
            intrinsics=(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])),
            read_depth=millimetres,
        )
    sun3d = bg / "nvblox_sun3d" / "nvblox" / "tests" / "data" / "3dmatch"
    if (sun3d / "camera-intrinsics.txt").is_file():
        k = np.loadtxt(sun3d / "camera-intrinsics.txt")
        for i in (0, 116, 422):
            yield Frame(
                f"real_nvblox_sun3d_{i:06d}",
                "nvblox_sun3d",
                sun3d / "seq-01" / f"frame-{i:06d}.color.png",
                sun3d / "seq-01" / f"frame-{i:06d}.depth.png",
                intrinsics=(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])),
                read_depth=millimetres,
            )
    rtab = bg / "rtabmap_lab" / "data" / "rgbd"
    for i in (17, 154):
        calib = rtab / "calib" / f"{i}.yaml"
        if calib.is_file():
            yield Frame(
                f"real_rtabmap_lab_{i:06d}",
                "rtabmap_lab",
                rtab / "rgb" / f"{i}.jpg",
                rtab / "depth" / f"{i}.png",
                intrinsics=_yaml_intrinsics(calib),
                read_depth=millimetres,
            )
    metric3d = bg / "metric3d_nyu_weak_no_table"
    if (metric3d / "data" / "nyu_demo" / "test_annotations.json").is_file():
        annotations = json.loads((metric3d / "data" / "nyu_demo" / "test_annotations.json").read_text())
        for entry in annotations["files"]:
            if float(entry.get("depth_scale", 1000.0)) != 1000.0:
                raise ValueError(f"{metric3d}: unexpected depth_scale {entry['depth_scale']}")
            number = int(Path(entry["rgb"]).stem.split("_")[-1])
            yield Frame(
                f"real_metric3d_nyu_{number:06d}",
                "metric3d_nyu_weak_no_table",
                metric3d / entry["rgb"],
                metric3d / entry["depth"],
                intrinsics=tuple(float(v) for v in entry["cam_in"]),  # type: ignore[arg-type]
                read_depth=millimetres,
            )
    clear = bg / "cleargrasp_d435" / "data" / "sample_dataset" / "real-val" / "d435"
    if (clear / "camera_intrinsics.yaml").is_file():
        values = _key_values(clear / "camera_intrinsics.yaml")
        clear_k = (float(values["fx"]), float(values["fy"]), float(values["cx"]), float(values["cy"]))
        for i in (80, 123):
            yield Frame(
                f"real_cleargrasp_d435_{i:06d}",
                "cleargrasp_d435",
                clear / f"{i:09d}-opaque-rgb-img.jpg",
                clear / f"{i:09d}-opaque-depth-img.exr",
                intrinsics=clear_k,
                read_depth=exr_metres,
            )


# --- importing ------------------------------------------------------------------------------


def _cli(*args: str) -> tuple[int, str]:
    """Run ``scene3d ARGS``; its exit code and its last stderr line (the one-line error)."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = scene3d(list(args))
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    return code, lines[-1] if lines else ""


def _scene_folder(frame: Frame, work: Path) -> Path:
    """A scene folder for ``frame`` under ``work``: its colour copied, its depth as uint16 PNG mm."""
    assert frame.read_depth is not None and frame.intrinsics is not None
    depth_m = frame.read_depth(frame.depth)
    valid = np.isfinite(depth_m) & (depth_m > 0)
    if not valid.any():
        raise ValueError("the depth has no valid reading")
    median = float(np.median(depth_m[valid]))
    if not MIN_MEDIAN_M <= median <= MAX_MEDIAN_M:
        raise ValueError(f"median depth {median:.2f} m is implausible (wrong scale or byte order?)")
    color = cv2.imread(str(frame.color), cv2.IMREAD_COLOR)
    if color is None:
        raise ValueError(f"{frame.color} does not open as an image")
    height, width = depth_m.shape
    folder = work / frame.scene_id
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    shutil.copyfile(frame.color, folder / f"color{frame.color.suffix.lower()}")
    millimetre = np.where(valid, np.clip(np.rint(np.nan_to_num(depth_m) * 1000.0), 0, 65535), 0)
    if not cv2.imwrite(str(folder / "depth.png"), millimetre.astype(np.uint16)):
        raise ValueError(f"could not write {folder / 'depth.png'}")
    fx, fy, cx, cy = frame.intrinsics
    spec = {
        "format": "scene3d-folder",
        "version": 1,
        "id": frame.scene_id,
        "color": f"color{frame.color.suffix.lower()}",
        "depth": "depth.png",
        "depth_scale_m": 0.001,
        "intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": width, "height": height},
        "metadata": {"source": frame.source, "color": str(frame.color), "depth": str(frame.depth)},
    }
    (folder / "scene.json").write_text(json.dumps(spec, indent=1))
    return folder


def _import(frame: Frame, data_dir: Path, work: Path) -> tuple[int, str]:
    data = ("--data-dir", str(data_dir))
    if frame.kind == "tum":
        return _cli(
            *data,
            "import",
            "tum",
            str(frame.color),
            "--depth",
            str(frame.depth),
            "--id",
            frame.scene_id,
            "--camera",
            frame.camera,
            "--overwrite",
        )
    if frame.kind == "nyu-raw":
        return _cli(
            *data,
            "import",
            "nyu-raw",
            str(frame.color),
            str(frame.depth),
            "--id",
            frame.scene_id,
            "--overwrite",
        )
    folder = _scene_folder(frame, work)
    return _cli(*data, "import", "folder", str(folder), "--id", frame.scene_id, "--overwrite")


def support_summary(scene_id: str, data_dir: Path) -> str:
    """The support surfaces objects would be placed on, as one phrase; ValueError with the reason
    when there is none (what ``scene3d planes`` would report)."""
    import scene3d as api
    from scene3d.errors import InputError

    try:
        geometry = api.analyse_scene(api.load_scene(scene_id, data_dir))
    except InputError as error:
        raise ValueError(str(error)) from error
    parts = []
    for surface in geometry.targets:
        above = surface.height_above_floor_m
        where = f" {above:.2f} m above the floor" if above is not None and surface.kind != "floor" else ""
        parts.append(f"{surface.kind}{where} {surface.area_m2:.2f} m^2")
    return f"gravity {geometry.gravity.source}; " + ", ".join(parts)


def import_real_backgrounds(
    realdata: Path,
    data_dir: Path,
    work: Path,
    only: set[str] | None = None,
    check_planes: bool = True,
    report: dict[str, str] | None = None,
) -> tuple[list[str], list[str]]:
    """Import the real frames of ``realdata`` into ``data_dir``'s catalog (idempotent: existing
    scenes with the same ids are replaced).

    ``only`` limits the frames to those whose source (``nvidia_ucn_tabletop``, ``slambook2_ch5``...)
    or scene id it names. Converted scene folders are written under ``work``. With
    ``check_planes`` each imported scene is analysed and kept only if it has a support surface.
    Returns (usable scene ids, skipped frames as ``"path: why"`` lines); ``report``, if given,
    receives each usable id's support surfaces as a phrase."""
    realdata, data_dir, work = Path(realdata), Path(data_dir), Path(work)
    if not realdata.is_dir():
        raise FileNotFoundError(f"{realdata}: no real data folder")
    work.mkdir(parents=True, exist_ok=True)
    imported: list[str] = []
    skipped: list[str] = []
    for frame in frames(realdata):
        if only is not None and frame.source not in only and frame.scene_id not in only:
            continue
        where = frame.depth.relative_to(realdata) if frame.depth.is_relative_to(realdata) else frame.depth
        missing = [p for p in (frame.color, frame.depth) if not p.is_file()]
        if missing:
            skipped.append(f"{where}: {missing[0].name} is missing")
            continue
        try:
            code, message = _import(frame, data_dir, work)
        except (ValueError, OSError, KeyError, zlib.error) as error:
            skipped.append(f"{where}: not imported: {error}")
            continue
        if code != 0:
            skipped.append(f"{where}: scene3d import failed ({code}): {message}")
            continue
        if check_planes:
            try:
                summary = support_summary(frame.scene_id, data_dir)
            except ValueError as error:
                skipped.append(f"{where}: imported as {frame.scene_id} but unusable: {error}")
                continue
            if report is not None:
                report[frame.scene_id] = summary
        imported.append(frame.scene_id)
    return imported, skipped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdata", type=Path, default=Path("../shared/realdata"))
    parser.add_argument("--data-dir", type=Path, required=True, help="the scene3d data folder to import into")
    parser.add_argument(
        "--work", type=Path, help="where converted scene folders go (default: a temporary folder)"
    )
    parser.add_argument("--only", nargs="+", help="sources or scene ids to import (default: all)")
    parser.add_argument(
        "--no-planes", action="store_true", help="import only; skip the support-surface check"
    )
    args = parser.parse_args()
    start = time.perf_counter()
    report: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="real_backgrounds_") as temp:
        work = args.work if args.work is not None else Path(temp)
        imported, skipped = import_real_backgrounds(
            args.realdata,
            args.data_dir,
            work,
            set(args.only) if args.only else None,
            not args.no_planes,
            report,
        )
    print(f"imported {len(imported)} usable scene(s) into {args.data_dir}:")
    for scene_id in imported:
        print(f"  {scene_id}" + (f"  ({report[scene_id]})" if scene_id in report else ""))
    print(f"skipped {len(skipped)}:")
    for line in skipped:
        print(f"  {line}")
    print(f"took {time.perf_counter() - start:.1f} s")
    sys.exit(0 if imported else 1)


if __name__ == "__main__":
    main()
