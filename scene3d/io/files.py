"""Atomic file writes and staged output folders: no reader ever sees a half-written result."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import yaml

from scene3d.errors import InputError, JobError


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
        raise JobError(path, f"cannot write ({error.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            for chunk in chunks:
                handle.write(chunk)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise JobError(path, f"cannot write ({error.strerror})") from None
        raise


def json_bytes(value: object) -> bytes:
    """``value`` as indented JSON text, newline-terminated, UTF-8 bytes (deterministic)."""
    return (json.dumps(value, indent=1) + "\n").encode()


def read_json_object(path: Path, missing_hint: str = "") -> dict:
    """A JSON file holding one object (a description such as scene.json); InputError naming
    the file if it is missing (``missing_hint`` appended), not UTF-8 JSON, or not an object."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, f"file not found{missing_hint}")
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise InputError(path, "must hold a JSON object")
    return value


def read_settings(path: Path, known: set[str], what: str) -> dict:
    """A YAML file's mapping of settings (empty file: {}), its keys all in ``known``; InputError
    naming the file if it is missing, not YAML, not a mapping, or has unknown keys."""
    try:
        values = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid YAML ({str(error).splitlines()[0]})") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise InputError(path, f"must be a mapping of {what}")
    unknown = sorted(set(map(str, values)) - known)
    if unknown:
        raise InputError(path, f"unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    return values


def spec_number(spec_path: Path, name: str, value: object) -> float:
    """A description file's field ``name`` as a finite number; InputError naming the file if not."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(spec_path, f"'{name}' must be a finite number, got {value!r}")
    return float(value)


def spec_text(spec_path: Path, name: str, value: object) -> str:
    """A description file's field ``name`` as a non-empty string; InputError naming the file if not."""
    if not isinstance(value, str) or not value:
        raise InputError(spec_path, f"'{name}' must be a non-empty string, got {value!r}")
    return value


def spec_member(folder: Path, spec_path: Path, name: str, value: object) -> Path:
    """A description file's field ``name`` as a file path inside ``folder``; InputError naming
    the description if it is not a file name or points outside the folder."""
    if not isinstance(value, str) or not value:
        raise InputError(spec_path, f"'{name}' must be a file name, got {value!r}")
    path = (folder / value).resolve()
    if not path.is_relative_to(Path(folder).resolve()):
        raise InputError(spec_path, f"'{name}' points outside the folder: {value!r}")
    return path


def check_output_dir(out: Path, overwrite: bool) -> None:
    """InputError unless ``out`` can be created (or, with ``overwrite``, replaced)."""
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise InputError(out, "already exists and is not empty (pass --overwrite to replace it)")


@contextlib.contextmanager
def staged_dir(out: Path, overwrite: bool) -> Iterator[Path]:
    """Yield a fresh staging folder that becomes ``out`` only if the block succeeds."""
    out = Path(out)
    check_output_dir(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        yield staging
        if out.exists():
            retired = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, retired)
            os.replace(staging, out)
            shutil.rmtree(retired)
        else:
            os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
