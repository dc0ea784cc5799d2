"""What every panel of the Synergy tab shares: its place in the sidebar, what the
operators stored, operator buttons that grey out, the job's progress bar,
wrapped messages and columns of settings.

Drawing only: nothing here computes or reads a file.
"""

from __future__ import annotations

import json

import bpy

STORE = "synergy_store"


class SidebarPanel:
    """Mixin: a panel of the "Synergy" tab in the 3D Viewport's sidebar."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Synergy"


def stored_meta(scene, key: str) -> dict:
    """Metadata an operator stored (panels only read it)."""
    root = scene.get(STORE)
    if root is None or key not in root:
        return {}
    return json.loads(root[key]["meta"])


def stored_array(scene, key: str, name: str) -> list[float]:
    root = scene.get(STORE)
    if root is None or key not in root or name not in root[key]:
        return []
    n = 1
    for s in root[key][f"{name}.shape"]:
        n *= int(s)
    return list(root[key][name])[:n]


def op(layout, idname: str, **kwargs):
    """An operator button, or a greyed label while the operator is not registered."""
    module, _, name = idname.partition(".")
    if not hasattr(bpy.types, f"{module.upper()}_OT_{name}"):
        row = layout.row()
        row.enabled = False
        row.label(text=kwargs.get("text", idname), icon=kwargs.get("icon", "NONE"))
        return None
    return layout.operator(idname, **kwargs)


def running_job(context, operator: str | None = None):
    """The state of the running solver job (of ``operator`` only, when given), or None."""
    job = getattr(context.window_manager, "synergy_job", None)
    if job is None or not job.running or (operator is not None and job.operator != operator):
        return None
    return job


def job_bar(layout, job, text: str = "") -> None:
    """The job's progress bar with its Cancel button."""
    row = layout.row(align=True)
    row.progress(factor=job.progress, type="BAR", text=f"{job.stage} {100 * job.progress:.0f} %")
    row.operator("synergy.cancel_job", text=text, icon="CANCEL")
    if getattr(job, "note", ""):
        layout.label(text=job.note)


def wrap(text: str, width: int) -> list[str]:
    """Lines of at most ``width`` characters (panels do not wrap labels)."""
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + ([line] if line else [])


def prop_column(layout, data, *names: str):
    """The properties ``names`` of ``data``, one under the other; returns the column."""
    col = layout.column(align=True)
    for name in names:
        col.prop(data, name)
    return col


def prop_row(layout, data, *names: str):
    """The properties ``names`` of ``data`` side by side; returns the row."""
    row = layout.row(align=True)
    for name in names:
        row.prop(data, name)
    return row
