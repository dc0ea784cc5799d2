"""The character's body as one continuous, smooth, skinned surface (numpy only).

The body is the zero level set of a smooth union of simple shapes placed on
the skeleton in its rest pose: tapered capsules for the limbs, the neck and
the thumbs, ellipsoids for the pelvis, the torso, the head, the palms and
the feet. Each shape's size comes from the segment's length and its
Dumas 2007 radius of gyration about the long axis (a cylinder of radius
``a`` has ``I = m a^2 / 2``), so the body follows the subject's height and
mass. The surface is extracted by surface nets (one vertex per grid cell
that the surface crosses, one quad per crossing grid edge), which gives a
single closed quad mesh with no overlapping parts, then smoothed (Taubin).

Skin weights fall off smoothly with each shape's distance and are summed per
segment (at most four per vertex, normalised); UVs are a cylindrical
projection about the body's vertical axis. Muscle bellies are spindles
along a path (:func:`spindle`). All lengths are metres, in the model frame
(X forward, Y left, Z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the subject the shapes' proportions were drawn for (the paper's: 1.86 m, 72 kg)
REFERENCE_HEIGHT_M, REFERENCE_MASS_KG = 1.86, 72.0


@dataclass
class Shape:
    """One primitive of the body: a tapered capsule (a to b, radii ra, rb) or an ellipsoid.

    For an ellipsoid ``a`` is the centre, ``radii`` the semi-axes along the
    columns of ``axes`` (3x3, orthonormal).
    """

    segment: str
    kind: str
    a: np.ndarray
    b: np.ndarray | None = None
    ra: float = 0.0
    rb: float = 0.0
    radii: np.ndarray | None = None
    axes: np.ndarray | None = None


@dataclass
class BodyMesh:
    """A quad mesh with per-segment skin weights and per-corner UVs (model frame, metres)."""

    vertices: np.ndarray  # (n, 3)
    faces: np.ndarray  # (m, 4) vertex indices, outward-facing
    weights: dict[str, np.ndarray]  # segment -> (n,) weights summing to 1 per vertex
    uv: np.ndarray  # (m, 4, 2)


def _width(seg) -> float:
    """Radius (m) of a cylinder with the segment's mass and long-axis inertia."""
    if seg.mass <= 0:
        return 0.0
    return float(np.sqrt(2.0 * seg.inertia[2] / seg.mass))


def _capsule(segment, a, b, ra, rb) -> Shape:
    return Shape(segment, "capsule", np.asarray(a, float), np.asarray(b, float), float(ra), float(rb))


def _ellipsoid(segment, centre, radii, axes) -> Shape:
    return Shape(segment, "ellipsoid", np.asarray(centre, float), radii=np.asarray(radii, float), axes=axes)


def body_shapes(skeleton, q: np.ndarray) -> list[Shape]:
    """The primitives of the body in pose ``q`` (the armature's rest pose), model frame."""
    from .skeleton import segment_poses

    poses = segment_poses(skeleton, q)
    s = skeleton.height_m / 1.8
    shapes: list[Shape] = []

    def at(seg, local):
        o, R = poses[seg]
        return o + R @ np.asarray(local, float)

    pelvis, torso, head = (skeleton.segment(n) for n in ("pelvis", "torso", "head"))
    R_p, R_t = poses["pelvis"][1], poses["torso"][1]
    shapes.append(
        _ellipsoid(
            "pelvis", at("pelvis", [0.0, 0.0, -0.45 * pelvis.length]), [0.095 * s, 0.15 * s, 0.1 * s], R_p
        )
    )
    shapes.append(
        _ellipsoid("torso", at("torso", [0.0, 0.0, 0.25 * torso.length]), [0.1 * s, 0.135 * s, 0.17 * s], R_t)
    )
    shapes.append(
        _ellipsoid("torso", at("torso", [0.0, 0.0, 0.66 * torso.length]), [0.11 * s, 0.15 * s, 0.19 * s], R_t)
    )
    neck_top = at("head", [0.0, 0.0, 0.3 * head.length])
    shapes.append(_capsule("head", at("head", [0.0, 0.0, -0.02 * s]), neck_top, 0.055 * s, 0.05 * s))
    shapes.append(
        _ellipsoid(
            "head",
            at("head", [0.015 * s, 0.0, 0.62 * head.length]),
            [0.1 * s, 0.078 * s, 0.115 * s],
            poses["head"][1],
        )
    )
    for side, sign in (("r", -1.0), ("l", 1.0)):
        _arm_shapes(shapes, skeleton, poses, side, sign, s, at)
        _leg_shapes(shapes, skeleton, poses, side, s, at)
    # girth follows the mass for the height (Dumas' radii of gyration scale with length only)
    girth = float(
        np.sqrt(skeleton.mass_kg / (REFERENCE_MASS_KG * (skeleton.height_m / REFERENCE_HEIGHT_M) ** 3))
    )
    for sh in shapes:
        sh.ra, sh.rb = sh.ra * girth, sh.rb * girth
        if sh.radii is not None:
            sh.radii = sh.radii * girth
    return shapes


def _arm_shapes(shapes, skeleton, poses, side, sign, s, at) -> None:
    hum, uln, hand = (skeleton.segment(f"{n}_{side}") for n in ("humerus", "ulna", "hand"))
    clav = skeleton.segment(f"clavicle_{side}")
    w_arm, w_fore = _width(hum), _width(skeleton.segment(f"radius_{side}")) * np.sqrt(2.0)
    sc, gh = at(clav.name, [0.0, 0.0, 0.0]), at(clav.name, clav.tip)
    shapes.append(_capsule(clav.name, sc, gh, 0.045 * s, 0.05 * s))
    elbow, wrist = at(hum.name, hum.tip), at(uln.name, uln.tip)
    shapes.append(_capsule(hum.name, gh, elbow, 0.9 * w_arm, 0.65 * w_arm))
    shapes.append(_capsule(uln.name, elbow, wrist, 0.75 * w_fore, 0.5 * w_fore))
    R = poses[hand.name][1]
    palm = at(hand.name, [0.0, 0.0, -0.42 * hand.length])
    shapes.append(_ellipsoid(hand.name, palm, [0.042 * s, 0.014 * s, 0.5 * hand.length], R))
    # the thumb: from the base of the palm, forward and down, away from the body's midline a little
    base = at(hand.name, [0.025 * s, -sign * 0.004 * s, -0.2 * hand.length])
    tip = at(hand.name, [0.05 * s, -sign * 0.012 * s, -0.62 * hand.length])
    shapes.append(_capsule(hand.name, base, tip, 0.012 * s, 0.009 * s))


def _leg_shapes(shapes, skeleton, poses, side, s, at) -> None:
    fem, tib, calc, toes = (skeleton.segment(f"{n}_{side}") for n in ("femur", "tibia", "calcn", "toes"))
    w_thigh, w_leg = _width(fem), _width(tib)
    hip, knee, ankle = at(fem.name, [0, 0, 0]), at(fem.name, fem.tip), at(tib.name, tib.tip)
    shapes.append(_capsule(fem.name, hip + np.array([0, 0, 0.03 * s]), knee, 0.8 * w_thigh, 0.5 * w_thigh))
    shapes.append(_capsule(tib.name, knee, ankle, 0.55 * w_leg, 0.33 * w_leg))
    heel = at(calc.name, [-0.04 * s, 0.0, -0.035 * s])
    mtp = at(calc.name, calc.tip)
    mid = 0.5 * (heel + mtp) + np.array([0.0, 0.0, 0.012 * s])
    axis = (mtp - heel) / np.linalg.norm(mtp - heel)
    up = np.array([0.0, 0.0, 1.0]) - axis[2] * axis
    up /= np.linalg.norm(up)
    axes = np.column_stack([axis, np.cross(up, axis), up])
    radii = np.array([0.55 * np.linalg.norm(mtp - heel), 0.04 * s, 0.035 * s])
    # the sole on the floor (z = 0 in the standing pose): lift the foot by how far its bottom reaches below
    bottom = mid[2] - np.sqrt(np.sum((axes[2] * radii) ** 2))
    mid = mid - np.array([0.0, 0.0, bottom])
    shapes.append(_ellipsoid(calc.name, mid, radii, axes))
    r_toe = 0.02 * s
    lift = np.array([0.0, 0.0, r_toe - mtp[2]])
    shapes.append(_capsule(toes.name, mtp + lift, at(toes.name, toes.tip) + lift, r_toe, 0.8 * r_toe))


def shape_distance(points: np.ndarray, shape: Shape) -> np.ndarray:
    """Signed distance (m, negative inside) from ``points`` (n, 3) to one shape (ellipsoids approximately)."""
    if shape.kind == "capsule":
        ab = shape.b - shape.a
        length2 = float(ab @ ab)
        t = np.clip((points - shape.a) @ ab / max(length2, 1e-12), 0.0, 1.0)
        d = np.linalg.norm(points - (shape.a + t[:, None] * ab), axis=1)
        return d - (shape.ra + t * (shape.rb - shape.ra))
    local = (points - shape.a) @ shape.axes / shape.radii
    k0 = np.linalg.norm(local, axis=1)
    k1 = np.linalg.norm(local / shape.radii, axis=1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)  # Quilez's bound, exact on the surface


def body_field(points: np.ndarray, shapes: list[Shape], blend_m: float) -> np.ndarray:
    """Smooth union of the shapes: ``-k log sum exp(-d_i / k)`` (m), blending within ``blend_m``.

    A shape is evaluated only at points within its box widened by ``8 k``;
    farther away its term is below ``exp(-8)`` of the nearest one's.
    """
    best = np.full(len(points), 1.0)  # 1 m outside: far from everything
    acc = np.zeros(len(points))
    margin = 8.0 * blend_m
    for shape in shapes:
        lo, hi = _bounds([shape])
        near = np.all((points >= lo - margin) & (points <= hi + margin), axis=1)
        idx = np.flatnonzero(near)
        d = shape_distance(points[idx], shape)
        b_old = best[idx]
        b_new = np.minimum(b_old, d)
        # running log-sum-exp, shifted by the current minimum for stability
        acc[idx] = acc[idx] * np.exp(-(b_old - b_new) / blend_m) + np.exp(-(d - b_new) / blend_m)
        best[idx] = b_new
    out = best.copy()
    touched = acc > 0
    out[touched] = best[touched] - blend_m * np.log(acc[touched])
    return out


# the 12 edges of a cell as (corner offset a, corner offset b)
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if np.abs(_CORNERS[a] - _CORNERS[b]).sum() == 1]


def surface_nets(field: np.ndarray, origin: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and outward quads (m, 4) of the zero level set of a grid ``field`` (negative inside).

    ``field[i, j, k]`` is the value at ``origin + step * (i, j, k)``; the
    border of the grid must be outside (positive).
    """
    inside = field < 0
    nx, ny, nz = field.shape
    shape = (nx - 1, ny - 1, nz - 1)
    total = np.zeros(shape + (3,))
    count = np.zeros(shape)
    for a, b in _EDGES:
        ca, cb = _CORNERS[a], _CORNERS[b]
        fa = field[ca[0] : nx - 1 + ca[0], ca[1] : ny - 1 + ca[1], ca[2] : nz - 1 + ca[2]]
        fb = field[cb[0] : nx - 1 + cb[0], cb[1] : ny - 1 + cb[1], cb[2] : nz - 1 + cb[2]]
        cross = (fa < 0) != (fb < 0)
        t = np.where(cross, fa / np.where(cross, fa - fb, 1.0), 0.0)
        total += cross[..., None] * (ca + t[..., None] * (cb - ca))
        count += cross
    active = count > 0
    index = np.full(shape, -1, dtype=np.int64)
    index[active] = np.arange(int(active.sum()))
    cells = np.argwhere(active)
    vertices = origin + step * (cells + total[active] / count[active][:, None])
    quads = []
    for axis in range(3):
        u, v = [d for d in range(3) if d != axis]
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        change = inside[tuple(lo)] != inside[tuple(hi)]
        edges = np.argwhere(change)
        # an edge on the border has fewer than four cells around it: the border is outside, so none are
        ok = (edges[:, u] > 0) & (edges[:, v] > 0)
        edges = edges[ok]
        ring = []
        for du, dv in ((-1, -1), (0, -1), (0, 0), (-1, 0)):
            c = edges.copy()
            c[:, u] += du
            c[:, v] += dv
            ring.append(index[c[:, 0], c[:, 1], c[:, 2]])
        quad = np.stack(ring, axis=1)
        # outward: flip where the inside is at the far end of the edge
        flip = inside[tuple((edges + np.eye(3, dtype=int)[axis]).T)]
        outward = np.where(((axis == 1) ^ flip)[:, None], quad[:, ::-1], quad)
        quads.append(outward)
    return vertices, np.vstack(quads)


def _edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (e, 2) of a quad mesh."""
    e = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    return np.unique(e, axis=0)


def _neighbour_mean(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    n = len(vertices)
    a, b = edges[:, 0], edges[:, 1]
    count = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    total = np.stack(
        [np.bincount(a, vertices[b, k], n) + np.bincount(b, vertices[a, k], n) for k in range(3)], axis=1
    )
    return total / np.maximum(count, 1)[:, None]


def taubin(vertices: np.ndarray, faces: np.ndarray, iterations: int = 8, lam: float = 0.5, mu: float = -0.53):
    """Taubin smoothing: removes the grid's steps without shrinking the body."""
    v = vertices.copy()
    edges = _edges(faces)
    for _ in range(iterations):
        v = v + lam * (_neighbour_mean(v, edges) - v)
        v = v + mu * (_neighbour_mean(v, edges) - v)
    return v


def skin_weights(vertices: np.ndarray, shapes: list[Shape], falloff_m: float, max_influences: int = 4):
    """Segment -> per-vertex weight: ``exp(-(d / falloff)^2)`` per shape, summed per segment, top 4, normalised."""
    segments = sorted({sh.segment for sh in shapes})
    raw = np.zeros((len(vertices), len(segments)))
    for sh in shapes:
        d = np.maximum(shape_distance(vertices, sh), 0.0)
        raw[:, segments.index(sh.segment)] += np.exp(-((d / falloff_m) ** 2))
    if raw.shape[1] > max_influences:
        cut = np.sort(raw, axis=1)[:, -max_influences][:, None]
        raw = np.where(raw >= cut, raw, 0.0)
    raw /= np.maximum(raw.sum(axis=1, keepdims=True), 1e-12)
    return {seg: raw[:, i] for i, seg in enumerate(segments) if raw[:, i].any()}


def cylindrical_uv(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-corner UVs (m, 4, 2): u around the body's vertical axis, v the height (seam at the back)."""
    centre = vertices.mean(axis=0)
    u = (np.arctan2(vertices[:, 1] - centre[1], -(vertices[:, 0] - centre[0])) / (2 * np.pi)) % 1.0
    z = vertices[:, 2]
    v = (z - z.min()) / max(float(np.ptp(z)), 1e-9)
    uv = np.stack([u[faces], v[faces]], axis=-1)
    # a face across the seam: bring its small u over 1 so it does not span the whole texture
    wrap = uv[..., 0].max(axis=1) - uv[..., 0].min(axis=1) > 0.5
    uv[wrap, :, 0] = np.where(uv[wrap, :, 0] < 0.5, uv[wrap, :, 0] + 1.0, uv[wrap, :, 0])
    return uv


def _bounds(shapes: list[Shape]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box around every shape (m)."""
    lo, hi = [], []
    for sh in shapes:
        if sh.kind == "capsule":
            r = max(sh.ra, sh.rb)
            lo.append(np.minimum(sh.a, sh.b) - r)
            hi.append(np.maximum(sh.a, sh.b) + r)
        else:
            ext = np.sqrt(((sh.axes * sh.radii) ** 2).sum(axis=1))
            lo.append(sh.a - ext)
            hi.append(sh.a + ext)
    return np.min(lo, axis=0), np.max(hi, axis=0)


def _manifold(faces: np.ndarray) -> bool:
    """Every directed edge once and its reverse once: closed, oriented, no edge shared by four faces."""
    e = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = e[:, 0] * (int(faces.max()) + 1) + e[:, 1]
    back = e[:, 1] * (int(faces.max()) + 1) + e[:, 0]
    return len(np.unique(key)) == len(key) and bool(np.isin(back, key).all())


def build_body(skeleton, q: np.ndarray, step_m: float = 0.012, blend_m: float = 0.012) -> BodyMesh:
    """The body mesh of ``skeleton`` in pose ``q`` (the armature's rest pose).

    Where two parts of the surface touch at one grid edge, surface nets
    would join four faces there; the grid is then shifted by a fraction of a
    cell (a fixed sequence, so the result is deterministic) until no edge is.
    """
    shapes = body_shapes(skeleton, q)
    lo, hi = _bounds(shapes)
    for shift in (0.0, 0.37, 0.71, 0.19):
        start = lo - (2 - shift) * step_m
        n = np.ceil((hi + 2 * step_m - start) / step_m).astype(int) + 1
        axes = [start[i] + step_m * np.arange(n[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        field = body_field(grid.reshape(-1, 3), shapes, blend_m).reshape(tuple(n))
        vertices, faces = surface_nets(field, start, step_m)
        if _manifold(faces):
            break
    vertices = taubin(vertices, faces)
    weights = skin_weights(vertices, shapes, falloff_m=0.03 * skeleton.height_m / 1.8)
    return BodyMesh(vertices, faces, weights, cylindrical_uv(vertices, faces))


def spindle(
    path: np.ndarray, radius_m: float, rings: int = 12, sides: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """A muscle belly along ``path`` (k, 3): closed, thickest in the middle, pointed at both ends.

    Returns vertices (n, 3) and quads/triangles as a list-compatible (m, 4)
    array (the two end fans repeat their last index).
    """
    path = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-12)
    t = np.linspace(0.0, 1.0, rings)[1:-1]
    centres = np.stack([np.interp(t, s, path[:, i]) for i in range(3)], axis=1)
    tangent = np.gradient(
        np.stack([np.interp(np.linspace(0, 1, rings), s, path[:, i]) for i in range(3)], axis=1), axis=0
    )[1:-1]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    ref = np.where(np.abs(tangent[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    n1 = np.cross(tangent, ref)
    n1 /= np.linalg.norm(n1, axis=1, keepdims=True)
    n2 = np.cross(tangent, n1)
    r = radius_m * np.sin(np.pi * t) ** 0.7
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = centres[:, None] + r[:, None, None] * (
        np.cos(ang)[None, :, None] * n1[:, None] + np.sin(ang)[None, :, None] * n2[:, None]
    )
    verts = np.vstack([ring.reshape(-1, 3), path[:1], path[-1:]])
    faces = []
    m = len(t)
    for i in range(m - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces.append((a, b, b + sides, a + sides))
    start, end = m * sides, m * sides + 1
    for j in range(sides):
        faces.append((start, (j + 1) % sides, j, j))
        last = (m - 1) * sides
        faces.append((end, last + j, last + (j + 1) % sides, last + (j + 1) % sides))
    return verts, np.array(faces)
