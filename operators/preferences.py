"""The extension's preferences: the solver's log level, shown on Blender's system console.

Edit > Preferences > Add-ons (Extensions) > Synergy Control > **Log level** sets the level
of the solver's whole logger tree (``synergy_addon``, :mod:`synergy_addon.logs`): *Errors*,
*Warnings* (the default), *Steps* (INFO: the steps of a job and the choices made on the
user's behalf) or *Debug* (optimiser iterations too). Records are written to the system
console (stderr) as ``Synergy INFO: message``, from the main thread and from the jobs'
worker threads alike (``logging`` is thread-safe).

:func:`register` sets the level from the saved preference (the default when the extension
has no entry in the preferences, as when a script imports and registers it directly) and
makes :class:`ConsoleHandler` the tree's only handler; :func:`unregister` puts the tree back
as it found it. Both are safe to repeat: there is never more than one console handler.
"""

from __future__ import annotations

import logging
import sys

import bpy

from ..synergy_addon import logs

# The AddonPreferences' bl_idname is the extension's package: the root of this one
# ("bl_ext.user_default.synergy_control" when installed, "synergy_control" in the tests).
ADDON = __package__.rpartition(".")[0]
DEFAULT = logs.LogLevel.WARNING.value

LEVEL_ITEMS = (
    (logs.LogLevel.ERROR.value, "Errors", "Only errors"),
    (logs.LogLevel.WARNING.value, "Warnings", "Errors and warnings (the default)"),
    (logs.LogLevel.INFO.value, "Steps", "Also the steps of a job and the choices made for you (INFO)"),
    (logs.LogLevel.DEBUG.value, "Debug", "Everything, optimiser iterations included (DEBUG)"),
)


class ConsoleHandler(logging.Handler):
    """Writes ``Synergy <LEVEL>: message`` to ``sys.stderr`` as it is at the time (the system console)."""

    synergy_console = True  # marks the handler across module reloads

    def __init__(self) -> None:
        super().__init__()
        self.setFormatter(logging.Formatter("Synergy %(levelname)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")  # handle() holds the lock: one record at a time
            sys.stderr.flush()
        except Exception:  # a closed console must not break the solver
            self.handleError(record)


_handler = ConsoleHandler()
_saved: tuple | None = None  # the tree's (level, handlers, propagate) before the first apply_level


def _tree() -> logging.Logger:
    return logging.getLogger(logs.ROOT)


def apply_level(level: str) -> int:
    """Set the tree's level to ``level`` (a :class:`~synergy_addon.logs.LogLevel` spelling), the console handler its only one."""
    global _saved
    tree = _tree()
    if _saved is None:
        others = [h for h in tree.handlers if not getattr(h, "synergy_console", False)]
        _saved = (tree.level, others, tree.propagate)
    if _handler in tree.handlers:  # only the level: a running job's note handler stays
        return logs.set_level(level)
    return logs.set_level(level, handler=_handler)


def release() -> None:
    """Take the console handler off the tree and put back its level, handlers and propagation."""
    global _saved
    if _saved is None:
        return
    tree = _tree()
    level, handlers, propagate = _saved
    tree.setLevel(level)
    for h in handlers:  # the saved ones back first, then ours off: no record falls between
        tree.addHandler(h)
    tree.removeHandler(_handler)
    tree.propagate = propagate
    _saved = None


def _level_changed(self, context) -> None:
    apply_level(self.log_level)


class SynergyPreferences(bpy.types.AddonPreferences):
    """Synergy Control's settings in Edit > Preferences > Add-ons"""

    bl_idname = ADDON

    log_level: bpy.props.EnumProperty(
        name="Log level",
        description="How much of the solver's work is written to the system console",
        items=LEVEL_ITEMS,
        default=DEFAULT,
        update=_level_changed,
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "log_level")
        layout.label(text="Records go to the system console (Window > Toggle System Console on Windows).")


def saved_level(context=None) -> str:
    """The saved Log level; the default when the extension has no entry in the preferences."""
    addon = (context or bpy.context).preferences.addons.get(ADDON)
    prefs = getattr(addon, "preferences", None)
    return getattr(prefs, "log_level", DEFAULT) if prefs is not None else DEFAULT


def register() -> None:
    bpy.utils.register_class(SynergyPreferences)
    apply_level(saved_level())


def unregister() -> None:
    release()
    bpy.utils.unregister_class(SynergyPreferences)
