"""The "Throw at Target" panel: drawing only (the operators are in operators/throw.py)."""

import bpy


class SYNERGY_PT_throw(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Synergy"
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
        job = getattr(context.window_manager, "synergy_job", None)
        if job is not None and job.running and job.operator == "Throw":
            row = layout.row(align=True)
            row.progress(factor=job.progress, type="BAR", text=f"{job.stage} {100 * job.progress:.0f} %")
            row.operator("synergy.cancel_job", text="", icon="CANCEL")
        else:
            layout.operator("synergy.throw_at_target", icon="FORCE_FORCE")
        layout.operator("synergy.throw_resimulate", icon="FILE_REFRESH")
        if t.plan:
            layout.label(text=f"Last landing: {100 * t.landing_error_m:.1f} cm from the target")
        if t.message:
            box = layout.box()
            words, line = t.message.split(), ""
            for word in words:
                if line and len(line) + len(word) > 46:
                    box.label(text=line)
                    line = word
                else:
                    line = f"{line} {word}".strip()
            if line:
                box.label(text=line)


CLASSES = (SYNERGY_PT_throw,)
