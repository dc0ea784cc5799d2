"""What every operator shares: ``poll`` with a reason, refusals as report
messages, and a scene left exactly as it was when an operator fails.

:func:`transaction` snapshots what the operators write (new datablocks, the
stored results, the scene's settings, active actions, frame range, markers)
and puts it back when the body raises; :func:`guarded` wraps an operator's
``execute`` in it and turns every failure into one report sentence (the
solver's :class:`~synergy_addon.errors.SynergyError` as it is, anything else
as "unexpected ..." with the traceback on the console). The last refusal is
also kept on the window manager (``synergy_job.message``) so the panel shows
it until the next run. :class:`IdleOperator` gives a scene-changing operator
all of it: the poll with its reasons, undo and the guard.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import traceback

import bpy

from ..synergy_addon.errors import SynergyError

# bpy.data collections an operator may add to
ID_COLLECTIONS = (
    "objects",
    "meshes",
    "armatures",
    "actions",
    "materials",
    "node_groups",
    "images",
    "cameras",
    "lights",
    "collections",
)
STORE = "synergy_store"


def job_running() -> bool:
    from . import jobs

    job = jobs.active_job()
    return job is not None and not job.done


def require(cls, ok: bool, message: str) -> bool:
    """``poll`` helper: False with the reason Blender shows on the greyed button."""
    if not ok:
        cls.poll_message_set(message)
    return bool(ok)


def idle(cls) -> bool:
    """No solver job is running (every scene-changing operator waits for it)."""
    return require(cls, not job_running(), "a solver job is running; wait for it or press Cancel")


def set_message(context, text: str) -> None:
    state = getattr(context.window_manager, "synergy_job", None)
    if state is not None:
        state.message = text


def refuse(op, context, text: str, level: str = "ERROR") -> set[str]:
    """Report ``text`` (status bar, Info editor, panel) and cancel."""
    op.report({level}, text)
    set_message(context, text)
    return {"CANCELLED"}


def error_sentence(exc: BaseException) -> str:
    """What the user reads for a failure: the solver's sentence, or the type and message."""
    if isinstance(exc, SynergyError):
        return str(exc)
    return f"unexpected {type(exc).__name__}: {exc} (please report this with the console output)"


# ----------------------------------------------------------------------------- snapshot


def _rna_snapshot(group) -> dict:
    """Plain values of a PropertyGroup's properties (collections as lists of dicts)."""
    out = {}
    for prop in group.bl_rna.properties:
        key = prop.identifier
        if key == "rna_type" or (prop.is_readonly and prop.type != "COLLECTION"):
            continue
        value = getattr(group, key)
        if prop.type == "COLLECTION":
            out[key] = [_rna_snapshot(item) for item in value]
        elif prop.type == "POINTER":
            out[key] = value  # an ID (Object) or None
        elif getattr(prop, "is_array", False):
            out[key] = list(value)
        else:
            out[key] = value
    return out


def _rna_restore(group, values: dict) -> None:
    for key, value in values.items():
        prop = group.bl_rna.properties[key]
        if prop.type == "COLLECTION":
            coll = getattr(group, key)
            coll.clear()
            for item_values in value:
                _rna_restore(coll.add(), item_values)
            continue
        with contextlib.suppress(TypeError, ValueError, ReferenceError, AttributeError):
            current = getattr(group, key)
            if (list(current) if isinstance(value, list) else current) != value:
                setattr(group, key, value)  # only real changes: updates would fire otherwise


def _store_snapshot(scene):
    root = scene.get(STORE)
    return None if root is None else copy.deepcopy(root.to_dict())


class Snapshot:
    """What an operator may change, taken before it runs (see :func:`transaction`)."""

    def __init__(self, scene) -> None:
        self.scene = scene
        self.ids = {name: {i.as_pointer() for i in getattr(bpy.data, name)} for name in ID_COLLECTIONS}
        self.store = _store_snapshot(scene)
        self.settings = _rna_snapshot(scene.synergy) if hasattr(scene, "synergy") else None
        self.frames = (scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base)
        self.markers = [(m.name, m.frame) for m in scene.timeline_markers]
        self.camera = scene.camera
        self.actions = {
            o.as_pointer(): (o.animation_data.action if o.animation_data else None) for o in bpy.data.objects
        }

    def restore(self) -> None:
        scene = self.scene
        # new datablocks go, objects first (they use the rest)
        for name in ID_COLLECTIONS:
            coll = getattr(bpy.data, name)
            for block in [b for b in coll if b.as_pointer() not in self.ids[name]]:
                with contextlib.suppress(ReferenceError, RuntimeError):
                    coll.remove(block)
        if STORE in scene:
            del scene[STORE]
        if self.store is not None:
            scene[STORE] = self.store
        if self.settings is not None:
            _rna_restore(scene.synergy, self.settings)
        scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base = self.frames
        scene.timeline_markers.clear()
        for name, frame in self.markers:
            scene.timeline_markers.new(name, frame=frame)
        scene.camera = self.camera
        for obj in bpy.data.objects:
            key = obj.as_pointer()
            if key in self.actions and obj.animation_data is not None:
                with contextlib.suppress(RuntimeError, TypeError):
                    obj.animation_data.action = self.actions[key]


@contextlib.contextmanager
def transaction(scene):
    """Run the body; if it raises, put the scene back as it was and re-raise (no scene: no snapshot)."""
    if scene is None:
        yield None
        return
    snap = Snapshot(scene)
    try:
        yield snap
    except BaseException:
        snap.restore()
        raise


def guarded(execute):
    """Wrap an operator's ``execute``: a transaction, and failures as one report sentence."""

    @functools.wraps(execute)
    def wrapper(self, context):
        set_message(context, "")
        try:
            with transaction(context.scene):
                result = execute(self, context)
                if result == {"CANCELLED"}:
                    raise _Refused
            return result
        except _Refused:
            return {"CANCELLED"}
        except Exception as exc:  # every failure is a sentence; the scene is back as it was
            if not isinstance(exc, SynergyError):
                traceback.print_exc()
            return refuse(self, context, error_sentence(exc))

    return wrapper


class IdleOperator:
    """Mixin for an operator that changes the scene and waits for a running job.

    ``class Foo(IdleOperator, bpy.types.Operator)``: registered with undo,
    greyed out (with the reason) while a solver job runs, and its ``run``
    executed :func:`guarded` (in a transaction; a failure is one report
    sentence and leaves the scene as it was). ``requires`` holds the
    operator's own conditions, ``(test(context) -> bool, reason)`` pairs
    checked in order after that one; the first that fails is the reason
    Blender shows on the greyed button.
    """

    bl_options = {"REGISTER", "UNDO"}
    requires: tuple = ()

    @classmethod
    def poll(cls, context):
        return idle(cls) and all(require(cls, test(context), reason) for test, reason in cls.requires)

    @guarded
    def execute(self, context):
        return self.run(context)

    def run(self, context) -> set[str]:  # pragma: no cover - abstract
        """The operator's work (main thread): ``{"FINISHED"}``, or :func:`refuse`'s ``{"CANCELLED"}``."""
        raise NotImplementedError


class _Refused(Exception):
    """An operator returned CANCELLED: roll back whatever it did before refusing."""
