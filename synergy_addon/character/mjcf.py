"""The MuJoCo model of the character, built as a ``mujoco.MjSpec`` from the skeleton and the muscle table.

Model layout (names are the skeleton's):

* one body per segment, one joint per DoF (``slide`` for translations,
  ``hinge`` for rotations, applied in the skeleton's order), explicit
  inertials from the Dumas BSIP, capsules for display only (no contacts:
  the contact flag is off, the character is driven, not standing);
* one fixed tendon per muscle, with coefficient ``-r`` on its DoF, so the
  tendon length is ``-r q`` and its velocity ``-r qdot`` (eqs 12, 13 up to a
  constant folded into the length range);
* the muscle-driven joints carry the passive ``damping``, ``stiffness`` and
  ``springref`` of :class:`~.muscles.JointPassive` (zero for the literature
  character; stage 2 calibrates them);
* one actuator per muscle, named like the muscle, MuJoCo's muscle gain and
  bias with ``dyntype="none"``: the control *is* the activation a(t). Its
  ``lengthrange`` is set explicitly so that MuJoCo's normalised length
  equals l_m / l_o of eq. 12 exactly (:func:`muscle_length_range`);
* one drive actuator per other DoF, ``drive_<dof>``: force = ctrl - kp q - kv
  qdot, with ctrl = tau_ff + kp q_d + kv qdot_d set by :mod:`.simulate`.
  Muscle-driven joints are limited to their range, driven ones are not.

The spec (:func:`build_spec`) is the model. Its MJCF text
(:func:`spec_to_mjcf`) writes every number in full precision and compiles to
the same ``MjModel`` (every array equal; tests/test_mjcf.py checks it against
the golden models in tests/golden/); ``MjSpec.to_xml()`` rounds to 6 digits.

Public API:

* :func:`build_spec(skeleton, muscles=None, *, timestep=0.001, drive_gains=None) -> mujoco.MjSpec`
* :func:`build_mjcf(skeleton, muscles=None, *, timestep=0.001, drive_gains=None) -> str`,
  :func:`spec_to_mjcf(spec) -> str`
* :func:`build_model(...) -> (mujoco.MjModel, str)`, :func:`compile_model(xml)`, :func:`compile_spec(spec)`
* :func:`write_mjcf(path, skeleton, muscles=None, ...)` (atomic write)
* :func:`muscle_length_range(muscle)` and :func:`apply_muscle_parameters(model, muscles)`
  (in-place parameter change between runs, no recompilation)
* :func:`actuator_names(skeleton, muscles)`, :func:`driven_dofs(skeleton, muscles)`,
  :func:`default_drive_gains(skeleton, muscles, frequency)`
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from ..errors import InputError, SolverError
from .muscles import Muscle, MuscleSet
from .skeleton import Skeleton

# The muscle normalised-length range written into gainprm (MuJoCo only uses it
# to map the tendon length to l~; the length range below is derived from it).
NORM_RANGE = (0.5, 1.6)
DEFAULT_DRIVE_FREQUENCY = 1000.0  # rad/s, natural frequency of the drive PD loops
GEOM_RGBA = (0.8, 0.7, 0.6, 1.0)
MIN_INERTIA = 1e-8  # kg m^2, floor of each principal moment (MuJoCo refuses zero)
MODEL_NAME = "synergy_character"


def driven_dofs(skeleton: Skeleton, muscles: MuscleSet | None) -> list[str]:
    """DoF driven by the recording (all but the muscle-driven ones), skeleton order."""
    muscle_dofs = set(muscles.dofs) if muscles is not None else set()
    return [d for d in skeleton.dof_names if d not in muscle_dofs]


def actuator_names(skeleton: Skeleton, muscles: MuscleSet | None) -> list[str]:
    """Actuators in model order: the muscles, then ``drive_<dof>`` for each driven DoF."""
    names = list(muscles.names) if muscles is not None else []
    return names + [f"drive_{d}" for d in driven_dofs(skeleton, muscles)]


def muscle_length_range(muscle: Muscle) -> tuple[float, float]:
    """Actuator length range (m) that makes MuJoCo's l~ equal eq. 12's l_m / l_o.

    MuJoCo normalises ``l~ = range0 + (L - lr0) / L0`` with ``L0 = (lr1 - lr0) /
    (range1 - range0)``; the tendon length is ``L = -r q``, and eq. 12 gives
    ``l_m = l_mr + r qr + L``. Choosing ``L0 = l_o`` and ``lr0 = range0 l_o -
    l_mr - r qr`` makes both agree for every q.
    """
    lo = muscle.optimal_fiber_length
    lr0 = NORM_RANGE[0] * lo - muscle.rest_length - muscle.moment_arm * muscle.rest_angle
    return lr0, lr0 + lo * (NORM_RANGE[1] - NORM_RANGE[0])


def _muscle_prm(muscles: MuscleSet, m: Muscle) -> list[float]:
    """gainprm (= biasprm) of a muscle actuator: l~ range, F_o, scale, lmin, lmax, vmax, fpmax, fvmax."""
    curves = [muscles.lmin, muscles.lmax, muscles.vmax, muscles.fpmax, muscles.fvmax]
    return [*NORM_RANGE, m.max_isometric_force, 1.0, *curves]


def _check(skeleton: Skeleton, muscles: MuscleSet | None) -> None:
    if muscles is None:
        return
    for m in muscles.muscles:
        if m.dof not in skeleton.dof_names:
            raise InputError(
                f"muscle '{m.name}' acts on '{m.dof}', which the skeleton lacks; map it to one of {', '.join(skeleton.dof_names[6:])}",
                field=f"muscles.{m.name}",
            )
        if skeleton.dof(m.dof).type != "rotation":
            raise InputError(
                f"muscle '{m.name}' must act on a rotational DoF, not '{m.dof}'", field=f"muscles.{m.name}"
            )
        if not (m.max_isometric_force > 0 and m.optimal_fiber_length > 0 and m.rest_length > 0):
            raise InputError(
                f"muscle '{m.name}' needs positive max_isometric_force, optimal_fiber_length and rest_length",
                field=f"muscles.{m.name}",
            )


def _set_options(spec, timestep: float, model_name: str) -> None:
    """Compiler (radians, explicit inertials and limits, no length-range pass), options, geom default."""
    import mujoco

    spec.modelname = model_name
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.autolimits = False
    spec.compiler.LRopt.mode = mujoco.mjtLRMode.mjLRMODE_NONE
    spec.option.timestep = float(timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    geom = spec.default.geom
    geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    geom.contype, geom.conaffinity, geom.group = 0, 0, 1
    geom.rgba = list(GEOM_RGBA)


def _add_joint(body, dof, passive) -> None:
    """One joint per DoF; ``passive`` (a JointPassive) only on muscle-driven ones, which are limited."""
    import mujoco

    kind = mujoco.mjtJoint.mjJNT_SLIDE if dof.type == "translation" else mujoco.mjtJoint.mjJNT_HINGE
    joint = body.add_joint(name=dof.name, type=kind, axis=[float(a) for a in dof.axis])
    joint.range = [float(r) for r in dof.range_rad]
    joint.limited = (
        mujoco.mjtLimited.mjLIMITED_TRUE if passive is not None else mujoco.mjtLimited.mjLIMITED_FALSE
    )
    joint.armature = 0.0
    if passive is not None:
        joint.damping[0] = passive.damping
        joint.stiffness[0] = passive.stiffness
        joint.springref = passive.spring_angle


def _add_segment(parent, seg, dof_by_name, muscles: MuscleSet | None) -> object:
    """The segment's body in ``parent``: inertial, joints, display capsule. Returns the body."""
    body = parent.add_body(name=seg.name, pos=[float(p) for p in seg.offset])
    if seg.mass > 0:
        body.explicitinertial = True
        body.ipos = [float(c) for c in seg.com]
        body.mass = float(seg.mass)
        body.inertia = [max(float(i), MIN_INERTIA) for i in seg.inertia]
    muscle_dofs = set(muscles.dofs) if muscles is not None else set()
    for name in seg.dofs:
        _add_joint(body, dof_by_name[name], muscles.joint(name) if name in muscle_dofs else None)
    tip = np.asarray(seg.tip, dtype=float)
    if np.linalg.norm(tip) > 1e-6:
        radius = 0.02 if seg.mass > 1.0 else 0.012
        body.add_geom(
            name=seg.name + "_geom", fromto=[0.0, 0.0, 0.0, *tip.tolist()], size=[radius, 0.0, 0.0], mass=0.0
        )
    return body


def _add_bodies(spec, skeleton: Skeleton, muscles: MuscleSet | None) -> None:
    """The segments, parents before children, in the skeleton's order under each parent."""
    children: dict[str | None, list] = {}
    for seg in skeleton.segments:
        children.setdefault(seg.parent, []).append(seg)
    dof_by_name = {d.name: d for d in skeleton.dofs}
    stack = [(spec.worldbody, seg) for seg in reversed(children.get(None, []))]
    while stack:
        parent, seg = stack.pop()
        body = _add_segment(parent, seg, dof_by_name, muscles)
        stack.extend((body, child) for child in reversed(children.get(seg.name, [])))


def _add_muscles(spec, muscles: MuscleSet) -> None:
    """A fixed tendon ``<muscle>_tendon`` (coefficient -r on the DoF) and a muscle actuator per muscle."""
    import mujoco

    for m in muscles.muscles:
        tendon = spec.add_tendon(name=m.name + "_tendon")
        tendon.wrap_joint(m.dof, -float(m.moment_arm))
    for m in muscles.muscles:
        prm = [float(p) for p in _muscle_prm(muscles, m)] + [0.0]
        spec.add_actuator(
            name=m.name,
            target=m.name + "_tendon",
            trntype=mujoco.mjtTrn.mjTRN_TENDON,
            dyntype=mujoco.mjtDyn.mjDYN_NONE,
            gaintype=mujoco.mjtGain.mjGAIN_MUSCLE,
            biastype=mujoco.mjtBias.mjBIAS_MUSCLE,
            gainprm=prm,
            biasprm=prm,
            lengthrange=[float(v) for v in muscle_length_range(m)],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[0.0, 1.0],
        )


def _add_drives(spec, skeleton: Skeleton, muscles: MuscleSet | None, drive_gains: dict) -> None:
    """``drive_<dof>`` on each driven DoF: force = ctrl - kp q - kv qdot."""
    import mujoco

    for dof in driven_dofs(skeleton, muscles):
        kp, kv = drive_gains.get(dof, (0.0, 0.0))
        spec.add_actuator(
            name="drive_" + dof,
            target=dof,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[1.0] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0.0, -float(kp), -float(kv)] + [0.0] * 7,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )


# ---- MJCF text of the spec ------------------------------------------------------------
# MjSpec.to_xml() (MuJoCo 4.0) writes numbers with 6 significant digits, so its
# file compiles to a model that differs from the spec's by up to 1e-6 relative.
# The writer below serialises the elements build_spec makes, each number in its
# shortest round-trip form: the text compiles to exactly spec.compile().


# spec elements the writer does not write (spec_to_mjcf refuses a spec holding any)
_NOT_WRITTEN = "equalities sensors sites cameras lights pairs excludes keys meshes materials textures".split()
_NOT_WRITTEN += "hfields flexes skins numerics texts tuples".split()
_JOINT_FIELDS = "name type pos axis range limited armature springref"


def _text(value) -> str:
    """MJCF text of a spec field: numbers, bool, int, enum keyword (``mjJNT_HINGE`` -> ``hinge``), name."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, np.ndarray):
        if value.dtype == np.float32:  # rgba: the shortest text of each float32
            return " ".join(str(v) for v in value)
        return " ".join(map(repr, value.astype(float).tolist()))
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, str):
        return escape(value, {'"': "&quot;"})
    return value.name.split("_", 1)[1].lower()


def _tag(pad: str, name: str, obj=None, fields: str = "", close: bool = True, **more) -> str:
    """``<name field="..." .../>`` from the fields of ``obj`` named in ``fields``, then ``more``."""
    attrs = {f: getattr(obj, f) for f in fields.split()} | more
    text = " ".join(f'{k}="{_text(v)}"' for k, v in attrs.items())
    return f"{pad}<{name} {text}{'/' if close else ''}>"


def _xml_header(spec) -> list[str]:
    import mujoco

    c, o = spec.compiler, spec.option
    angle = "degree" if c.degree else "radian"
    inertia = mujoco.mjtInertiaFromGeom(c.inertiafromgeom)
    contact = "disable" if o.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT else "enable"
    return [
        f"<mujoco model={quoteattr(spec.modelname)}>",
        _tag("  ", "compiler", c, "autolimits", False, angle=angle, inertiafromgeom=inertia),
        _tag("    ", "lengthrange", mode=mujoco.mjtLRMode(c.LRopt.mode)),
        "  </compiler>",
        _tag("  ", "option", o, "timestep gravity", False, integrator=mujoco.mjtIntegrator(o.integrator)),
        f'    <flag contact="{contact}"/>',
        "  </option>",
        "  <default>",  # the class later geoms (the thrown ball's) inherit
        _tag("    ", "geom", spec.default.geom, "type contype conaffinity group rgba"),
        "  </default>",
    ]


def _xml_body(body, lines: list[str], depth: int) -> None:
    pad = "  " * depth
    lines.append(_tag(pad, "body", body, "name pos quat", close=False))
    if body.explicitinertial:
        inertial = {"pos": body.ipos, "quat": body.iquat, "diaginertia": body.inertia}
        lines.append(_tag(pad + "  ", "inertial", body, "mass", **inertial))
    for j in body.joints:
        passive = {"damping": j.damping[0], "stiffness": j.stiffness[0]}
        lines.append(_tag(pad + "  ", "joint", j, _JOINT_FIELDS, **passive))
    for g in body.geoms:
        fromto = not np.isnan(g.fromto[0])
        shape = (
            {"fromto": g.fromto, "size": g.size[0]}
            if fromto
            else {"pos": g.pos, "quat": g.quat, "size": g.size}
        )
        lines.append(_tag(pad + "  ", "geom", g, "name type mass contype conaffinity group rgba", **shape))
    for child in body.bodies:
        _xml_body(child, lines, depth + 1)
    lines.append(f"{pad}</body>")


def _xml_tendons(spec) -> list[str]:
    import mujoco

    lines = ["  <tendon>"]
    for t in spec.tendons:
        lines.append(_tag("    ", "fixed", t, "name", close=False))
        for w in (t.path[k] for k in range(len(t.path))):  # indexing: iterating raises at the end
            if w.type != mujoco.mjtWrap.mjWRAP_JOINT:
                raise SolverError(f"tendon '{t.name}': only fixed (joint) tendons can be written")
            lines.append(_tag("      ", "joint", w, "coef", joint=w.target.name))
        lines.append("    </fixed>")
    return lines + ["  </tendon>"] if len(lines) > 1 else []


def _xml_actuators(spec) -> list[str]:
    import mujoco

    fields = "name dyntype gaintype biastype gainprm biasprm lengthrange ctrllimited ctrlrange"
    lines = ["  <actuator>"]
    for a in spec.actuators:
        target = {mujoco.mjtTrn.mjTRN_JOINT: "joint", mujoco.mjtTrn.mjTRN_TENDON: "tendon"}[a.trntype]
        lines.append(_tag("    ", "general", a, fields, **{target: a.target}))
    return lines + ["  </actuator>"]


def spec_to_mjcf(spec) -> str:
    """The MJCF text of a spec from :func:`build_spec`, compiling to exactly ``spec.compile()``.

    Unlike ``MjSpec.to_xml()`` it writes every number in full (shortest
    round-trip) precision; it knows the elements :func:`build_spec` makes
    (bodies, inertials, joints, geoms, fixed tendons, general actuators) and
    refuses a spec with elements it would leave out.
    """
    extra = [kind for kind in _NOT_WRITTEN if len(getattr(spec, kind))]
    if extra:
        raise SolverError(f"the MJCF writer cannot write the spec's {', '.join(extra)}; use MjSpec.to_xml()")
    lines = _xml_header(spec) + ["  <worldbody>"]
    for body in spec.worldbody.bodies:
        _xml_body(body, lines, 2)
    lines.append("  </worldbody>")
    lines += _xml_tendons(spec) + _xml_actuators(spec) + ["</mujoco>"]
    return "\n".join(lines) + "\n"


def build_spec(
    skeleton: Skeleton,
    muscles: MuscleSet | None = None,
    *,
    timestep: float = 0.001,
    drive_gains: dict[str, tuple[float, float]] | None = None,
    model_name: str = MODEL_NAME,
):
    """The character as a ``mujoco.MjSpec`` (not compiled; :func:`compile_spec` compiles it).

    Args:
        skeleton: segments and DoF.
        muscles: musculotendon units (None: skeleton only, every DoF driven).
        timestep: integration step, seconds.
        drive_gains: DoF -> (kp [N m/rad or N/m], kv [N m s/rad or N s/m]) of
            the drive actuators; missing DoF get kp = kv = 0 (pure feed-forward).
        model_name: the model's name.
    """
    import mujoco

    _check(skeleton, muscles)
    spec = mujoco.MjSpec()
    _set_options(spec, timestep, model_name)
    _add_bodies(spec, skeleton, muscles)
    if muscles is not None:
        _add_muscles(spec, muscles)
    _add_drives(spec, skeleton, muscles, drive_gains or {})
    return spec


def build_mjcf(
    skeleton: Skeleton,
    muscles: MuscleSet | None = None,
    *,
    timestep: float = 0.001,
    drive_gains: dict[str, tuple[float, float]] | None = None,
    model_name: str = MODEL_NAME,
) -> str:
    """The MJCF text of the character: :func:`spec_to_mjcf` of :func:`build_spec` (arguments as there)."""
    spec = build_spec(skeleton, muscles, timestep=timestep, drive_gains=drive_gains, model_name=model_name)
    return spec_to_mjcf(spec)


def compile_spec(spec):
    """Compile a spec into a ``mujoco.MjModel`` (errors become :class:`SolverError`)."""
    try:
        return spec.compile()
    except ValueError as exc:
        raise SolverError(f"MuJoCo could not compile the character model: {exc}") from None


def compile_model(xml: str):
    """Compile MJCF text into a ``mujoco.MjModel`` (errors become :class:`SolverError`)."""
    import mujoco

    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise SolverError(f"MuJoCo could not compile the character model: {exc}") from None


def default_drive_gains(
    skeleton: Skeleton, muscles: MuscleSet | None, frequency: float = DEFAULT_DRIVE_FREQUENCY
) -> dict[str, tuple[float, float]]:
    """Critically damped PD gains per driven DoF from the mass-matrix diagonal at rest.

    kp = M_ii w^2, kv = 2 M_ii w, with w = ``frequency`` rad/s.
    """
    import mujoco

    model = compile_spec(build_spec(skeleton, muscles))
    data = mujoco.MjData(model)
    data.qpos[:] = skeleton.standing_pose()
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    diag = np.diag(full)
    gains = {}
    for dof in driven_dofs(skeleton, muscles):
        m = float(diag[model.joint(dof).dofadr[0]])
        gains[dof] = (m * frequency**2, 2.0 * m * frequency)
    return gains


def build_model(
    skeleton: Skeleton,
    muscles: MuscleSet | None = None,
    *,
    timestep: float = 0.001,
    drive_frequency: float = DEFAULT_DRIVE_FREQUENCY,
):
    """Compile the character with its drive gains; returns ``(MjModel, xml)``."""
    gains = default_drive_gains(skeleton, muscles, drive_frequency)
    spec = build_spec(skeleton, muscles, timestep=timestep, drive_gains=gains)
    return compile_spec(spec), spec_to_mjcf(spec)


def write_mjcf(
    path: str | os.PathLike,
    skeleton: Skeleton,
    muscles: MuscleSet | None = None,
    *,
    timestep: float = 0.001,
    drive_frequency: float = DEFAULT_DRIVE_FREQUENCY,
) -> Path:
    """Write the model (with its drive gains) as an MJCF file that plain MuJoCo loads."""
    _, xml = build_model(skeleton, muscles, timestep=timestep, drive_frequency=drive_frequency)
    from ..outputs_files import write_text_atomic

    path = Path(path)
    write_text_atomic(path, xml)
    return path


def apply_muscle_parameters(model, muscles: MuscleSet) -> None:
    """Change a compiled model's muscles in place (F_o, l_mr, r, qr, passive joints): no recompilation.

    The muscles must be the ones the model was built with (same names, DoF).
    """
    import mujoco

    for d in muscles.dofs:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, d)
        if jid < 0:
            raise InputError(f"the model has no joint '{d}'; rebuild it with this muscle table")
        p = muscles.joint(d)
        model.dof_damping[model.jnt_dofadr[jid]] = p.damping
        model.jnt_stiffness[jid] = p.stiffness
        model.qpos_spring[model.jnt_qposadr[jid]] = p.spring_angle

    for m in muscles.muscles:
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, m.name)
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, m.name + "_tendon")
        if aid < 0 or tid < 0:
            raise InputError(f"the model has no muscle '{m.name}'; rebuild it with this muscle table")
        prm = _muscle_prm(muscles, m)
        model.actuator_gainprm[aid, :9] = prm
        model.actuator_biasprm[aid, :9] = prm
        model.actuator_lengthrange[aid] = muscle_length_range(m)
        model.wrap_prm[model.tendon_adr[tid]] = -m.moment_arm
