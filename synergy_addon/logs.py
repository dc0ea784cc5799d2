"""The solver's log: one logger tree, ``synergy_addon``, whatever the package is installed as.

Inside Blender the package is ``bl_ext.<repository>.synergy_control.synergy_addon``, so
``logging.getLogger(__name__)`` would put records outside the tree that the command line
(``--verbose`` / ``--quiet``) and the extension's preferences (Log level) set. Modules take
their logger from :func:`get_logger` instead::

    from ..logs import get_logger

    log = get_logger(__name__)  # "synergy_addon.mocap.reader" everywhere
    log.info("marker set %s chosen (%d of %d markers seen)", name, seen, total)

What is logged: INFO for the steps of a job and the choices made on the user's behalf
(the marker set, the suggested N, a stage's result), DEBUG for optimiser iterations.
Things the user must act on stay warnings (:class:`errors.SynergyWarning`) or errors.

Front ends set the level once: the command line with
``set_level(level_from_flags(verbose, quiet), handler=...)``, Blender from the preferences'
spelling (``set_level("info", handler=...)``). A front end that sets no handler leaves the
records to Python's last-resort handler, which shows warnings and errors only.
"""

from __future__ import annotations

import logging

from .choices import Choice

ROOT = "synergy_addon"


class LogLevel(Choice):
    """The levels offered to users, spelled as in the preferences and the TOML."""

    ERROR = "error"
    WARNING = "warning"
    INFO = "info"
    DEBUG = "debug"

    @property
    def number(self) -> int:
        return getattr(logging, self.name)


def logger_name(module: str) -> str:
    """``module`` (a ``__name__``) as a name in the ``synergy_addon`` tree.

    The package's own name is the last ``synergy_addon`` of the dotted path (a Blender
    repository may itself be called ``synergy_addon``); a name outside the package keeps
    its last part, below the root.
    """
    parts = module.split(".")
    if ROOT in parts:
        parts = parts[len(parts) - 1 - parts[::-1].index(ROOT) :]
    else:
        parts = [ROOT, *parts[-1:]]
    return ".".join(parts)


def get_logger(module: str) -> logging.Logger:
    """The logger of ``module`` (pass ``__name__``), below ``synergy_addon``."""
    return logging.getLogger(logger_name(module))


def parse_level(level: LogLevel | str | int) -> int:
    """The ``logging`` number of ``level``: a :class:`LogLevel`, its spelling (``"info"``) or a number.

    An unknown spelling, a negative number or anything else raises ``ValueError`` naming the choices.
    """
    choices = ", ".join(LogLevel.values())
    if isinstance(level, LogLevel):
        return level.number
    if isinstance(level, str):
        try:
            return LogLevel(level.strip().lower()).number
        except ValueError:
            raise ValueError(f"unknown log level {level!r}: use one of {choices}") from None
    if isinstance(level, int) and not isinstance(level, bool) and level >= 0:
        return int(level)
    raise ValueError(f"log level {level!r} is neither one of {choices} nor a logging level number (>= 0)")


def level_from_flags(verbose: int = 0, quiet: bool = False) -> LogLevel:
    """The level of the command line's flags: ``-vv`` debug, ``-v`` info, ``-q`` error, else warning.

    ``verbose`` wins over ``quiet`` (asking for more is the explicit wish).
    """
    if verbose >= 2:
        return LogLevel.DEBUG
    if verbose == 1:
        return LogLevel.INFO
    return LogLevel.ERROR if quiet else LogLevel.WARNING


def set_level(level: LogLevel | str | int, *, handler: logging.Handler | None = None) -> int:
    """Set the level of the whole tree; with ``handler``, make it the tree's only handler.

    Handlers are swapped under logging's lock, so a record logged meanwhile by another
    thread (a Blender job) reaches the old handler or the new one.

    ``level`` is a :class:`LogLevel`, its spelling (``"info"``) or a ``logging`` number
    (:func:`parse_level`). Returns the number set. An unknown spelling raises ``ValueError``
    naming the choices; the tree is then left as it was.
    """
    number = parse_level(level)
    root = logging.getLogger(ROOT)
    root.setLevel(number)
    if handler is not None:
        # the new one first, then the others off (addHandler/removeHandler take logging's lock):
        # a record logged meanwhile reaches one of them, never none
        root.addHandler(handler)  # once: addHandler skips a handler already there
        for old in list(root.handlers):
            if old is not handler:
                root.removeHandler(old)
        root.propagate = False
    return number
