"""Panels of the "Synergy" tab in the 3D Viewport sidebar: drawing only.

The panels import nothing of the solver and read no files: they show the
scene properties and what the operators stored.
"""

import bpy

from . import main, throw

CLASSES: tuple = main.CLASSES + throw.CLASSES


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
