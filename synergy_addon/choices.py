"""Options as enums: :class:`Choice`, the base of every option spelled in the TOML config.

Members are strings (``Stage.RAW == "raw"``, ``f"{Stage.RAW}" == "raw"``), so files,
JSON, dictionary keys and comparisons keep the plain spelling; :meth:`Choice.parse`
turns a user's string into a member or refuses it with one sentence naming the field,
the choices and the nearest one::

    class Stage(Choice):
        RAW = "raw"
        PARAMETERS = "parameters"

    Stage.parse("paramters", "solve.stages")
    # ConfigError: field 'solve.stages': unknown stage 'paramters'; use one of raw,
    # parameters. Did you mean 'parameters'?

This module imports nothing of the package but :mod:`.errors`, so any module may use it.
"""

from __future__ import annotations

import re
from enum import StrEnum

from .errors import ConfigError, InputError, nearest


class Choice(StrEnum):
    """An option spelled as in the TOML config and on the command line."""

    @classmethod
    def label(cls) -> str:
        """What one member is called in messages: the class name in words (``EMGFormat``: "EMG format")."""
        words = re.findall(r"[A-Z]+(?=[A-Z][a-z]|$)|[A-Z][a-z0-9]*", cls.__name__)
        return " ".join(w if w.isupper() and len(w) > 1 else w.lower() for w in words)

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """The spellings, in the order of the class (for argparse choices and the docs)."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(
        cls,
        value,
        field: str,
        what: str | None = None,
        error: type[InputError] = ConfigError,
        *,
        path=None,
    ):
        """The member spelled ``value``; otherwise ``error`` naming ``path``, ``field`` and the choices.

        ``what`` names the option in the sentence (default :meth:`label`).
        """
        try:
            return cls(value)
        except ValueError:
            choices = cls.values()
            raise error(
                f"unknown {what or cls.label()} {value!r}; use one of {', '.join(choices)}."
                + nearest(str(value), choices),
                path=path,
                field=field,
            ) from None
