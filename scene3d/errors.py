"""The one exception type for problems with a user's input.

Anything that a user can fix by changing a file, a scene id or a flag raises
:class:`InputError`. The CLI prints it as one line (``path: reason``) and exits
with status 2. Every other exception is a bug in scene3d.
"""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """A problem with user input, carrying the file (or id) it concerns and why."""

    def __init__(self, where: str | Path, reason: str) -> None:
        self.where = str(where)
        self.reason = reason
        super().__init__(f"{self.where}: {reason}")

    def __reduce__(self) -> tuple:
        """Pickle by (where, reason), so the error crosses from worker processes intact."""
        return (type(self), (self.where, self.reason))
