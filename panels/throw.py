"""The "Throw at Target" panel: drawing only (the operators are in operators/throw.py)."""

import bpy

from .common import SidebarPanel, job_bar, running_job, wrap


class SYNERGY_PT_throw(SidebarPanel, bpy.types.Panel):
    bl_label = "Throw at Target"
    bl_idname = "SYNERGY_PT_throw"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        t = getattr(context.scene, "synergy_throw", None)
        if t is None:
            return
        layout.prop(t, "target")
        layout.prop(t, "solve_dir")
        if not t.solve_dir:
            layout.label(text="No solve yet: Throw calibrates the character first", icon="INFO")
        job = running_job(context, operator="Throw")
        if job is not None:
            job_bar(layout, job)
        else:
            layout.operator("synergy.throw_at_target", icon="FORCE_FORCE")
        layout.operator("synergy.throw_resimulate", icon="FILE_REFRESH")
        if t.plan:
            layout.label(text=f"Last landing: {100 * t.landing_error_m:.1f} cm from the target")
        if t.message:
            box = layout.box()
            for line in wrap(t.message, 47):
                box.label(text=line)


CLASSES = (SYNERGY_PT_throw,)
