"""Resumable HTTP downloads of public datasets (the only network access scene3d makes).

A download goes to ``<file>.part``; a rerun resumes it with an HTTP Range request,
and only a complete file (its size equal to the size the server declared) is
renamed into place.
"""

from __future__ import annotations

import http.client
import os
import re
import sys
import urllib.error
import urllib.request
from pathlib import Path

from tqdm import tqdm

from scene3d.errors import InputError, excerpt, one_line
from scene3d.io.files import make_folder, member_path

NYU_LABELED_URL = "http://horatio.cs.nyu.edu/mit/silberman/nyu_depth_v2/nyu_depth_v2_labeled.mat"
"""The official NYU Depth v2 labeled set (about 2.8 GB); ``$SCENE3D_NYU_LABELED_URL`` overrides it."""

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


def download(url: str, target: Path, progress: bool | None = None, timeout_s: float = 60.0) -> Path:
    """Download ``url`` to ``target``, resuming a previous partial download if there is one.

    A resumed reply must continue at the partial file's end (its Content-Range says where),
    and no more bytes are stored than the server declared; otherwise the partial file is
    removed and the error says to start again. ``progress`` shows a bar on stderr; by
    default only when stderr is a terminal.
    """
    progress = sys.stderr.isatty() if progress is None else progress
    target = Path(target)
    if target.is_file():
        return target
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
        raise InputError(url, f"download failed: {one_line(str(reason), 100)}") from None
    with response:
        resumed = response.status == 206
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
        _store(url, response, partial, "ab" if resumed else "wb", have, total, progress)
    size = partial.stat().st_size
    if total is not None and size != total:
        raise InputError(partial, f"has {size} of {total} bytes; run the same command to resume")
    os.replace(partial, target)
    return target


def _store(
    url: str, response, partial: Path, mode: str, have: int, total: int | None, progress: bool
) -> None:
    """Append (or write) the response body to ``partial``, never past ``total`` bytes in all."""
    try:
        with (
            open(partial, mode) as handle,
            tqdm(
                total=total, initial=have, unit="B", unit_scale=True, disable=not progress, file=sys.stderr
            ) as bar,
        ):
            while chunk := response.read(CHUNK_BYTES):
                if total is not None and have + len(chunk) > total:
                    break
                handle.write(chunk)
                have += len(chunk)
                bar.update(len(chunk))
            else:
                return
    except (OSError, http.client.HTTPException) as error:
        raise InputError(
            url, f"download interrupted ({one_line(str(error), 100)}); run the same command to resume"
        ) from None
    partial.unlink()
    raise InputError(
        url,
        f"the server sent more than the {total} bytes it declared; the partial download was removed, "
        "run the same command to start again",
    )
