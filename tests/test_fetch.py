"""Resumable downloads against a local HTTP server that honours Range and can cut a transfer short."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from scene3d.errors import InputError, JobError
from scene3d.io import fetch
from scene3d.io.fetch import download

from tests_support import data_args, one_line_error, run_cli, serve_bytes

PAYLOAD = bytes(range(256)) * 4000  # about 1 MB


@pytest.fixture
def server() -> Iterator[ThreadingHTTPServer]:
    with serve_bytes(PAYLOAD) as httpd:
        yield httpd


def test_complete_download(server, tmp_path: Path) -> None:
    target = download(f"{server.url}/file", tmp_path / "data.bin", progress=False)
    assert target.read_bytes() == PAYLOAD
    assert not (tmp_path / "data.bin.part").exists()
    assert server.requests == [None]


def test_interrupted_download_resumes_with_a_range_request(server, tmp_path: Path) -> None:
    server.cut_after = 300_000
    with pytest.raises(InputError, match="resume"):
        download(f"{server.url}/file", tmp_path / "data.bin", progress=False)
    partial = tmp_path / "data.bin.part"
    have = partial.stat().st_size
    assert 0 < have < len(PAYLOAD)
    assert not (tmp_path / "data.bin").exists()
    target = download(f"{server.url}/file", tmp_path / "data.bin", progress=False)
    assert target.read_bytes() == PAYLOAD
    assert server.requests == [None, f"bytes={have}-"]


def test_missing_file_is_one_clear_error(server, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="HTTP 404"):
        download(f"{server.url}/nothing", tmp_path / "x.bin", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_unreachable_host(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="download failed"):
        download("http://127.0.0.1:9/none", tmp_path / "x.bin", progress=False, timeout_s=2)


# --- only regular files and bounded streams, stalls time out, a full disk leaves nothing ---


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_a_file_url_naming_no_regular_file_is_refused_not_read(tmp_path: Path, kind: str) -> None:
    source = {"fifo": tmp_path / "pipe", "device": Path("/dev/zero"), "folder": tmp_path / "dir"}[kind]
    if kind == "fifo":
        os.mkfifo(source)  # no writer: opening it would block for ever
    elif kind == "folder":
        source.mkdir()
    command = [sys.executable, "-m", "scene3d", "--data-dir", str(tmp_path / "data"), "fetch", "nyu-labeled"]
    done = subprocess.run(
        [*command, "--to", str(tmp_path / "dl"), "--url", source.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "is not a regular file" in done.stderr and str(source) in done.stderr
    assert not (tmp_path / "dl").exists()


def test_a_file_url_naming_a_regular_file_is_copied(tmp_path: Path) -> None:
    (tmp_path / "source.bin").write_bytes(PAYLOAD)
    target = download((tmp_path / "source.bin").as_uri(), tmp_path / "dl" / "data.bin", progress=False)
    assert target.read_bytes() == PAYLOAD and not (tmp_path / "dl" / "data.bin.part").exists()


def test_a_url_of_another_scheme_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="only http, https and file URLs"):
        download("ftp://127.0.0.1/x", tmp_path / "x.bin", progress=False)
    assert list(tmp_path.iterdir()) == []


class _StallingHandler(BaseHTTPRequestHandler):
    """Sends the headers of a 1000-byte file and its first 100 bytes, then nothing (until the
    test ends)."""

    def log_message(self, *args) -> None:
        pass

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Length", "1000")
        self.end_headers()
        self.wfile.write(PAYLOAD[:100])
        self.wfile.flush()
        self.server.release.wait(30)


@pytest.fixture
def stalling_server() -> Iterator[ThreadingHTTPServer]:
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _StallingHandler)
    httpd.release, httpd.url = threading.Event(), f"http://127.0.0.1:{httpd.server_address[1]}"
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        yield httpd
    finally:
        httpd.release.set()
        httpd.shutdown()
        httpd.server_close()


def test_a_stalled_stream_gives_up_after_the_timeout_and_keeps_the_partial_file(
    stalling_server, tmp_path: Path
) -> None:
    started = time.monotonic()
    with pytest.raises(
        InputError, match=r"download stalled: no data for 0.5 s; run the same command to resume"
    ):
        download(f"{stalling_server.url}/file", tmp_path / "data.bin", progress=False, timeout_s=0.5)
    assert time.monotonic() - started < 10
    assert (tmp_path / "data.bin.part").read_bytes() == PAYLOAD[:100] and not (tmp_path / "data.bin").exists()


def test_the_fetch_command_takes_its_timeout_from_the_environment(
    stalling_server, tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.setenv("SCENE3D_FETCH_TIMEOUT_S", "0.5")
    started = time.monotonic()
    args = ["--data-dir", str(tmp_path / "data"), "fetch", "nyu-labeled", "--to", str(tmp_path / "dl")]
    code, _, err = run_cli(capsys, *args, "--url", f"{stalling_server.url}/file")
    assert code == 2 and err.count("\n") == 1 and "no data for 0.5 s" in err
    assert time.monotonic() - started < 10
    monkeypatch.setenv("SCENE3D_FETCH_TIMEOUT_S", "soon")
    code, _, err = run_cli(capsys, *args, "--url", f"{stalling_server.url}/file")
    assert code == 2 and err.count("\n") == 1 and "$SCENE3D_FETCH_TIMEOUT_S: must be a positive number" in err


def test_a_full_disk_removes_the_partial_download_and_exits_1(
    server, tmp_path: Path, capsys, monkeypatch
) -> None:
    writes = []

    def fill_up(handle, chunk: bytes) -> None:
        if writes:
            handle.write(chunk[: len(chunk) // 2])  # the disk takes half the chunk, then is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        writes.append(len(chunk))
        handle.write(chunk)

    monkeypatch.setattr(fetch, "CHUNK_BYTES", 100_000)
    monkeypatch.setattr(fetch, "_write_chunk", fill_up)
    with pytest.raises(JobError, match="No space left on device; the partial download was removed"):
        download(f"{server.url}/file", tmp_path / "dl" / "data.bin", progress=False)
    assert list((tmp_path / "dl").iterdir()) == []
    writes.clear()
    args = ["--data-dir", str(tmp_path / "data"), "fetch", "nyu-labeled", "--to", str(tmp_path / "dl")]
    code, _, err = run_cli(capsys, *args, "--url", f"{server.url}/file")
    assert code == 1 and err.count("\n") == 1 and "No space left on device" in err
    assert list((tmp_path / "dl").iterdir()) == []


# --- a resumed reply that does not continue the partial file, a redirect loop ---


def test_a_resume_reply_from_the_wrong_byte_never_grows_the_partial_file(tmp_path: Path) -> None:
    payload = bytes(range(256)) * 400
    target, partial = tmp_path / "data.bin", tmp_path / "data.bin.part"
    with serve_bytes(payload) as server:
        server.cut_after = 30_000
        with pytest.raises(InputError, match="resume"):
            download(f"{server.url}/file", target, progress=False)
        server.ignore_range = True  # a 206 from byte 0, whatever the Range asked
        with pytest.raises(InputError, match="does not continue at byte 30000") as error:
            download(f"{server.url}/file", target, progress=False)
        assert "\n" not in str(error.value)
        assert not partial.exists()
        assert download(f"{server.url}/file", target, progress=False).read_bytes() == payload


def test_a_redirect_loop_is_one_line(capsys, tmp_path: Path) -> None:
    with serve_bytes(b"") as server:
        code, _, err = run_cli(
            capsys, *data_args(tmp_path), "fetch", "nyu-labeled", "--url", f"{server.url}/loop"
        )
    assert code == 2
    one_line_error(err, "/loop: download failed: HTTP 302")
