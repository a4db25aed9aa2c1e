"""The exceptions a user sees as one line.

Anything that a user can fix by changing a file, a scene id or a flag raises
:class:`InputError`; the CLI prints it as one line (``path: reason``) and exits with
status 2. A job that the machine could not finish (a full disk, workers that keep
dying) raises :class:`JobError`: one line, status 1. Every other exception is a bug
in scene3d.
"""

from __future__ import annotations

import contextlib
import errno
import reprlib
import signal
from collections.abc import Iterator
from pathlib import Path


class Scene3dError(Exception):
    """A problem reported as ``where: reason``: the file (or id) it concerns and why."""

    def __init__(self, where: str | Path, reason: str) -> None:
        self.where = str(where)
        self.reason = reason
        super().__init__(f"{self.where}: {reason}")

    def __reduce__(self) -> tuple:
        """Pickle by (where, reason), so the error crosses from worker processes intact."""
        return (type(self), (self.where, self.reason))


class InputError(Scene3dError):
    """A problem with user input."""


class JobError(Scene3dError):
    """A job that could not finish for a reason outside its input; what was written so
    far is complete, and ``--resume`` goes on from there."""


class UnwritableError(JobError):
    """A JobError that running again cannot cure: the file system refuses the place for good
    (read-only, no permission, a virtual file system such as /proc). Messages never offer
    to run the command again for it."""


PERMANENT_ERRNOS = frozenset({errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOENT, errno.ENOTDIR})
"""OSError numbers of a write that fails the same way every time (see UnwritableError)."""


def refused(path: str | Path, reason: str, error: OSError) -> JobError:
    """The JobError for a write of ``path`` the file system refused with ``error``: an
    UnwritableError when running again cannot help (PERMANENT_ERRNOS), naming the cause."""
    permanent = error.errno in PERMANENT_ERRNOS
    if permanent:
        return UnwritableError(path, f"{reason} ({error.strerror}); choose a place that can be written")
    return JobError(path, f"{reason} ({error.strerror})")


_SHORT_REPR = reprlib.Repr()
_SHORT_REPR.maxlevel, _SHORT_REPR.maxstring, _SHORT_REPR.maxother = 2, 40, 40
_SHORT_REPR.maxdict = _SHORT_REPR.maxlist = _SHORT_REPR.maxtuple = _SHORT_REPR.maxset = 4


def excerpt(value: object, limit: int = 60) -> str:
    """A short repr of ``value`` (at most ``limit`` characters, nested and long values elided
    before they are built), for quoting a bad value in a message."""
    text = _SHORT_REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def key_text(key: object) -> str:
    """A key as a message shows it: a short printable name as it is, anything else quoted short."""
    return key if isinstance(key, str) and key.isprintable() and len(key) <= 40 else excerpt(key, 40)


class Interrupted(KeyboardInterrupt):
    """The process was asked to stop by a signal (SIGINT, SIGTERM or SIGHUP): raised in the
    main thread so that every ``finally`` and cleanup runs; the exit status is 128 + signal.
    ``hint`` says what the interrupted command left (empty: nothing worth saying)."""

    def __init__(self, signum: int, hint: str = "") -> None:
        self.signum, self.hint = signum, hint
        super().__init__(signum)

    def __reduce__(self) -> tuple:
        return (type(self), (self.signum, self.hint))


STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM, signal.SIGHUP})
"""The signals that stop a command (the command line turns them into Interrupted)."""


@contextlib.contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """Hold back STOP_SIGNALS in this thread for the block: one that arrives meanwhile is
    delivered (and raises) right after it, so the block is never cut in two. A process
    started in the block inherits the blocked signals."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def one_line(text: str, limit: int = 200) -> str:
    """``text`` with its line breaks (and the spaces around them) turned into single spaces
    and cut to at most ``limit`` characters, for a message that must stay one short line
    whatever it quotes (a library's error text, say)."""
    text = " ".join(part.strip() for part in text.splitlines() if part.strip())
    return text if len(text) <= limit else text[: limit - 3] + "..."
