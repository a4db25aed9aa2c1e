"""Files written atomically: through a temporary file in the same folder and a rename, so no
reader ever sees a half-written file. Paths are taken as given; the checks of a path inside an
output folder (no ``..``, no symbolic link on the way) are scene3d.io.files.member_path's.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from scene3d.errors import refused


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename;
    JobError naming ``path`` if the file system refuses (full, read-only, no permission).
    """
    write_chunks_atomic(path, (data,))


def write_chunks_atomic(path: Path, chunks: Iterable[bytes]) -> None:
    """Write the concatenated ``chunks`` to ``path`` as write_bytes_atomic does, one chunk at
    a time (so a large file need not be in memory at once)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    except OSError as error:
        raise refused(path, "cannot write", error) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            for chunk in chunks:
                handle.write(chunk)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise refused(path, "cannot write", error) from None
        raise
