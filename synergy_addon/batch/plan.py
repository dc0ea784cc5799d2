"""The plan of a batch: which sessions to solve, with which overrides.

A plan is a TOML file (or a CSV with the same columns, one row per session)::

    [overrides]                 # optional: applied to every session
    "solve.parameter_evaluations" = 500

    [[session]]
    name = "S01"                # the session's folder name under OUT/sessions/
    config = "configs/s01.toml" # a solve config, relative to the plan
    "synergies.n" = 3           # optional overrides, dotted config keys

    [sweep]                     # optional: every session once per combination
    "synergies.n" = [2, 3, 4]
    "solve.seed" = [0, 1, 2]

Overrides are checked against the config schema (the same checks and
messages as a config file) before anything runs; a mistake names the plan,
the session and the key. A sweep renames each session ``NAME_n3_seed1`` (the
last part of each swept key, then its value).

Public API: :func:`load_plan(path) -> Plan`, :class:`Plan`, :class:`Session`,
:func:`effective_config`, :func:`session_hash`.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import itertools
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import SolveConfig, _toml_key, _toml_value, load_config, loads_config
from ..errors import ConfigError, SynergyError, nearest

SESSION_KEYS = ("name", "config")
PLAN_TABLES = ("session", "sweep", "overrides")
# The batch decides where each session is written.
RESERVED_OVERRIDES = ("output.dir", "output.overwrite")
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.=+-]*$")


@dataclass
class Session:
    """One solve of a plan.

    Attributes:
        name: unique, also the folder name under ``OUT/sessions/``.
        config_path: the solve config (absolute).
        overrides: dotted config key -> value (plan-wide, the session's, then the sweep's).
        config: the config with the overrides applied; None when it could not be read.
        error: why the config could not be read (the session is then recorded as failed).
    """

    name: str
    config_path: Path
    overrides: dict[str, Any] = field(default_factory=dict)
    config: SolveConfig | None = None
    error: str = ""


@dataclass
class Plan:
    """The sessions of a plan file, in the file's order (sweep combinations innermost)."""

    path: Path
    sessions: list[Session]
    sweep: dict[str, list[Any]] = field(default_factory=dict)


# ------------------------------------------------------------------------------ reading


def load_plan(path: str | Path) -> Plan:
    """Read and check a plan (``.toml`` or ``.csv``); see the module docstring.

    Raises :class:`ConfigError` naming the plan, the session and the key for
    a malformed plan or an override the config schema refuses. A session
    whose config file is missing or invalid is kept with its ``error`` set,
    so a batch records it as failed and runs the others.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError("the plan file does not exist; check the path", path=path)
    if path.suffix.lower() == ".csv":
        rows, sweep, common = _read_csv(path), {}, {}
    else:
        rows, sweep, common = _read_toml(path)
    base = path.resolve().parent
    for key, values in sweep.items():
        _check_key(key, path, "[sweep]")
        if not isinstance(values, list) or not values:
            raise ConfigError(
                f"must be a non-empty list of values, got {values!r}", path=path, field=f"sweep.{key}"
            )
    for key in common:
        _check_key(key, path, "[overrides]")
    sessions = []
    for i, row in enumerate(rows):
        sessions += _expand(row, i, sweep, common, base, path)
    _check_unique(sessions, path)
    for s in sessions:
        _resolve(s, path)
    return Plan(path=path.resolve(), sessions=sessions, sweep=sweep)


def _read_toml(path: Path) -> tuple[list[dict], dict, dict]:
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the plan ({exc})", path=path) from None
    for key in raw:
        if key not in PLAN_TABLES:
            raise ConfigError(
                f"unknown table '{key}'.{nearest(key, PLAN_TABLES)} A plan has [[session]] tables and "
                "optional [sweep] and [overrides] tables.",
                path=path,
                field=key,
            )
    rows = raw.get("session", [])
    if not isinstance(rows, list) or not rows:
        raise ConfigError(
            'no sessions: add [[session]] tables with name = "..." and config = "..."', path=path
        )
    return [_flatten(r) for r in rows], _flatten(raw.get("sweep", {})), _flatten(raw.get("overrides", {}))


def _read_csv(path: Path) -> list[dict]:
    """Rows of a CSV plan: name, config, then one column per override (empty: none)."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            table = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError(f"cannot read the plan as CSV ({exc})", path=path) from None
    if not table:
        raise ConfigError(
            "no sessions: the CSV needs a header (name,config,...) and one row per session", path=path
        )
    rows = []
    for row in table:
        rows.append(
            {k.strip(): _csv_value(v) for k, v in row.items() if k and v is not None and v.strip() != ""}
        )
    return rows


def _csv_value(text: str) -> Any:
    """A CSV cell as a TOML value (3, 0.5, true, ["raw"]), or the text itself."""
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _flatten(table: Any, prefix: str = "") -> dict[str, Any]:
    """{"synergies": {"n": 3}} (TOML dotted keys) -> {"synergies.n": 3}; quoted keys stay as they are."""
    if not isinstance(table, dict):
        return table
    out = {}
    for key, value in table.items():
        full = f"{prefix}{key}"
        if isinstance(value, dict) and full not in SESSION_KEYS:
            out.update(_flatten(value, full + "."))
        else:
            out[full] = value
    return out


def _check_key(key: str, plan: Path, where: str) -> None:
    """Refuse keys the batch sets itself, and anything the config schema does not know."""
    if key in SESSION_KEYS:
        raise ConfigError(f"'{key}' belongs to a [[session]] table, not {where}", path=plan, field=key)
    if key in RESERVED_OVERRIDES or key == "output":
        raise ConfigError(
            f"'{key}' cannot be overridden: the batch writes each session to OUT/sessions/NAME",
            path=plan,
            field=key,
        )
    if "." not in key:
        raise ConfigError(
            f'\'{key}\' is not a config key; overrides are dotted keys like "synergies.n" or "solve.seed"',
            path=plan,
            field=key,
        )


def _expand(row: dict, index: int, sweep: dict, common: dict, base: Path, plan: Path) -> list[Session]:
    """One [[session]] row, crossed with the sweep."""
    where = f"session {index + 1}"
    name = row.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(
            f"{where} needs a name of letters, digits, '_', '-', '.', '=' or '+' (it names a folder), got {name!r}",
            path=plan,
            field="session.name",
        )
    config = row.get("config")
    if not isinstance(config, str) or not config.strip():
        raise ConfigError(
            f"session '{name}' needs config = \"path/to/solve.toml\"", path=plan, field="session.config"
        )
    overrides = {k: v for k, v in row.items() if k not in SESSION_KEYS}
    for key in overrides:
        _check_key(key, plan, f"session '{name}'")
        if key in sweep:
            raise ConfigError(
                f"session '{name}' sets '{key}', which [sweep] also varies; remove one of them",
                path=plan,
                field=key,
            )
    config_path = Path(config).expanduser()
    config_path = config_path if config_path.is_absolute() else (base / config_path).resolve()
    sessions = []
    keys = list(sweep)
    for combo in itertools.product(*(sweep[k] for k in keys)):
        suffix = "".join(f"_{k.rsplit('.', 1)[-1]}{_label(v)}" for k, v in zip(keys, combo))
        merged = {**common, **overrides, **dict(zip(keys, combo))}
        sessions.append(Session(name=name + suffix, config_path=config_path, overrides=merged))
    return sessions


def _label(value: Any) -> str:
    text = str(value).lower() if isinstance(value, bool) else str(value)
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-") or "x"


def _check_unique(sessions: list[Session], plan: Path) -> None:
    seen: dict[str, int] = {}
    for s in sessions:
        seen[s.name] = seen.get(s.name, 0) + 1
    dup = sorted(n for n, k in seen.items() if k > 1)
    if dup:
        raise ConfigError(
            f"session names must be unique (each names a folder): {', '.join(dup)} appear more than once",
            path=plan,
            field="session.name",
        )


# ------------------------------------------------------------------------------ configs


def _emit_toml(raw: dict[str, Any]) -> str:
    """A parsed TOML document (tables, scalars and lists) as TOML text."""
    lines: list[str] = []

    def table(path: list[str], content: dict) -> None:
        if path:
            lines.append("[" + ".".join(_toml_key(p) for p in path) + "]")
        for k, v in content.items():
            if not isinstance(v, dict):
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in content.items():
            if isinstance(v, dict):
                table(path + [k], v)

    table([], raw)
    return "\n".join(lines) + "\n"


def _nest(raw: dict, key: str, value: Any) -> None:
    *parents, last = key.split(".")
    node = raw
    for p in parents:
        child = node.setdefault(p, {})
        if not isinstance(child, dict):
            child = node[p] = {}
        node = child
    node[last] = value


def _override_error(exc: ConfigError, overrides: dict, session: str, plan: Path) -> ConfigError | None:
    """The plan's error when ``exc`` is about one of the overrides, else None."""
    for key in overrides:
        if exc.field and (
            exc.field == key or exc.field.startswith(key + ".") or key.startswith(exc.field + ".")
        ):
            return ConfigError(
                f"session '{session}', override '{key}' = {overrides[key]!r}: {exc.message}",
                path=plan,
                field=key,
            )
    return None


def effective_config(
    config_path: Path, overrides: dict[str, Any], *, session: str = "", plan: Path | None = None
):
    """The config at ``config_path`` with ``overrides`` applied, checked like a config file.

    The merged config goes through the same checks as a config file. An
    error about an overridden key raises :class:`ConfigError` naming the plan,
    the session and the key; other problems raise the config's own error.
    """
    config_path = Path(config_path)
    plan = plan or config_path
    base = load_config(config_path)
    if not overrides:
        return base
    raw = tomllib.loads(config_path.read_text(encoding="utf-8"))
    for key, value in overrides.items():
        _nest(raw, key, value)
    try:
        text = _emit_toml(raw)
    except TypeError:
        bad = next(k for k, v in overrides.items() if not _emittable(v))
        raise ConfigError(
            f"session '{session}', override '{bad}': a value must be a number, string, boolean or a list of them",
            path=plan,
            field=bad,
        ) from None
    try:
        return loads_config(text, config_path.resolve().parent, source=config_path)
    except ConfigError as exc:
        raise _override_error(exc, overrides, session, plan) or exc from None


def _emittable(value: Any) -> bool:
    try:
        _toml_value(value)
    except TypeError:
        return False
    return True


def _resolve(session: Session, plan: Path) -> None:
    """Fill ``session.config`` (or ``session.error`` when its config cannot be read)."""
    try:
        session.config = effective_config(
            session.config_path, session.overrides, session=session.name, plan=plan
        )
    except ConfigError as exc:
        if exc.path == str(plan):
            raise
        session.error = str(exc)
    except SynergyError as exc:
        session.error = str(exc)


# ------------------------------------------------------------------------------ hashing


def _file_digest(path: Path, cache: dict) -> str:
    """sha256 of a file's contents (cached on path, size and modification time)."""
    try:
        st = path.stat()
    except OSError:
        return "missing"
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in cache:
        h = hashlib.sha256()
        with path.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        cache[key] = h.hexdigest()
    return cache[key]


def session_hash(config: SolveConfig, cache: dict | None = None) -> str:
    """Content hash of a solve: its config and the contents of its input files.

    File paths are replaced by their contents' digests and ``[output]`` is
    left out, so moving the inputs or the batch folder keeps the hash; any
    changed value or input byte (or another solver version) changes it.
    """
    from ..config import OutputConfig, dump_config

    cache = {} if cache is None else cache
    c = copy.deepcopy(config)
    c.output = OutputConfig()
    for section in (c.emg, c.motion):
        if section.file is not None:
            section.file = Path("sha256-" + _file_digest(Path(section.file), cache))
    markers = Path(c.motion.markers) if c.motion.markers else None
    if markers is not None and markers.is_file():
        c.motion.markers = "sha256-" + _file_digest(markers, cache)
    text = f"synergy-control {__version__}\n" + dump_config(c)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


__all__ = ["Plan", "Session", "effective_config", "load_plan", "session_hash"]
