"""Reading description files within bounds, and writing files safely.

Reading: JSON and YAML are read only up to a size and nesting depth, with duplicate keys
refused (the last one would silently win) and YAML aliases refused (no expansion).

Writing: every file goes to a path checked against the folder it is written into (no
``..``, no symbolic link on the way), through a temporary file in the same folder and a
rename (scene3d.store.atomic), so no reader ever sees a half-written file and nothing lands
outside the destination. Output folders are staged beside their final place and swapped in whole.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

import yaml

from scene3d.errors import InputError, JobError, excerpt, key_text, one_line, refused, stop_signals_blocked
from scene3d.store.atomic import write_chunks_atomic

MAX_JSON_BYTES = 16 << 20
"""Largest JSON file read (descriptions and records are a few kB)."""
MAX_SETTINGS_BYTES = 1 << 20
"""Largest YAML settings file read."""
MAX_NESTING = 32
"""Deepest nesting of lists and mappings accepted in a JSON or YAML file."""
MAX_TEXT_BYTES = 16 << 20
"""Largest text file of numbers or names read (TUM lists, SUN RGB-D calibration files)."""


def member_path(root: Path, relative: str | Path) -> Path:
    """``root / relative`` as a place to write: InputError unless ``relative`` is a relative
    path without ``..`` and no part of it below ``root`` is a symbolic link (so the file
    cannot land outside ``root``, whatever the folder already holds)."""
    relative = Path(relative)
    if relative.is_absolute() or not relative.parts or ".." in relative.parts:
        raise InputError(Path(root) / relative, "is not a plain path inside its folder")
    path = Path(root)
    for part in relative.parts:
        path = path / part
        if path.is_symlink():
            raise InputError(path, "is a symbolic link; scene3d writes only plain files inside its folders")
    return path


def write_member(root: Path, relative: str | Path, data: bytes | Iterable[bytes]) -> None:
    """Write a file at ``relative`` inside the folder ``root`` (checked by member_path),
    atomically; ``data`` is the bytes or an iterable of chunks."""
    write_chunks_atomic(member_path(root, relative), (data,) if isinstance(data, bytes) else data)


def json_bytes(value: object) -> bytes:
    """``value`` as indented JSON text, newline-terminated, UTF-8 bytes (deterministic)."""
    return (json.dumps(value, indent=1) + "\n").encode()


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data`` as 64 hex digits."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes as 64 hex digits (read in chunks); InputError naming the
    file if it cannot be read."""
    try:
        with open(path, "rb") as handle:
            return hashlib.file_digest(handle, "sha256").hexdigest()
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror})") from None


def read_limited(path: Path, limit: int, missing: str = "file not found") -> bytes:
    """The bytes of the regular file ``path``; InputError naming it if it is missing (with the
    reason ``missing``), not a regular file, unreadable, or larger than ``limit`` bytes."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise InputError(path, "is a folder, not a file" if path.is_dir() else "is not a regular file")
        if info.st_size > limit:
            raise InputError(path, f"is {info.st_size} bytes, more than the {limit} accepted")
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except FileNotFoundError:
        raise _missing(path, missing) from None
    except NotADirectoryError:
        raise InputError(path, "cannot be read (a file stands where a folder of its path belongs)") from None
    except OSError as error:
        raise InputError(path, f"cannot be read ({error.strerror})") from None
    if len(data) > limit:
        raise InputError(path, f"is more than the {limit} bytes accepted")
    return data


def _missing(path: Path, missing: str) -> InputError:
    """The InputError for a missing ``path``: about the nearest missing folder of its path
    when that is what is missing ("no such folder"), else about the file (``missing``)."""
    parent = path.parent
    if not parent.exists() and not parent.is_symlink():
        while not parent.parent.exists() and parent.parent != parent:
            parent = parent.parent
        return InputError(parent, "no such folder")
    return InputError(path, missing)


def numbered_name(parent: Path, stem: str, number: int) -> Path:
    """``parent/stem-NNN``: a default output folder's name (three digits or more)."""
    return Path(parent) / f"{stem}-{number:03d}"


@contextlib.contextmanager
def numbered_output(parent: Path, stem: str) -> Iterator[Path]:
    """Yield a fresh output folder name ``parent/stem-NNN``, the number one past every one
    taken (by a folder, a file, a staging folder or a reservation), for a command given no
    ``--out``. The name is reserved for the block by creating ``parent/.stem-NNN.reserved``
    (mkdir is atomic, so two commands never get one name; a taken number is skipped and the
    next tried), and never names anything that already exists, even an empty folder. The
    output itself is still written by staged_dir, complete or not at all; the reservation
    is removed at the end of the block."""
    parent = Path(parent)
    if parent.is_symlink():  # as an --out that is a link: the writes would land elsewhere
        raise InputError(
            parent, "is a symbolic link; the default output folder must be a real folder (or give --out)"
        )
    created = not os.path.lexists(parent)
    make_folder(parent)
    try:
        yield from _reserve_numbered(parent, stem)
    finally:
        if created:  # a command that wrote nothing leaves no empty out/ behind
            with contextlib.suppress(OSError):
                parent.rmdir()


def _reserve_numbered(parent: Path, stem: str) -> Iterator[Path]:
    """numbered_output's search and reservation in the existing folder ``parent``."""
    try:
        names = os.listdir(parent)
    except OSError as error:
        raise InputError(parent, f"cannot be read ({error.strerror})") from None
    pattern = re.compile(rf"\.?{re.escape(stem)}-(\d+)(?:\..*)?")
    taken = [int(m.group(1)) for name in names if (m := pattern.fullmatch(name))]
    number = max(taken, default=0) + 1
    for _ in range(1000):
        out = numbered_name(parent, stem, number)
        reservation = parent / f".{out.name}.reserved"
        number += 1
        try:
            reservation.mkdir()
        except FileExistsError:
            continue
        except OSError as error:
            raise refused(reservation, "cannot create the folder", error) from None
        try:
            if os.path.lexists(out):
                continue
            yield out
            return
        finally:
            with contextlib.suppress(OSError):
                reservation.rmdir()
    raise JobError(parent, f"found no free name {stem}-NNN in 1000 tries; name the output with --out")


class _DuplicateKey(ValueError):
    def __init__(self, key: object) -> None:
        super().__init__(f"has the key {excerpt(key, 40)} twice")


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    """A JSON object's pairs as a dict; _DuplicateKey if a key comes twice."""
    value: dict = {}
    for key, item in pairs:
        if key in value:
            raise _DuplicateKey(key)
        value[key] = item
    return value


def nesting(value: object) -> int:
    """How deeply lists and mappings nest in ``value`` (0 for a scalar), counted without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is not None:
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in children)
    return deepest


def read_json(path: Path, missing_hint: str = "") -> object:
    """The value in a JSON file; InputError naming the file if it is missing (``missing_hint``
    appended), larger than MAX_JSON_BYTES, not UTF-8 JSON, has a key twice in one object, or
    nests more than MAX_NESTING levels."""
    data = read_limited(path, MAX_JSON_BYTES, f"file not found{missing_hint}")
    try:
        value = json.loads(data.decode("utf-8"), object_pairs_hook=_unique_keys)
    except UnicodeDecodeError:
        raise InputError(path, "not valid JSON (not UTF-8 text)") from None
    except _DuplicateKey as error:
        raise InputError(path, str(error)) from None
    except RecursionError:
        raise InputError(path, f"not valid JSON (nested more than {MAX_NESTING} levels)") from None
    except ValueError as error:  # JSONDecodeError, or an integer of too many digits
        raise InputError(path, f"not valid JSON ({one_line(str(error), 100)})") from None
    if nesting(value) > MAX_NESTING:
        raise InputError(path, f"nested more than {MAX_NESTING} levels")
    return value


def read_json_object(path: Path, missing_hint: str = "") -> dict:
    """A JSON file holding one object (a description such as scene.json), read by read_json;
    InputError naming the file if that fails or the value is not an object."""
    value = read_json(path, missing_hint)
    if not isinstance(value, dict):
        raise InputError(path, "must hold a JSON object")
    return value


class _StrictYamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (nothing is expanded), with duplicate keys refused
    and nesting bounded by MAX_NESTING."""

    depth = 0

    def compose_node(self, parent: yaml.Node | None, index: object) -> yaml.Node:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise yaml.composer.ComposerError(
                None, None, "aliases (*name) are not accepted", event.start_mark
            )
        nested = isinstance(event, yaml.CollectionStartEvent)
        if nested and self.depth >= MAX_NESTING:
            raise yaml.composer.ComposerError(
                None, None, f"nested more than {MAX_NESTING} levels", event.start_mark
            )
        self.depth += nested
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= nested

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        mapping = super().construct_mapping(node, deep)
        if len(mapping) < len(node.value):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {excerpt(key, 40)}", key_node.start_mark
                    )
                seen.add(key)
        return mapping


def _yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML error in one short line: the problem and where."""
    if isinstance(error, yaml.MarkedYAMLError) and error.problem:
        mark = error.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        return f"{one_line(error.problem, 100)}{where}"
    return one_line(str(error) or type(error).__name__, 100)


def read_yaml(path: Path) -> object:
    """The value in a YAML file (None when empty), read within MAX_SETTINGS_BYTES by the strict
    loader above; InputError naming the file if it is missing, too large, not UTF-8 or not YAML."""
    data = read_limited(path, MAX_SETTINGS_BYTES, "no such file")
    try:
        return yaml.load(data.decode("utf-8"), Loader=_StrictYamlLoader)
    except UnicodeDecodeError:
        raise InputError(path, "not valid YAML (not UTF-8 text)") from None
    except yaml.YAMLError as error:
        raise InputError(path, f"not valid YAML ({_yaml_problem(error)})") from None
    except (ValueError, OverflowError) as error:  # a tagged or timestamp scalar that does not convert
        raise InputError(path, f"not valid YAML ({one_line(str(error), 100)})") from None


def read_settings(path: Path, known: set[str], what: str, shown: set[str] | None = None) -> dict:
    """A YAML file's mapping of settings (empty file: {}), its keys all in ``known``; InputError
    naming the file if read_yaml refuses it, it is not a mapping, or it has unknown keys (the
    message lists ``shown``, by default ``known``)."""
    values = read_yaml(path)
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise InputError(path, f"must be a mapping of {what}")
    unknown = sorted(key_text(key) for key in values if key not in known)
    if unknown:
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        listed = ", ".join(sorted(known if shown is None else shown))
        raise InputError(path, f"unknown key(s) {', '.join(unknown[:5])}{more} (known: {listed})")
    return values


def spec_number(spec_path: Path, name: str, value: object) -> float:
    """A description file's field ``name`` as a finite number; InputError naming the file if not."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(spec_path, f"'{name}' must be a finite number, got {excerpt(value)}")
    return float(value)


def spec_text(spec_path: Path, name: str, value: object) -> str:
    """A description file's field ``name`` as a non-empty string; InputError naming the file if not."""
    if not isinstance(value, str) or not value:
        raise InputError(spec_path, f"'{name}' must be a non-empty string, got {excerpt(value)}")
    return value


def spec_member(folder: Path, spec_path: Path, name: str, value: object) -> Path:
    """A description file's field ``name`` as a file inside ``folder``, resolved; InputError
    naming the description if it is not a file name or, resolved, points outside the folder."""
    if not isinstance(value, str) or not value or "\0" in value:
        raise InputError(spec_path, f"'{name}' must be a file name, got {excerpt(value)}")
    root = Path(folder).resolve()
    try:
        path = (root / value).resolve()
    except (OSError, RuntimeError):  # a symbolic link loop, a name too long
        raise InputError(spec_path, f"'{name}' is not a usable file name: {excerpt(value)}") from None
    if path == root or not path.is_relative_to(root):
        raise InputError(spec_path, f"'{name}' points outside the folder: {excerpt(value)}")
    return path


def make_folder(path: Path) -> None:
    """Create the folder ``path`` and its parents; InputError if a file is in the way,
    JobError if the file system refuses (no permission, read-only, full)."""
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(path, "is not a folder (or a file is in its way)") from None
    except OSError as error:
        raise refused(path, "cannot create the folder", error) from None


def folder_is_empty(out: Path) -> bool:
    """Whether the folder ``out`` is missing or empty; InputError if it is not a folder or
    cannot be listed."""
    out = Path(out)
    if not out.exists() and not out.is_symlink():
        return True
    if not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    try:
        with os.scandir(out) as entries:
            return next(entries, None) is None
    except OSError as error:
        raise InputError(out, f"cannot be read ({error.strerror})") from None


def check_output_dir(out: Path, overwrite: bool) -> None:
    """InputError unless ``out`` can be created (or, with ``overwrite``, replaced): not the
    root folder, not a file, and empty unless ``overwrite``."""
    resolved = Path(out).resolve()
    if resolved == Path(resolved.anchor):
        raise InputError(out, "is the root folder; name a folder for the output")
    if not folder_is_empty(out) and not overwrite:
        raise InputError(out, "already exists and is not empty (pass --overwrite to replace it)")


def check_apart(out: Path, inputs: Iterable[Path], allow_inside: bool = False) -> None:
    """InputError naming ``out`` if the output folder holds one of ``inputs`` (replacing it
    would destroy that input) or, unless ``allow_inside``, lies inside one (filling it
    would change that input)."""
    target = Path(out).resolve()
    for item in inputs:
        source = Path(item).resolve()
        if source.is_relative_to(target):
            raise InputError(out, f"holds the input {item}; choose an output folder apart from the inputs")
        if not allow_inside and target.is_relative_to(source):
            raise InputError(
                out, f"lies inside the input {item}; choose an output folder apart from the inputs"
            )


def _swap_in(staging: Path, final: Path) -> None:
    """Rename ``staging`` to ``final``; an existing ``final`` is moved aside first and deleted
    only once the new folder is in place."""
    try:
        if final.exists():
            retired = final.with_name(f".{final.name}.old-{os.getpid()}")
            with stop_signals_blocked():  # never the old folder moved aside and the new one not in
                os.replace(final, retired)
                os.replace(staging, final)
            shutil.rmtree(retired)
        else:
            os.replace(staging, final)
    except OSError as error:
        raise JobError(final, f"cannot move the finished output into place ({error.strerror})") from None


@contextlib.contextmanager
def staged_dir(out: Path, overwrite: bool) -> Iterator[Path]:
    """Yield a fresh staging folder beside ``out`` that becomes ``out`` only if the block
    succeeds; on any exit the staging folder is removed. An existing ``out`` is replaced
    only then (with ``overwrite``), so a failure leaves it as it was. A JobError from the
    block names its file by its place in ``out``."""
    check_output_dir(out, overwrite)
    final = Path(out).resolve()
    if final.exists() and Path.cwd().resolve().is_relative_to(final):
        raise InputError(
            out, "is or holds the current folder, which the new output would replace; run from elsewhere"
        )
    make_folder(final.parent)
    staging = final.with_name(f".{final.name}.partial-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        staging.mkdir()
    except OSError as error:
        raise refused(final.parent, "cannot create a folder here", error) from None
    try:
        yield staging
        _swap_in(staging, final)
    except JobError as error:  # name the file by where it was going, not by the staging folder
        raise type(error)(error.where.replace(str(staging), str(final)), error.reason) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
