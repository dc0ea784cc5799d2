"""Process-wide output care (part of :mod:`synergy_addon.outputs`): cleanup at exit and on SIGTERM, MuJoCo's log.

* :func:`install_signal_handlers`: SIGTERM (and SIGHUP) unwind the run, so every
  :class:`~synergy_addon.outputs.OutputFolder` removes its temporary, and at exit
  the temporaries and locks this process still holds are removed.
* :func:`route_mujoco_log` sends MuJoCo's warnings to :mod:`logging` and
  :data:`mujoco_messages` instead of a ``MUJOCO_LOG.TXT`` in the working directory.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import logging
import signal

from .errors import Terminated
from .outputs_files import _held, _live, _remove


def _cleanup_all() -> None:
    for p in sorted(_live, key=lambda q: len(str(q)), reverse=True):
        _remove(p)
    _held.clear()


def _on_sigterm(signum, frame) -> None:
    # unwinding runs every OutputFolder's cleanup; atexit removes anything left
    raise Terminated(f"stopped by signal {signum}")


def install_signal_handlers() -> None:
    """SIGTERM (and SIGHUP) remove this process's temporaries and locks before it exits (main thread only)."""
    atexit.register(_cleanup_all)
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            with contextlib.suppress(ValueError, OSError):  # not the main thread
                signal.signal(sig, _on_sigterm)


mujoco_messages: collections.deque[str] = collections.deque(maxlen=1000)  # the newest, for a front end


def route_mujoco_log() -> None:
    """MuJoCo's warnings (unstable simulation...) go to logging and :data:`mujoco_messages`.

    Without this, MuJoCo appends them to ``MUJOCO_LOG.TXT`` in the working directory.
    """
    try:
        import mujoco
    except ImportError:
        return

    def warn(message: str) -> None:
        mujoco_messages.append(str(message))
        logging.getLogger("synergy_addon.mujoco").warning("MuJoCo: %s", message)

    mujoco.set_mju_user_warning(warn)
