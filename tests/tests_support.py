"""Small helpers shared by tests."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np

from scene3d.camera import NYU_INTRINSICS
from scene3d.cli import main
from scene3d.compose import OcclusionParams, occlusion_reference, visible_instances_against
from scene3d.composite import Composite
from scene3d.io.catalog import assets_dir
from scene3d.pipeline import CompositeParams, Compositor

NYU = NYU_INTRINSICS

UPRIGHT_IN_OPENCV = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Rotation standing an object (z up) upright in a level OpenCV camera frame (y down)."""


def composite_on(
    scene, geometry, assets: list, count: int, rng: np.random.Generator, renderer, params=CompositeParams()
) -> Composite:
    """One composite of ``count`` objects drawn from ``assets`` on a scene analysed as ``geometry``
    (the scene prepared afresh, uncached)."""
    compositor = Compositor(renderer, params)
    return compositor.make(compositor.prepare(scene, geometry), assets, count, rng)


def visible_instances(
    scene_depth_m: np.ndarray, object_depths_m: list, params: OcclusionParams, origins_xy: list | None = None
) -> np.ndarray:
    """The exclusive instance map (H, W) of object depths against a scene depth, as the compositor
    z-tests them (scene3d.compose.occlusion_reference, visible_instances_against)."""
    return visible_instances_against(occlusion_reference(scene_depth_m, params), object_depths_m, origins_xy)


def upright_at(base_m: tuple[float, float, float]) -> np.ndarray:
    """Camera-from-object pose of an upright object whose base centre is at ``base_m``."""
    pose = np.eye(4)
    pose[:3, :3] = UPRIGHT_IN_OPENCV
    pose[:3, 3] = base_m
    return pose


class _RangeHandler(BaseHTTPRequestHandler):
    """Serves the server's ``payload`` at /file, honouring ``Range: bytes=N-``, and redirects
    /loop to itself.

    When the server's ``cut_after`` is set, the next response stops after that many
    bytes and the connection is closed (a dropped download), once. When its
    ``ignore_range`` is set, a Range request gets a 206 with the whole payload, from byte 0
    (a server that gets resuming wrong).
    """

    def log_message(self, *args) -> None:
        pass

    def do_GET(self) -> None:
        if self.path == "/loop":
            self.send_response(302)
            self.send_header("Location", "/loop")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        if self.path != "/file":
            self.send_error(404)
            return
        payload = self.server.payload
        start = 0
        if "Range" in self.headers:
            start = (
                0
                if self.server.ignore_range
                else int(self.headers["Range"].removeprefix("bytes=").rstrip("-"))
            )
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(payload) - 1}/{len(payload)}")
        else:
            self.send_response(200)
        body = payload[start:]
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.server.requests.append(self.headers.get("Range"))
        cut, self.server.cut_after = self.server.cut_after, None
        self.wfile.write(body if cut is None else body[:cut])
        if cut is not None:
            self.wfile.flush()
            self.connection.shutdown(2)


@contextlib.contextmanager
def serve_bytes(payload: bytes) -> Iterator[ThreadingHTTPServer]:
    """A loopback HTTP server for ``payload``; its ``url`` attribute is the base address."""
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _RangeHandler)
    httpd.payload, httpd.requests, httpd.cut_after, httpd.ignore_range = payload, [], None, False
    httpd.url = f"http://127.0.0.1:{httpd.server_address[1]}"
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield httpd
    finally:
        httpd.shutdown()
        httpd.server_close()


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """Run the scene3d command line in-process: (exit status, stdout, stderr)."""
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def tree_bytes(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by relative path."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_same_tree(a: Path, b: Path) -> None:
    """The two folders hold the same files with the same bytes."""
    first, second = tree_bytes(a), tree_bytes(b)
    assert sorted(first) == sorted(second)
    different = [name for name in first if first[name] != second[name]]
    assert not different


def assert_partial_tree(reference: Path, partial: Path) -> None:
    """Every visible file of an interrupted job's folder is complete (the reference's bytes),
    every image with a record has all its files, and only a finished job has a manifest."""
    expected = tree_bytes(reference)
    found = tree_bytes(partial) if partial.is_dir() else {}
    visible = {name: data for name, data in found.items() if not Path(name).name.startswith(".")}
    assert not [name for name in visible if name not in expected], "files the finished job does not have"
    assert not [name for name, data in visible.items() if data != expected[name]], "incomplete files"
    if "manifest.json" in visible:
        assert sorted(visible) == sorted(expected)
    for record in (n for n in visible if n.startswith("records/")):
        stem = Path(record).stem
        missing = [n for n in expected if Path(n).name.startswith(stem) and n not in visible]
        assert not missing, f"image {stem} has a record but lacks {missing}"


class KillOnce(threading.Thread):
    """SIGKILLs the first process ``find()`` names once ``ready()`` holds (polling)."""

    def __init__(self, find: Callable[[], int | None], ready: Callable[[], bool], timeout_s: float = 180.0):
        super().__init__(daemon=True)
        self.find, self.ready, self.timeout_s = find, ready, timeout_s
        self.killed: int | None = None
        self.done = threading.Event()

    def run(self) -> None:
        deadline = time.monotonic() + self.timeout_s
        while not self.done.is_set() and time.monotonic() < deadline:
            pid = self.find() if self.ready() else None
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                self.killed = pid
                return
            time.sleep(0.01)


def processes(match: Callable[[int, str], bool]) -> list[int]:
    """Pids of this machine's processes for which ``match(parent pid, command line)`` holds."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if match(parent, cmdline):
            found.append(int(entry.name))
    return found


def process_group(pgid: int) -> list[int]:
    """Pids of the processes in the process group ``pgid`` (zombies left out)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


def wait_until(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll ``condition`` until it holds or ``timeout_s`` passes; whether it held."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


class FullDisk:
    """Stands in for the ``os`` module of scene3d.store.atomic: once ``budget`` bytes are
    written, a write stores what fits and fails with ENOSPC, like a full file system."""

    def __init__(self, budget: int) -> None:
        self.budget = budget

    def __getattr__(self, name: str):
        return getattr(os, name)

    def fdopen(self, fd: int, mode: str):
        return _BudgetedFile(os.fdopen(fd, mode), self)


class _BudgetedFile:
    def __init__(self, handle, disk: FullDisk) -> None:
        self.handle, self.disk = handle, disk

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.handle.close()

    def write(self, data: bytes) -> int:
        fits = max(0, min(len(data), self.disk.budget))
        self.handle.write(data[:fits])
        self.disk.budget -= fits
        if fits < len(data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return fits


def records_written(out: Path) -> int:
    """How many images of a job in ``out`` are complete."""
    return len(list((out / "records").glob("*.json"))) if (out / "records").is_dir() else 0


# -- scenes, command lines and checks shared by the bad-input tests ------------------------

SHELF = assets_dir() / "scenes" / "demo_shelf_0001"
OFFICE = assets_dir() / "scenes" / "demo_office_0001"
JOB = ["--assets", "soda_can", "--images", "2", "--per-image", "1", "--seed", "3", "--no-previews"]
"""A small job on whatever --scenes names: two images of one can each."""


def one_line_error(err: str, *fragments: str) -> None:
    """``err`` is one scene3d line holding every fragment."""
    assert err.count("\n") == 1 and err.startswith("scene3d"), err
    for fragment in fragments:
        assert fragment in err, err


def assert_refused_in_one_line(capsys, tmp_path: Path, case, no_warning: bool = False) -> None:
    """Run a bad-input ``case`` (a function of the temporary folder giving the command line, then
    fragments the error line must hold): exit status 2, one line naming them, nothing on stdout
    and nothing left behind; with ``no_warning``, not one of numpy's overflow warnings either."""
    args, names, problem = case(tmp_path)
    before = listing(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("ignore")
        warnings.simplefilter("always", RuntimeWarning)  # numpy's overflow warnings
        code, out, err = run_cli(capsys, *args)
    if no_warning:
        assert [str(w.message) for w in caught] == []
    assert code == 2 and out == "", err
    one_line_error(err, names, problem)
    assert listing(tmp_path) == before, "bad input must leave nothing behind"


def listing(root: Path) -> dict[str, bytes]:
    """Every file under ``root``, hidden ones included, by relative path."""
    return tree_bytes(root)


def scene_copy(tmp: Path, source: Path = SHELF, name: str = "scene") -> Path:
    folder = tmp / name
    shutil.copytree(source, folder)
    return folder


def edit_spec(folder: Path, **changes: object) -> Path:
    spec = json.loads((folder / "scene.json").read_text())
    spec.update(changes)
    (folder / "scene.json").write_text(json.dumps(spec))
    return folder


def data_args(tmp: Path) -> list[str]:
    return ["--data-dir", str(tmp / "data")]


def png_declaring(width: int, height: int, real: bool = False) -> bytes:
    """A PNG whose header declares ``width`` x ``height`` grey pixels: a real, black image
    (small once compressed), or just the header and a few bytes of pixels."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    pixels = zlib.compress(bytes((width + 1) * height if real else 4096))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", pixels) + chunk(b"IEND", b"")


def place(tmp: Path, scene: Path | str, *extra: str, out: str | None = None) -> list[str]:
    """``place`` of ``scene`` into ``tmp/out`` (or ``out``), without the comparison."""
    return [
        "place",
        "--scene",
        str(scene),
        "--no-compare",
        "--out",
        str(tmp / "out") if out is None else out,
        *extra,
    ]
