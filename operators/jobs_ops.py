"""The Cancel button of the running job (Esc does the same)."""

from __future__ import annotations

import bpy

from . import jobs
from .safety import job_running, require


class SYNERGY_OT_cancel_job(bpy.types.Operator):
    """Stop the running solver job; the scene stays as it was"""

    bl_idname = "synergy.cancel_job"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return require(cls, job_running(), "nothing is running")

    def execute(self, context):
        if not jobs.cancel_active():
            self.report({"INFO"}, "nothing is running")
            return {"CANCELLED"}
        self.report({"INFO"}, "cancelling: the job stops at its next step")
        return {"FINISHED"}


CLASSES = (SYNERGY_OT_cancel_job,)
