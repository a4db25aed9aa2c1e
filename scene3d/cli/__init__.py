"""Command line: a thin layer over the Python API. Input problems print one line and exit 2.

SIGINT, SIGTERM and SIGHUP stop a command the same way: every cleanup runs (staging
folders are removed, workers are stopped), one line says so, and the exit status is
128 + the signal (130, 143, 129).

One module per verb group: scene3d.cli.composites (place, compare, generate, sequence),
scene3d.cli.detection (train, evaluate, experiment), scene3d.cli.catalog (planes, scenes, import,
fetch, objects); scene3d.cli.options holds the argument types and the options generated from the
settings records.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import NoReturn

from scene3d import __version__
from scene3d.cli import catalog, composites, detection
from scene3d.cli.options import DEFAULT_OUT_PARENT, NUMBERED_OUTPUTS, path_arg
from scene3d.errors import STOP_SIGNALS, InputError, Interrupted, Scene3dError, one_line
from scene3d.io import catalog as data_catalog
from scene3d.io.files import check_apart, numbered_output
from scene3d.store.cache import cache_dir


class _OneLineParser(argparse.ArgumentParser):
    """Command-line mistakes get one line (and exit 2), as every other input problem does.
    Options are never abbreviated: an abbreviation could come to mean another option."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, allow_abbrev=False, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


GROUPS = (composites, detection, catalog)
"""The verb groups, each a module with ``add_commands`` and ``HANDLERS``."""


def _parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(prog="scene3d", description=__doc__.split("\n\nOne module")[0])
    parser.add_argument("--version", action="version", version=f"scene3d {__version__}")
    parser.add_argument("--data-dir", type=path_arg, help="data folder for imported scenes and objects")
    commands = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.add_commands(commands)
    return parser


def _stop(signum: int, frame: object) -> NoReturn:
    raise Interrupted(signum)


@contextlib.contextmanager
def _stop_signals_raise() -> Iterator[None]:
    """In the block, SIGINT, SIGTERM and SIGHUP raise Interrupted (in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _stop) for signum in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``scene3d`` command; returns the exit status."""
    try:
        args = _parser().parse_args(_negative_values_joined(sys.argv[1:] if argv is None else argv))
    except SystemExit as done:  # --help, --version, or a mistake already reported in one line
        return int(done.code or 0)
    try:
        with _stop_signals_raise():
            return _run(args)
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


NEGATIVE_VALUE = re.compile(r"-[0-9][0-9.,eE+-]*")


def _negative_values_joined(argv: list[str]) -> list[str]:
    """``--light -30,45`` as ``--light=-30,45``: argparse takes a value that starts with a dash
    and is no plain number for an option, so an option's negative numbers are joined to it."""
    joined: list[str] = []
    for token in argv:
        if (
            joined
            and joined[-1].startswith("--")
            and "=" not in joined[-1]
            and NEGATIVE_VALUE.fullmatch(token)
        ):
            joined[-1] += "=" + token
        else:
            joined.append(token)
    return joined


def _check_output_place(out: Path, data: Path | None) -> None:
    """InputError unless ``out`` may be written whatever the command: not a symbolic link
    (replacing it would replace the folder it points to), and apart from the catalog (the
    data folder's scenes and objects, the built-in assets) and the cache folder."""
    if Path(out).is_symlink():
        raise InputError(out, "is a symbolic link; name the folder itself")
    folder = data_catalog.data_dir(data)
    cache = cache_dir()
    kept = [folder / "scenes", folder / "objects", data_catalog.assets_dir(), *([cache] if cache else [])]
    check_apart(out, kept)


def _run(args: argparse.Namespace) -> int:
    """The command ``args`` names; its exit status, and one line on stderr for a failure."""
    handlers = {name: run for group in GROUPS for name, run in group.HANDLERS.items()}
    try:
        with contextlib.ExitStack() as reserved:
            if args.command in NUMBERED_OUTPUTS and args.out is None:
                if getattr(args, "resume", False):
                    raise InputError("--resume", "needs --out naming the folder of the job to finish")
                args.out = reserved.enter_context(numbered_output(DEFAULT_OUT_PARENT, args.command))
            if getattr(args, "out", None) is not None:
                _check_output_place(args.out, args.data_dir)
            return handlers[args.command](args)
    except Scene3dError as error:
        print(f"scene3d: error: {one_line(str(error), sys.maxsize)}", file=sys.stderr)
        return 2 if isinstance(error, InputError) else 1
    except KeyboardInterrupt as error:  # Interrupted, or a Ctrl-C that came before the handler was set
        signum = error.signum if isinstance(error, Interrupted) else signal.SIGINT
        name = "" if signum == signal.SIGINT else f" by {signal.Signals(signum).name}"
        hint = f"; {error.hint}" if isinstance(error, Interrupted) and error.hint else ""
        print(f"scene3d: interrupted{name}{hint}", file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
