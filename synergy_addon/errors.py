"""Errors and warnings of the solver.

Every error raised on purpose by the solver is a :class:`SynergyError` whose
message is a sentence a user can act on: it names the file, channel, frame,
time or config field at fault and says what to do. The command line prints
it without a traceback; the Blender operators turn it into
``report({'ERROR'}, ...)``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from os import PathLike


class SynergyError(Exception):
    """Base class of the solver's user-facing errors."""


class InputError(SynergyError):
    """A file or an in-memory input is unreadable, inconsistent or unusable.

    The context (path, channel, frame, time, field) is prefixed to the message
    so every error names where the problem is.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | PathLike | None = None,
        channel: str | None = None,
        frame: int | None = None,
        time_s: float | None = None,
        field: str | None = None,
    ) -> None:
        self.path = None if path is None else str(path)
        self.channel = channel
        self.frame = frame
        self.time_s = time_s
        self.field = field
        where = []
        if self.path is not None:
            where.append(self.path)
        if channel is not None:
            where.append(f"channel '{channel}'")
        if field is not None:
            where.append(f"field '{field}'")
        if frame is not None:
            where.append(f"frame {frame}")
        if time_s is not None:
            where.append(f"t = {time_s:.3f} s")
        self.message = message
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


class ConfigError(InputError):
    """A configuration value or key is invalid."""


class OutputError(InputError):
    """An output cannot be written (no permission, full disk, folder held by another run...).

    The message names the folder; nothing half-written is left behind.
    """


class UsageError(SynergyError):
    """The command line was used wrongly (options that exclude each other...): exit status 2."""


class Terminated(BaseException):
    """The process was asked to stop (SIGTERM): raised from the signal handler so that cleanup runs."""


class SolverError(SynergyError):
    """A computation failed (unstable simulation, optimiser failure...)."""


class Cancelled(SynergyError):
    """The user asked a long computation to stop."""

    def __init__(self, message: str = "cancelled by the user") -> None:
        super().__init__(message)


class SynergyWarning(UserWarning):
    """Something was changed or skipped on the user's behalf (and said so)."""


def nearest(name: str, candidates: Iterable[str]) -> str:
    """Return ``" Did you mean 'x'?"`` for the closest candidate, or ``""``."""
    candidates = list(candidates)
    match = difflib.get_close_matches(name, candidates, n=1, cutoff=0.5)
    if not match:
        lowered = {c.lower(): c for c in candidates}
        match = [lowered[name.lower()]] if name.lower() in lowered else []
    return f" Did you mean '{match[0]}'?" if match else ""


def unknown_name_message(kind: str, name: str, candidates: Iterable[str]) -> str:
    """A sentence for an unknown channel/DoF/muscle/key, listing what exists."""
    candidates = list(candidates)
    listed = ", ".join(candidates[:20]) + (" ..." if len(candidates) > 20 else "")
    return f"no {kind} named '{name}'.{nearest(name, candidates)} Available: {listed or 'none'}."
