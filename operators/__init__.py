"""Operators: thin bpy wrappers that build a plain settings object, call the
solver and store the result in the scene.

Every module keeps its classes in one ``CLASSES`` tuple; they are gathered
here and registered in order (property groups first: the scene properties
point to them). The extension's preferences (the Log level, ``preferences``)
are registered first and unregistered last, so the solver's log is set up
before anything runs.
"""

import bpy

from . import apply, jobs_ops, preferences, presets, properties, recording, sample, solve, synergies, throw

_MODULES = (properties, jobs_ops, recording, sample, presets, synergies, solve, apply, throw)
CLASSES: tuple = tuple(cls for module in _MODULES for cls in module.CLASSES)
_MENUS = ((bpy.types.TOPBAR_MT_file_import, recording.menu_import),)


def register() -> None:
    preferences.register()
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    for menu, func in _MENUS:
        menu.append(func)


def unregister() -> None:
    jobs_ops.jobs.cancel_active()
    for menu, func in _MENUS:
        menu.remove(func)
    properties.unregister_properties()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    preferences.unregister()
