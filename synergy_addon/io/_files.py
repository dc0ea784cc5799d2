"""File helpers shared by the readers and writers: text decoding, time digits; atomic writes (from outputs)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..outputs import write_bytes_atomic, write_text_atomic

__all__ = ["cut_mid_line", "note", "read_text", "time_digits", "write_bytes_atomic", "write_text_atomic"]


def time_digits(time_s) -> int:
    """Significant digits that keep consecutive times distinct: 9, more for late starts (t = 1e9 s at 100 Hz)."""
    import numpy as np

    t = np.asarray(time_s, dtype=float)
    if t.size < 2:
        return 9
    step = float(np.min(np.abs(np.diff(t)))) or 1.0
    span = float(np.max(np.abs(t))) or step
    # digits to the step's place, plus three below it so the step itself reads back to 0.1 %
    return int(min(17, max(9, np.ceil(np.log10(max(span / step, 1.0))) + 4)))


def note(notes: list[str], message: str, stacklevel: int = 3) -> None:
    """Say ``message`` twice: in the recording's ``notes`` and as a :class:`SynergyWarning`."""
    import warnings

    from ..errors import SynergyWarning

    notes.append(message)
    warnings.warn(message, SynergyWarning, stacklevel=stacklevel + 1)


def cut_mid_line(text: str) -> bool:
    """True when ``text`` does not end with a line end: its last line may be cut inside a number.

    Every writer of these formats ends its files with a newline, so a last
    data row without one is dropped (with a warning) rather than read with a
    number that may have lost its last digits.
    """
    return bool(text) and not text.endswith(("\n", "\r"))


def read_text(path: str | os.PathLike) -> str:
    """A text file as str (UTF-8, falling back to Latin-1); InputError if unreadable."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", path=path) from None
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")
