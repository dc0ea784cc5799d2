"""Writing a configuration back as TOML (:func:`dump_config`, :func:`save_config`).

``loads_config(dump_config(c), base_dir)`` equals ``c`` exactly: floats are
written with ``repr``, which round-trips, and paths relative to the folder
the file is saved in when one is given.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from .config_schema import PATH_FIELDS, SolveConfig


def _toml_key(key: str) -> str:
    if key and all(ch.isalnum() or ch in "_-" for ch in key):
        return key
    return _toml_str(key)


def _toml_str(value: str) -> str:
    out = ['"']
    for ch in value:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(ch in text for ch in ".eE") else text + ".0"
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, Path):
        return _toml_str(value.as_posix())
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _path_text(path: Path, relative_to: Path | None) -> str:
    if relative_to is not None:
        try:
            return Path(_relpath(path, relative_to)).as_posix()
        except ValueError:  # another drive on Windows
            pass
    return path.as_posix()


def _relpath(path: Path, start: Path) -> str:
    import os

    return os.path.relpath(path, start)


def dump_config(config: SolveConfig, relative_to: str | Path | None = None) -> str:
    """Write ``config`` as TOML text.

    Paths are written relative to ``relative_to`` (the folder the file will be
    saved in) when given, absolute otherwise, so that loading the text from
    that folder gives back an equal config.
    """
    rel = None if relative_to is None else Path(relative_to).resolve()
    lines: list[str] = []
    for name in (
        "subject",
        "motion",
        "emg",
        "processing",
        "muscles",
        "synergies",
        "trials",
        "solve",
        "output",
        "throw",
    ):
        if name == "throw" and not config.throw:
            continue  # written only when the config has one (a solve's folder keeps it for `throw`)
        if name == "muscles":
            for muscle, values in config.muscles.items():
                lines += ["", f"[muscles.{_toml_key(muscle)}]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values.items()]
            continue
        if name in ("processing", "throw"):
            section = getattr(config, name)
            scalars = {k: v for k, v in section.items() if not isinstance(v, dict)}
            tables = {}
        else:
            obj = getattr(config, name)
            scalars, tables = {}, {}
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if value is None:
                    continue
                (tables if isinstance(value, dict) else scalars)[f.name] = value
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        for key, value in scalars.items():
            if (name, key) in PATH_FIELDS:
                text = _toml_str(_path_text(Path(value), rel))
            else:
                text = _toml_value(value)
            lines.append(f"{_toml_key(key)} = {text}")
        for key, table in tables.items():
            lines.append("")
            lines.append(f"[{name}.{key}]")
            for k, v in table.items():
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def save_config(config: SolveConfig, path: str | Path) -> None:
    """Write ``config`` to ``path`` with paths relative to its folder."""
    from .outputs import write_text_atomic

    path = Path(path)
    write_text_atomic(path, dump_config(config, relative_to=path.resolve().parent))
