"""Writing outputs: atomic files and folders, one run per folder, a manifest of what was written.

Every writer of the solver goes through here, so that a failure, a full
disk, a kill or a second run never leaves a half-written file or folder:

* :func:`write_bytes_atomic` / :func:`write_text_atomic`: one file, written
  to a temporary sibling and moved into place.
* :class:`OutputFolder`: a whole result folder, written into a temporary
  sibling and moved into place on success (``with OutputFolder(out, ...) as
  f: write into f.tmp``). A manifest (``.synergy-outputs.json``) in the
  folder lists the files this tool wrote; ``existing="replace"`` replaces
  only those and leaves every other file alone.
* :func:`reserve`: the lock of a folder for a whole run (taken before the
  computation, with the writability and free-space checks), so a second run
  is refused at once and says who holds the folder.
* Temporary files and folders carry the writer's pid in their name:
  :func:`clean_stale` (called by the two above) removes those of dead
  processes, which is how a ``kill -9`` is cleaned up at the next run;
  :func:`install_signal_handlers` makes SIGTERM clean up at once.
* :func:`route_mujoco_log` sends MuJoCo's warnings to :mod:`logging` instead
  of a ``MUJOCO_LOG.TXT`` in the working directory.

Failures raise :class:`~synergy_addon.errors.OutputError` naming the folder.

This module holds the checks, the lock, the manifest and the folders; the
single atomic files and the temporaries are :mod:`.outputs_files`, the
signal handlers and MuJoCo's log :mod:`.outputs_process` (both re-exported here).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import shutil
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

from .errors import OutputError
from .outputs_files import (
    _LOCK,
    _OLD,
    _failure,
    _held,
    _live,
    _pid_alive,
    _remove,
    _temp_name,
    clean_stale,
    replace_folder,
    write_bytes_atomic,
    write_text_atomic,
)
from .outputs_process import install_signal_handlers, mujoco_messages, route_mujoco_log

MANIFEST = ".synergy-outputs.json"
# Room left on the disk beyond what a run writes, bytes.
SPACE_MARGIN = 16 * 1024**2


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


# ------------------------------------------------------------------ checks and locks


def check_writable(out: str | os.PathLike, need_bytes: int = 0) -> Path:
    """The resolved ``out``; OutputError unless it can be created or written with ``need_bytes`` free.

    Nothing is left behind: the check writes and removes one probe file in
    the nearest folder that exists.
    """
    out = Path(out).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise OutputError("the output path is an existing file, not a folder; choose another", path=out)
    base = _existing_ancestor(out.parent if not out.exists() else out)
    if not base.is_dir():
        raise OutputError(f"'{base}' is a file, so the folder cannot be created; choose another", path=out)
    probe = _temp_name(base / "probe")
    try:
        with open(probe, "xb") as fh:
            fh.write(b"0")
    except OSError as exc:
        raise _failure(exc, out, f"write in '{base}'") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    free = shutil.disk_usage(base).free
    if free < need_bytes + SPACE_MARGIN:
        raise OutputError(
            f"the disk holding '{base}' has {free / 1024**2:.0f} MiB free and this run writes about "
            f"{need_bytes / 1024**2:.0f} MiB (plus {SPACE_MARGIN // 1024**2} MiB kept free); free some space "
            "or choose another folder",
            path=out,
        )
    return out


def _lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}{_LOCK}"


def _holder_text(info: dict) -> str:
    return (
        f"pid {info.get('pid')} on {info.get('host')} ('{info.get('command', '?')}', started "
        f"{info.get('started', '?')})"
    )


def _acquire(out: Path, command: str) -> Path:
    lock = _lock_path(out)
    if lock in _held:
        _held[lock] += 1
        return lock
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": command,
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                held = json.loads(lock.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                held = {}
            local = held.get("host") == info["host"]
            if held and (not local or _pid_alive(int(held.get("pid", 0)))):
                raise OutputError(
                    f"another run is writing this folder: {_holder_text(held)}; wait for it to finish or "
                    f"choose another folder (if that run is gone, delete {lock})",
                    path=out,
                ) from None
            _remove(lock)  # a run that was killed: its lock is stale
            continue
        except OSError as exc:
            raise _failure(exc, out, "lock the output folder") from None
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(info, fh)
        _held[lock] = 1
        _live.add(lock)
        return lock
    raise OutputError(f"cannot take the lock {lock}; try again", path=out)


def _release(lock: Path) -> None:
    _held[lock] -= 1
    if _held[lock] == 0:
        del _held[lock]
        _remove(lock)


def _default_command() -> str:
    return "python -m synergy_addon " + " ".join(sys.argv[1:]) if sys.argv else "synergy_addon"


@contextlib.contextmanager
def reserve(out: str | os.PathLike, command: str | None = None, need_bytes: int = 0) -> Iterator[Path]:
    """Hold the folder ``out`` for a run: free-space and writability checks, stale temporaries removed, lock.

    Re-entrant in one process (the writers below take the same lock).
    Yields the resolved folder.
    """
    out = check_writable(out, need_bytes)
    created = []
    for parent in reversed(out.parents):
        if not parent.exists():
            try:
                parent.mkdir()
            except OSError as exc:
                _remove_empty(created)
                raise _failure(exc, out, f"create '{parent}'") from None
            created.append(parent)
    clean_stale(out.parent)
    if out.is_dir():  # files moved in one by one (add_to_folder) leave their temporaries inside
        clean_stale(out)
    try:
        lock = _acquire(out, command or _default_command())
    except BaseException:
        _remove_empty(created)
        raise
    try:
        yield out
    finally:
        _release(lock)
        if not out.exists():
            _remove_empty(created)


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this run created for nothing (deepest first), if still empty."""
    for folder in reversed(folders):
        with contextlib.suppress(OSError):
            folder.rmdir()


# ------------------------------------------------------------------ folders


def read_manifest(folder: str | os.PathLike) -> dict | None:
    """The manifest of an output folder (``files``, ``command``, ``version``, ``written``), or None."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and isinstance(doc.get("files"), list) else None


def written_here(folder: str | os.PathLike) -> set[str]:
    """The names of the files this tool wrote in ``folder``: its manifest's.

    A result folder of an earlier version has no manifest: the file list of
    its own ``results.json`` or ``synergies.json`` (and that file) stand in.
    """
    folder = Path(folder)
    doc = read_manifest(folder)
    if doc is not None:
        return {str(n) for n in doc["files"]}
    for name in ("results.json", "synergies.json"):
        try:
            listed = json.loads((folder / name).read_text(encoding="utf-8")).get("files")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(listed, dict):  # synergies.json: {"coefficients": "...", "plots": [...]}
            listed = [v for x in listed.values() for v in (x if isinstance(x, list) else [x])]
        if isinstance(listed, list):
            return {str(n) for n in listed if isinstance(n, str) and "/" not in n} | {name}
    return set()


def _manifest(files: list[str], command: str) -> str:
    from . import __version__

    doc = {
        "tool": "synergy_addon",
        "version": __version__,
        "command": command,
        "written": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "files": sorted(files),
    }
    return json.dumps(doc, indent=1) + "\n"


def check_existing(out: str | os.PathLike, existing: str = "refuse") -> None:
    """With ``existing="refuse"``, OutputError when ``out`` exists and is not empty (call it before the work)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError("the output path is an existing file, not a folder; choose another", path=out)
    if existing == "refuse" and out.is_dir() and any(out.iterdir()):
        raise OutputError(
            "the output folder exists and is not empty; choose another folder or allow overwriting "
            "(--overwrite, or [output] overwrite = true)",
            path=out,
        )


class OutputFolder:
    """Write a result folder atomically: ``with OutputFolder(out) as f: (f.tmp / "a.csv").write_text(...)``.

    Args:
        out: the destination folder.
        command: what wrote it (for the manifest and the lock); default: the command line.
        existing: what to do with a folder that exists and is not empty:
            "refuse" (OutputError, say --overwrite) or "replace": files this tool wrote
            there before (the manifest's) are replaced or removed, any other file is left
            alone, and a new output named like such a file is refused.
        need_bytes: the estimated size written, checked against the free space first.

    On a clean exit the files of ``tmp`` are moved into ``out`` (a new folder,
    or one holding only earlier outputs, is swapped in whole) and the
    manifest is written; on an exception nothing of ``tmp`` remains.
    ``path`` is the resolved destination.
    """

    def __init__(self, out, *, command: str | None = None, existing: str = "refuse", need_bytes: int = 0):
        if existing not in ("refuse", "replace"):
            raise ValueError(f"existing must be 'refuse' or 'replace', not {existing!r}")
        self.path = Path(out).expanduser().resolve()
        self.command = command or _default_command()
        self.existing = existing
        self.need_bytes = need_bytes
        self.tmp: Path = self.path
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> OutputFolder:
        self._stack.enter_context(reserve(self.path, self.command, self.need_bytes))
        try:
            self._check_existing()
        except BaseException:
            self._stack.close()
            raise
        self.tmp = _temp_name(self.path)
        _live.add(self.tmp)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.tmp.mkdir()
            umask = os.umask(0)
            os.umask(umask)
            self.tmp.chmod(0o777 & ~umask)
        except OSError as exc:
            self._abort()
            raise _failure(exc, self.path, "create the output folder") from None
        return self

    def _check_existing(self) -> None:
        check_existing(self.path, self.existing)

    def _abort(self) -> None:
        _remove(self.tmp)
        self._stack.close()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._abort()
            return
        try:
            self._commit()
        except OSError as err:
            raise _failure(err, self.path, "move the results into place") from None
        finally:
            self._abort()

    def _commit(self) -> None:
        new = sorted(p.name for p in self.tmp.iterdir() if p.name != MANIFEST)
        if not self.path.exists():
            (self.tmp / MANIFEST).write_text(_manifest(new, self.command), encoding="utf-8")
            replace_folder(self.tmp, self.path, _temp_name(self.path, _OLD))
            return
        ours = written_here(self.path)
        present = {p.name for p in self.path.iterdir()} - {MANIFEST}
        foreign = present - ours
        clash = sorted(foreign & set(new))
        if clash:
            raise OutputError(
                f"the folder holds '{clash[0]}', which this tool did not write (it is not in {MANIFEST}); it "
                "is left as it is, so move it away or choose another folder",
                path=self.path,
            )
        if not foreign:
            # only earlier outputs: the new folder replaces the old one in two renames
            (self.tmp / MANIFEST).write_text(_manifest(new, self.command), encoding="utf-8")
            replace_folder(self.tmp, self.path, _temp_name(self.path, _OLD))
            return
        # other files live here: move ours in one by one and drop our stale ones, touching nothing else
        for name in new:
            os.replace(self.tmp / name, self.path / name)
        for name in sorted((ours & present) - set(new)):
            _remove(self.path / name)
        write_text_atomic(self.path / MANIFEST, _manifest(new, self.command))


def register_outputs(folder: str | os.PathLike, names, *, command: str | None = None) -> None:
    """Add ``names`` (files written into ``folder`` by this tool) to its manifest, atomically."""
    folder = Path(folder)
    doc = read_manifest(folder)
    files = set(doc["files"]) if doc else set()
    cmd = (doc or {}).get("command") or command or _default_command()
    write_text_atomic(folder / MANIFEST, _manifest(sorted(files | set(names)), cmd))


def add_to_folder(
    out: str | os.PathLike, files: dict[str, bytes], *, command: str | None = None
) -> list[Path]:
    """Write ``files`` ({name: content}) into ``out`` beside what it holds; returns the paths written.

    For outputs that go into a folder the user owns (``motion`` writes
    beside its input): each file is atomic, the manifest keeps the names
    this tool wrote, and a file of the same name that this tool did not
    write is refused, never replaced.
    """
    out = Path(out).expanduser().resolve()
    size = sum(len(v) for v in files.values())
    with reserve(out, command, need_bytes=size):
        ours = written_here(out) if out.is_dir() else set()
        clash = sorted(n for n in files if (out / n).exists() and n not in ours)
        if clash:
            raise OutputError(
                f"'{clash[0]}' exists and was not written by this tool (it is not in {MANIFEST}); it is "
                "left as it is, so move it away or choose another --out",
                path=out,
            )
        created = not out.exists()
        temps: dict[str, Path] = {}
        try:
            out.mkdir(parents=True, exist_ok=True)
            # every file is complete on disk before the first one is moved into place
            for name, payload in files.items():
                temps[name] = _temp_name(out / name)
                _live.add(temps[name])
                with open(temps[name], "xb") as fh:
                    fh.write(payload)
                    fh.flush()
                    os.fsync(fh.fileno())
            for name, tmp in temps.items():
                os.replace(tmp, out / name)
                _live.discard(tmp)
        except OSError as exc:
            for tmp in temps.values():
                _remove(tmp)
            if created:
                _remove(out)
            raise _failure(exc, out, "write the outputs") from None
        keep = sorted(n for n in ours if (out / n).exists()) + list(files)
        write_text_atomic(out / MANIFEST, _manifest(sorted(set(keep)), command or _default_command()))
        return [out / name for name in files]


__all__ = [
    "MANIFEST",
    "SPACE_MARGIN",
    "OutputFolder",
    "add_to_folder",
    "check_existing",
    "check_writable",
    "clean_stale",
    "install_signal_handlers",
    "mujoco_messages",
    "read_manifest",
    "register_outputs",
    "reserve",
    "route_mujoco_log",
    "write_bytes_atomic",
    "write_text_atomic",
    "written_here",
]
