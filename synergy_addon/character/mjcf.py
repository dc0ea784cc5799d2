"""The MuJoCo model (MJCF) generated from the skeleton and the muscle table.

Model layout (names are the skeleton's):

* one body per segment, one joint per DoF (``slide`` for translations,
  ``hinge`` for rotations, applied in the skeleton's order), explicit
  inertials from the Dumas BSIP, capsules for display only (no contacts:
  the contact flag is off, the character is driven, not standing);
* one fixed tendon per muscle, ``<fixed>`` with coefficient ``-r`` on its
  DoF, so the tendon length is ``-r q`` and its velocity ``-r qdot`` (eqs 12,
  13 up to a constant folded into the length range);
* the muscle-driven joints carry the passive ``damping``, ``stiffness`` and
  ``springref`` of :class:`~.muscles.JointPassive` (zero for the literature
  character; stage 2 calibrates them);
* one actuator per muscle, named like the muscle, MuJoCo's muscle gain and
  bias with ``dyntype="none"``: the control *is* the activation a(t). Its
  ``lengthrange`` is written explicitly so that MuJoCo's normalised length
  equals l_m / l_o of eq. 12 exactly (:func:`muscle_length_range`);
* one drive actuator per other DoF, ``drive_<dof>``: force = ctrl - kp q - kv
  qdot, with ctrl = tau_ff + kp q_d + kv qdot_d set by :mod:`.simulate`.
  Muscle-driven joints are limited to their range, driven ones are not.

Public API:

* :func:`build_mjcf(skeleton, muscles=None, *, timestep=0.001, drive_frequency=...) -> str`
* :func:`build_model(...) -> mujoco.MjModel` and :func:`compile_model(xml)`
* :func:`write_mjcf(path, skeleton, muscles=None, ...)` (atomic write)
* :func:`muscle_length_range(muscle)` and :func:`apply_muscle_parameters(model, muscles)`
  (in-place parameter change between runs, no recompilation)
* :func:`actuator_names(skeleton, muscles)`, :func:`driven_dofs(skeleton, muscles)`
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import InputError, SolverError
from .muscles import Muscle, MuscleSet
from .skeleton import Skeleton

# The muscle normalised-length range written into gainprm (MuJoCo only uses it
# to map the tendon length to l~; the length range below is derived from it).
NORM_RANGE = (0.5, 1.6)
DEFAULT_DRIVE_FREQUENCY = 1000.0  # rad/s, natural frequency of the drive PD loops


def _f(x: float) -> str:
    # shortest round-trip text: the file compiles to exactly the in-memory numbers
    return repr(float(x))


def _v(values) -> str:
    return " ".join(_f(v) for v in values)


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
    return [
        NORM_RANGE[0],
        NORM_RANGE[1],
        m.max_isometric_force,
        1.0,
        muscles.lmin,
        muscles.lmax,
        muscles.vmax,
        muscles.fpmax,
        muscles.fvmax,
    ]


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


def build_mjcf(
    skeleton: Skeleton,
    muscles: MuscleSet | None = None,
    *,
    timestep: float = 0.001,
    drive_gains: dict[str, tuple[float, float]] | None = None,
    model_name: str = "synergy_character",
) -> str:
    """The MJCF text of the character.

    Args:
        skeleton: segments and DoF.
        muscles: musculotendon units (None: skeleton only, every DoF driven).
        timestep: integration step, seconds.
        drive_gains: DoF -> (kp [N m/rad or N/m], kv [N m s/rad or N s/m]) of
            the drive actuators; missing DoF get kp = kv = 0 (pure feed-forward).
    """
    _check(skeleton, muscles)
    drive_gains = drive_gains or {}
    muscle_dofs = set(muscles.dofs) if muscles is not None else set()
    children: dict[str | None, list] = {}
    for seg in skeleton.segments:
        children.setdefault(seg.parent, []).append(seg)
    dof_by_name = {d.name: d for d in skeleton.dofs}

    lines = [
        f"<mujoco model={quoteattr(model_name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="false">',
        '    <lengthrange mode="none"/>',
        "  </compiler>",
        f'  <option timestep="{_f(timestep)}" integrator="implicitfast" gravity="0 0 -9.81">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <default>",
        '    <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.8 0.7 0.6 1"/>',
        "  </default>",
        "  <worldbody>",
    ]

    def emit(seg, depth: int) -> None:
        pad = "  " * depth
        lines.append(f'{pad}<body name={quoteattr(seg.name)} pos="{_v(seg.offset)}">')
        if seg.mass > 0:
            inertia = [max(i, 1e-8) for i in seg.inertia]
            lines.append(
                f'{pad}  <inertial pos="{_v(seg.com)}" mass="{_f(seg.mass)}" diaginertia="{_v(inertia)}"/>'
            )
        for name in seg.dofs:
            dof = dof_by_name[name]
            kind = "slide" if dof.type == "translation" else "hinge"
            limited = "true" if name in muscle_dofs else "false"
            passive = muscles.joint(name) if name in muscle_dofs else None
            spring = (
                f'stiffness="{_f(passive.stiffness)}" springref="{_f(passive.spring_angle)}" '
                if passive is not None
                else ""
            )
            lines.append(
                f'{pad}  <joint name={quoteattr(name)} type="{kind}" axis="{_v(dof.axis)}" '
                f'range="{_v(dof.range_rad)}" limited="{limited}" armature="0" '
                f'damping="{_f(passive.damping if passive is not None else 0.0)}" {spring}/>'
            )
        tip = np.asarray(seg.tip)
        if np.linalg.norm(tip) > 1e-6:
            radius = 0.02 if seg.mass > 1.0 else 0.012
            lines.append(
                f'{pad}  <geom name={quoteattr(seg.name + "_geom")} fromto="0 0 0 {_v(tip)}" size="{_f(radius)}" mass="0"/>'
            )
        for child in children.get(seg.name, []):
            emit(child, depth + 1)
        lines.append(f"{pad}</body>")

    for root in children.get(None, []):
        emit(root, 2)
    lines.append("  </worldbody>")

    if muscles is not None:
        lines.append("  <tendon>")
        for m in muscles.muscles:
            lines.append(f"    <fixed name={quoteattr(m.name + '_tendon')}>")
            lines.append(f'      <joint joint={quoteattr(m.dof)} coef="{_f(-m.moment_arm)}"/>')
            lines.append("    </fixed>")
        lines.append("  </tendon>")
    lines.append("  <actuator>")
    if muscles is not None:
        for m in muscles.muscles:
            prm = _v(_muscle_prm(muscles, m))
            lines.append(
                f'    <general name={quoteattr(m.name)} tendon={quoteattr(m.name + "_tendon")} dyntype="none" '
                f'gaintype="muscle" biastype="muscle" gainprm="{prm}" biasprm="{prm}" '
                f'lengthrange="{_v(muscle_length_range(m))}" ctrllimited="true" ctrlrange="0 1"/>'
            )
    for dof in driven_dofs(skeleton, muscles):
        kp, kv = drive_gains.get(dof, (0.0, 0.0))
        lines.append(
            f'    <general name={quoteattr("drive_" + dof)} joint={quoteattr(dof)} gainprm="1" '
            f'biastype="affine" biasprm="0 {_f(-kp)} {_f(-kv)}" ctrllimited="false"/>'
        )
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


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

    model = compile_model(build_mjcf(skeleton, muscles))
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
    xml = build_mjcf(skeleton, muscles, timestep=timestep, drive_gains=gains)
    return compile_model(xml), xml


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
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(xml)
    os.replace(tmp, path)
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
