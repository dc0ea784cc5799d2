"""The Synergy tab: Recording, Synergies, Character, Solve, Results."""

from __future__ import annotations

import bpy

from .common import (
    SidebarPanel,
    job_bar,
    op,
    prop_column,
    prop_row,
    running_job,
    stored_array,
    stored_meta,
    wrap,
)


class SYNERGY_UL_channels(bpy.types.UIList):
    """EMG channel -> model muscle (a picker of the model's muscles)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "use", text="")
        row.label(text=item.name)  # the file's label
        # the muscle it records: pick a model muscle, or type any name (W's row takes it)
        row.prop_search(item, "muscle", data, "muscle_names", text="", icon="FORCE_MAGNETIC")


class SYNERGY_UL_dofs(bpy.types.UIList):
    """Model DoF <- armature bone (a picker of the armature's bones)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "use", text="")
        row.label(text=item.name)
        arm = context.scene.synergy.armature
        if arm is not None and arm.type == "ARMATURE":
            row.prop_search(item, "bone", arm.data, "bones", text="", icon="BONE_DATA")
        else:
            row.prop(item, "bone", text="")


class SYNERGY_UL_windows(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False)
        row.prop(item, "start_s", text="")
        row.prop(item, "stop_s", text="")


class SYNERGY_UL_muscles(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.label(text=item.name)
        row.prop(item, "max_isometric_force", text="")
        sub = row.row()
        sub.enabled = False
        sub.label(text=f"{item.max_isometric_force_opt:.0f} N" if item.optimised else "-")


def _r2_text(value: float) -> str:
    return "-" if value != value else f"{value:.3f}"  # NaN: no value


class SYNERGY_UL_r2(bpy.types.UIList):
    """One row per DoF and stage: r^2, the paper's, the validation throws' median."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.label(text=item.name)
        row.label(text=item.stage)
        row.label(text=_r2_text(item.r2))
        row.label(text=f"{item.paper_r2:.2f}" if item.paper_r2 >= 0 else "-")
        row.label(
            text=f"{_r2_text(item.validation_median)} ({item.n_validation})" if item.n_validation else "-"
        )


class SYNERGY_PT_main(SidebarPanel, bpy.types.Panel):
    bl_label = "Synergy Control"
    bl_idname = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        job = running_job(context)
        if job is not None:
            job_bar(layout, job)
        else:
            layout.label(text="Recording > Synergies > Character > Solve > Results")
        # the generated throwing sample bundled with the extension: something to solve at once
        op(layout, "synergy.load_sample", text="Load Sample", icon="PACKAGE")
        state = getattr(context.window_manager, "synergy_job", None)
        if state is not None and state.message:
            box = layout.box()
            for k, line in enumerate(wrap(state.message, 48)):
                box.label(text=line, icon="ERROR" if k == 0 else "BLANK1")


class SYNERGY_PT_recording(SidebarPanel, bpy.types.Panel):
    bl_label = "Recording"
    bl_idname = "SYNERGY_PT_recording"
    bl_parent_id = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        row = layout.row(align=True)
        row.operator("synergy.import_motion", icon="ARMATURE_DATA")
        op(row, "synergy.import_markers", text="Markers (C3D)", icon="EMPTY_DATA")
        # the rule of the markers' hip joint centres, in the import's report and the solve's IK
        layout.prop(s, "hip_joint_centre")
        layout.operator("synergy.import_emg", icon="IMPORT")
        meta = stored_meta(context.scene, "recording")
        if meta:
            box = layout.box()
            box.label(
                text=f"{len(meta['channels'])} channels, {meta['rate_hz']:g} Hz, "
                f"{meta['n_samples'] / meta['rate_hz']:.2f} s"
            )
            box.label(text=bpy.path.basename(meta["source"]))
        layout.label(text="EMG channel -> muscle")
        layout.template_list("SYNERGY_UL_channels", "", s, "channels", s, "channel_index", rows=4)
        if len(s.dofs):
            layout.label(text="Model DoF <- bone")
            layout.template_list("SYNERGY_UL_dofs", "", s, "dofs", s, "dof_index", rows=3)
            row = layout.row(align=True)
            op(row, "synergy.bone_map_save", text="Save Map", icon="PRESET_NEW")
            op(row, "synergy.bone_map_load", text="Load Map", icon="PRESET")
        layout.label(text="Trial windows (s)")
        row = layout.row()
        row.template_list("SYNERGY_UL_windows", "", s, "windows", s, "window_index", rows=2)
        col = row.column(align=True)
        col.operator("synergy.window_add", text="", icon="ADD")
        col.operator("synergy.window_remove", text="", icon="REMOVE")
        if meta and meta.get("events"):
            row = layout.row(align=True)
            row.prop(s, "event_start", text="")
            row.prop(s, "event_end", text="")
            row.operator("synergy.windows_from_events", text="", icon="MARKER_HLT")
        layout.prop(s, "replay_window")


class SYNERGY_PT_processing(SidebarPanel, bpy.types.Panel):
    bl_label = "EMG Processing"
    bl_parent_id = "SYNERGY_PT_recording"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        prop_column(
            self.layout, context.scene.synergy, "band_low_hz", "band_high_hz", "lowpass_hz", "resample_hz"
        )


class SYNERGY_PT_synergies(SidebarPanel, bpy.types.Panel):
    bl_label = "Synergies"
    bl_parent_id = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        prop_row(layout, s, "n_synergies", "vaf_threshold")
        prop_row(layout, s, "restarts", "seed")
        layout.operator("synergy.extract", icon="PLAY")
        meta = stored_meta(context.scene, "synergies")
        if not meta:
            layout.label(text="No synergies yet")
            return
        curve = stored_array(context.scene, "synergies", "vaf_curve")
        box = layout.box()
        box.label(text=f"N = {meta['n']}, VAF {100 * meta['vaf']:.1f} %")
        col = box.column(align=True)
        for i, v in enumerate(curve):
            split = col.split(factor=0.15)
            split.label(text=f"N={i + 1}")
            split.progress(factor=max(0.0, min(1.0, v)), text=f"{100 * v:.1f} %")
        image = bpy.data.images.get("Synergies")
        if image is not None:
            box.template_icon(icon_value=layout.icon(image), scale=8.0)
        if bpy.data.objects.get("Synergies") is not None:
            # the keyed properties of the Empty: c1..cN (and a:<muscle> once applied)
            box.label(text="Curves: Graph Editor, Empty 'Synergies' (c1..cN, a:muscle)", icon="GRAPH")


def _is_rigify(obj) -> bool:
    from ..operators.retarget import is_rigify

    return is_rigify(obj)


class SYNERGY_PT_character(SidebarPanel, bpy.types.Panel):
    bl_label = "Character"
    bl_idname = "SYNERGY_PT_character"
    bl_parent_id = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        layout.prop(s, "armature")
        layout.prop(s, "rigify_rig", icon="OUTLINER_OB_ARMATURE")
        if s.rigify_rig is not None and not _is_rigify(s.rigify_rig):
            layout.label(text="Not a Rigify rig of the built-in armature", icon="ERROR")
        layout.prop(s, "body_mesh")
        prop_row(layout, s, "height_m", "mass_kg")
        op(layout, "synergy.build_character", text="Build Full-Body Character", icon="OUTLINER_OB_ARMATURE")


class SYNERGY_PT_muscles(SidebarPanel, bpy.types.Panel):
    bl_label = "Muscle Parameters"
    bl_parent_id = "SYNERGY_PT_character"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        if not len(s.muscles):
            layout.label(text="Build the character or run a solve first")
            return
        layout.label(text="Muscle: F max initial / optimised")
        layout.template_list("SYNERGY_UL_muscles", "", s, "muscles", s, "muscle_index", rows=4)
        if 0 <= s.muscle_index < len(s.muscles):
            m = s.muscles[s.muscle_index]
            col = prop_column(layout, m, "max_isometric_force", "optimal_fiber_length", "tendon_slack_length")
            if m.optimised:
                col.label(
                    text=f"Optimised: F max {m.max_isometric_force_opt:.1f} N, "
                    f"L opt {m.optimal_fiber_length_opt:.4f} m"
                )


class SYNERGY_PT_solve(SidebarPanel, bpy.types.Panel):
    bl_label = "Solve"
    bl_idname = "SYNERGY_PT_solve"
    bl_parent_id = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        layout.prop(s, "config_path")
        prop_column(layout, s, "stage_raw", "stage_parameters", "stage_coefficients")
        job = running_job(context)
        if job is not None:
            job_bar(layout, job, text="Cancel")
        else:
            op(layout, "synergy.solve", text="Run", icon="PLAY")


class SYNERGY_PT_solver_settings(SidebarPanel, bpy.types.Panel):
    bl_label = "Optimiser Settings"
    bl_parent_id = "SYNERGY_PT_solve"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        if s.config_path:
            layout.label(text="From the config file")
            return
        prop_column(layout, s, "parameter_evaluations", "coefficient_iterations")


class SYNERGY_PT_results(SidebarPanel, bpy.types.Panel):
    bl_label = "Results"
    bl_idname = "SYNERGY_PT_results"
    bl_parent_id = "SYNERGY_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.synergy
        meta = stored_meta(context.scene, "results")
        if meta:
            layout.label(text="r^2: DoF, stage, ours, paper, validation median (throws)")
            layout.template_list("SYNERGY_UL_r2", "", s, "r2", s, "r2_index", rows=4)
        else:
            layout.label(text="No results yet")
        row = layout.row(align=True)
        row.prop(s, "result_stage", text="Stage")
        row.prop(s, "bake_rate", text="")
        op(layout, "synergy.apply_result", text="Apply to Armature", icon="ARMATURE_DATA")
        if s.rigify_rig is not None:
            layout.label(text=f"and baked onto '{s.rigify_rig.name}'", icon="OUTLINER_OB_ARMATURE")
        row = layout.row(align=True)
        row.prop(s, "show_activation")
        row.prop(s, "colormap", text="")
        layout.prop(s, "body_opacity", slider=True)
        legend = bpy.data.images.get("SynergyLegend")
        if legend is not None and s.show_activation:
            split = layout.split(factor=0.1)
            split.label(text="0")
            split.template_icon(icon_value=layout.icon(legend), scale=1.0)
            layout.label(text="activation 0 (left) to 1 (right)")


class SYNERGY_PT_export(SidebarPanel, bpy.types.Panel):
    bl_label = "Export"
    bl_parent_id = "SYNERGY_PT_results"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        col = self.layout.column(align=True)
        op(col, "synergy.export_results", text="Export MJCF / CSV / .sto", icon="EXPORT")
        op(col, "synergy.export_config", text="Export Config (TOML)", icon="TEXT")


CLASSES = (
    SYNERGY_UL_channels,
    SYNERGY_UL_dofs,
    SYNERGY_UL_windows,
    SYNERGY_UL_muscles,
    SYNERGY_UL_r2,
    SYNERGY_PT_main,
    SYNERGY_PT_recording,
    SYNERGY_PT_processing,
    SYNERGY_PT_synergies,
    SYNERGY_PT_character,
    SYNERGY_PT_muscles,
    SYNERGY_PT_solve,
    SYNERGY_PT_solver_settings,
    SYNERGY_PT_results,
    SYNERGY_PT_export,
)
