"""Resumable HTTP downloads of public datasets (the only network access scene3d makes).

A download goes to ``<file>.part``; a rerun resumes it with an HTTP Range request,
and only a complete file (its size equal to the size the server declared) is
renamed into place. Only bounded sources are read: ``http``/``https`` replies, with a
socket timeout on every read (``$SCENE3D_FETCH_TIMEOUT_S``, default 60 s) and never more
bytes than declared (at most :data:`MAX_UNDECLARED_BYTES` without a declared size), and
``file`` URLs naming a regular file (a FIFO, device or folder is refused before it is
opened). A network failure or stall keeps the partial file for a resume (InputError,
exit 2); a local write failure (a full disk) removes it (JobError, exit 1).
"""

from __future__ import annotations

import http.client
import math
import os
import re
import stat
import sys
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from tqdm import tqdm

from scene3d.errors import InputError, JobError, excerpt, one_line
from scene3d.io.files import make_folder, member_path

NYU_LABELED_URL = "http://horatio.cs.nyu.edu/mit/silberman/nyu_depth_v2/nyu_depth_v2_labeled.mat"
"""The official NYU Depth v2 labeled set (about 2.8 GB); ``$SCENE3D_NYU_LABELED_URL`` overrides it."""

TIMEOUT_ENV = "SCENE3D_FETCH_TIMEOUT_S"
DEFAULT_TIMEOUT_S = 60.0
"""Seconds any one connect or read may wait for the server before the download gives up."""

MAX_UNDECLARED_BYTES = 16 << 30
"""The most bytes stored from a reply that declares no size."""

CHUNK_BYTES = 1 << 20


def _range_of(response) -> tuple[int, int | None] | None:
    """(first byte, whole size or None) of a 206 response's Content-Range; None if it has none."""
    match = re.fullmatch(r"bytes (\d+)-\d+/(\d+|\*)", response.headers.get("Content-Range", "").strip())
    if match is None:
        return None
    return int(match.group(1)), None if match.group(2) == "*" else int(match.group(2))


def _total_size(response) -> int | None:
    """The whole file's size from a 200 (Content-Length) or 206 (Content-Range) response."""
    if response.status == 206:
        served = _range_of(response)
        return None if served is None else served[1]
    length = response.headers.get("Content-Length", "")
    return int(length) if length.isdigit() else None


def timeout_from_environment() -> float:
    """``$SCENE3D_FETCH_TIMEOUT_S`` (seconds, positive and finite), else the default."""
    text = os.environ.get(TIMEOUT_ENV, "").strip()
    if not text:
        return DEFAULT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"${TIMEOUT_ENV}", f"must be a positive number of seconds, got {excerpt(text)}")
    return value


def check_source(url: str) -> None:
    """Refuse, before anything is opened, a URL that is not http(s) or a ``file`` URL naming
    a regular file (a FIFO would block for ever, a device never end)."""
    parts = urllib.parse.urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme in ("http", "https"):
        return
    if scheme != "file":
        raise InputError(url, "only http, https and file URLs are fetched")
    if parts.netloc not in ("", "localhost"):
        raise InputError(url, "a file URL must name a local file (file:///PATH)")
    path = urllib.request.url2pathname(parts.path)
    try:
        mode = os.stat(path).st_mode
    except OSError as error:
        raise InputError(url, f"cannot read {path}: {one_line(error.strerror or str(error), 100)}") from None
    if not stat.S_ISREG(mode):
        raise InputError(url, f"{path} is not a regular file (a FIFO, device or folder is never read)")


def download(url: str, target: Path, progress: bool | None = None, timeout_s: float | None = None) -> Path:
    """Download ``url`` to ``target``, resuming a previous partial download if there is one.

    A resumed reply must continue at the partial file's end (its Content-Range says where),
    and no more bytes are stored than the server declared; otherwise the partial file is
    removed and the error says to start again. Every connect and read waits at most
    ``timeout_s`` seconds (default :func:`timeout_from_environment`); a stall keeps the partial
    file for a resume. A write that fails (a full disk) removes it and raises JobError.
    ``progress`` shows a bar on stderr; by default only when stderr is a terminal.
    """
    progress = sys.stderr.isatty() if progress is None else progress
    timeout_s = timeout_from_environment() if timeout_s is None else timeout_s
    target = Path(target)
    if target.is_file():
        return target
    check_source(url)
    make_folder(target.parent)
    partial = member_path(target.parent, target.name + ".part")
    have = partial.stat().st_size if partial.is_file() else 0
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        response = urllib.request.urlopen(request, timeout=timeout_s)
    except urllib.error.HTTPError as error:
        if error.code == 416 and have:
            raise InputError(partial, "the server refuses to resume it; delete it and fetch again") from None
        raise InputError(
            url, f"download failed: HTTP {error.code} {one_line(str(error.reason), 100)}"
        ) from None
    except (urllib.error.URLError, OSError) as error:
        reason = getattr(error, "reason", error)
        if isinstance(reason, TimeoutError):
            raise InputError(url, f"download failed: no reply within {timeout_s:g} s") from None
        raise InputError(url, f"download failed: {one_line(str(reason), 100)}") from None
    with response:
        resumed = getattr(response, "status", None) == 206
        served = _range_of(response)
        if resumed and (served is None or served[0] != have):
            partial.unlink(missing_ok=True)
            raise InputError(
                url,
                f"the server's reply does not continue at byte {have} (Content-Range "
                f"{excerpt(response.headers.get('Content-Range'))}); the partial download was removed, "
                "run the same command to start again",
            )
        total = _total_size(response)
        have = have if resumed else 0
        _store(url, response, partial, have, total, progress, timeout_s)
    size = partial.stat().st_size
    if total is not None and size != total:
        raise InputError(partial, f"has {size} of {total} bytes; run the same command to resume")
    os.replace(partial, target)
    return target


def _write_chunk(handle, chunk: bytes) -> None:
    """Write one chunk of the reply (a seam for tests that fill the disk)."""
    handle.write(chunk)


def _store(
    url: str,
    response,
    partial: Path,
    have: int,
    total: int | None,
    progress: bool,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> None:
    """Append the response body to the ``have`` bytes of ``partial`` (or write it anew when
    ``have`` is 0), never past ``total`` bytes in all
    (:data:`MAX_UNDECLARED_BYTES` when the reply declares no size). A failed write removes
    ``partial`` (JobError); a failed or stalled read keeps it (InputError: resume)."""
    limit = MAX_UNDECLARED_BYTES if total is None else total
    read = getattr(response, "read1", response.read)  # what has arrived: a stall keeps it
    try:
        handle = open(partial, "ab" if have else "wb")  # noqa: SIM115 (closed by the with below)
    except OSError as error:
        raise JobError(partial, f"cannot write: {one_line(error.strerror or str(error), 100)}") from None
    bar = tqdm(total=total, initial=have, unit="B", unit_scale=True, disable=not progress, file=sys.stderr)
    with handle, bar:
        while True:
            try:
                chunk = read(CHUNK_BYTES)
            except TimeoutError:
                raise InputError(
                    url, f"download stalled: no data for {timeout_s:g} s; run the same command to resume"
                ) from None
            except (OSError, http.client.HTTPException) as error:
                raise InputError(
                    url, f"download interrupted ({one_line(str(error), 100)}); run the same command to resume"
                ) from None
            if not chunk:
                return
            if have + len(chunk) > limit:
                break
            try:
                _write_chunk(handle, chunk)
            except OSError as error:
                handle.close()
                partial.unlink(missing_ok=True)
                raise JobError(
                    partial,
                    f"cannot write: {one_line(error.strerror or str(error), 100)}; the partial download "
                    "was removed, free some space and run the same command to start again",
                ) from None
            have += len(chunk)
            bar.update(len(chunk))
    partial.unlink()
    declared = f"the {total} bytes it declared" if total is not None else f"{MAX_UNDECLARED_BYTES} bytes"
    raise InputError(
        url,
        f"the server sent more than {declared}; the partial download was removed, "
        "run the same command to start again",
    )
