"""Atomic files and the temporaries of this process (part of :mod:`synergy_addon.outputs`).

* :func:`write_bytes_atomic` / :func:`write_text_atomic`: one file, written
  to a temporary sibling and moved into place.
* Temporaries carry the writer's pid in their name (``.NAME.synergy-tmp-PID-HEX``);
  :func:`clean_stale` removes those of processes that no longer run, and the
  locks (``.NAME.synergy-lock``) such a process left on this host.
* ``_live`` and ``_held``: the temporaries and locks this process holds, removed
  at exit and on SIGTERM (:mod:`synergy_addon.outputs_process`).

Failures raise :class:`~synergy_addon.errors.OutputError` naming the folder.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import secrets
import shutil
import socket
from pathlib import Path

from .errors import OutputError

log = logging.getLogger("synergy_addon.outputs")

_TMP = ".synergy-tmp-"
_OLD = ".synergy-old-"
_LOCK = ".synergy-lock"
_STALE = re.compile(r"^\..*\.synergy-(tmp|old)-(\d+)-[0-9a-f]+$")

_live: set[Path] = set()  # temporaries of this process, removed on exit and on SIGTERM
_held: dict[Path, int] = {}  # locks of this process: lock file -> depth (re-entrant)


def _temp_name(target: Path, kind: str = _TMP) -> Path:
    return target.parent / f".{target.name}{kind}{os.getpid()}-{secrets.token_hex(4)}"


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink()
    _live.discard(path)


def _failure(exc: OSError, folder: Path, what: str) -> OutputError:
    reason = exc.strerror or str(exc)
    hint = {
        errno.ENOSPC: "free some space or choose another folder",
        errno.EACCES: "choose a folder you can write to",
        errno.EPERM: "choose a folder you can write to",
        errno.EROFS: "the disk is read-only; choose another folder",
    }.get(exc.errno, "choose another folder")
    return OutputError(f"cannot {what} ({reason}); nothing was written there: {hint}", path=folder)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if os.name == "nt":  # os.kill would terminate the process on Windows
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)
        if not handle:
            return ctypes.windll.kernel32.GetLastError() == 5  # access denied: it exists
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def write_bytes_atomic(path: str | os.PathLike, payload: bytes) -> None:
    """Write ``payload`` to a temporary file beside ``path``, then move it into place.

    A failure (full disk, no permission, a kill) never leaves a half-written
    file under the destination name; the temporary is removed (at the next
    run after a kill). Raises :class:`OutputError` naming the folder.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError("the destination folder does not exist; create it first", path=folder)
    clean_stale(folder)
    tmp = _temp_name(path)
    _live.add(tmp)
    try:
        with open(tmp, "xb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _live.discard(tmp)
    except OSError as exc:
        _remove(tmp)
        raise _failure(exc, folder, f"write '{path.name}'") from None
    except BaseException:
        _remove(tmp)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Atomic text write (UTF-8, newlines as given)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def replace_folder(tmp: str | os.PathLike, final: str | os.PathLike, old: str | os.PathLike) -> None:
    """Put the complete folder ``tmp`` at ``final``, never half a folder.

    An existing ``final`` is first renamed to ``old`` (a sibling), then ``tmp`` renamed into
    place and ``old`` removed: two renames. If the second fails, ``old`` is put back and the
    error raised (the caller names it); if even that fails, the earlier folder is kept whole
    as ``<final>.previous-<pid>`` (a name no clean-up removes) and an :class:`OutputError`
    says so. The one folder swap of the output folders and the
    batch's session folders.
    """
    tmp, final, old = Path(tmp), Path(final), Path(old)
    if not final.exists():
        os.replace(tmp, final)
        return
    _live.add(old)
    os.replace(final, old)
    try:
        os.replace(tmp, final)
    except OSError as exc:
        _live.discard(old)  # it holds the earlier results: never removed as a temporary at exit
        try:
            os.replace(old, final)
        except OSError:
            # under a name no stale-file clean-up matches, and said where
            kept = final.with_name(f"{final.name}.previous-{os.getpid()}")
            with contextlib.suppress(OSError):
                os.replace(old, kept)
                old = kept
            raise OutputError(
                f"the new results could not be moved into place ({exc.strerror or exc}) and the earlier "
                f"ones could not be put back: they are kept whole in {old}; move them back by hand",
                path=final,
            ) from None
        raise
    _remove(old)


def clean_stale(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries in ``folder`` left by processes that no longer run; returns them."""
    folder = Path(folder)
    removed = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _STALE.match(p.name)
        pid = int(m.group(2)) if m else _lock_pid(p)
        if pid is not None and not _pid_alive(pid):
            _remove(p)
            removed.append(p)
            log.info("removed %s, left by an interrupted run (pid %s)", p, pid)
    return removed


def _lock_pid(path: Path) -> int | None:
    """The pid of a lock file written on this host (None for anything else)."""
    if not path.name.endswith(_LOCK) or path in _held:
        return None
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return int(info["pid"]) if info.get("host") == socket.gethostname() else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
