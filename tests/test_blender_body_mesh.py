"""The body mesh maths (synergy_addon.character.body_mesh, numpy only, no bpy):
one closed, consistently oriented, connected surface at the subject's size,
with a thumb on each hand, the soles on the floor, smooth skin weights and
UVs; each check also fails on a broken mesh."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from synergy_addon.character import body_mesh, rig
from synergy_addon.character.skeleton import build_skeleton


@pytest.fixture(scope="module")
def body():
    skeleton = build_skeleton(1.70, 65.0)  # not the sample's subject
    return skeleton, body_mesh.build_body(skeleton, rig.rest_pose(skeleton))


def directed_edges(faces: np.ndarray) -> np.ndarray:
    e = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    return e[e[:, 0] != e[:, 1]]


def closed_and_oriented(faces: np.ndarray) -> bool:
    """Every edge used once in each direction: a closed surface with outward (consistent) faces."""
    e = directed_edges(faces)
    forward = {tuple(x) for x in e}
    return len(forward) == len(e) and all((b, a) in forward for a, b in e)


def components(n: int, faces: np.ndarray) -> int:
    e = directed_edges(faces)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[0]


def max_weight_jump(faces: np.ndarray, weights: dict) -> float:
    e = directed_edges(faces)
    return max(float(np.abs(w[e[:, 0]] - w[e[:, 1]]).max()) for w in weights.values())


def test_one_closed_connected_surface(body):
    skeleton, mesh = body
    assert closed_and_oriented(mesh.faces)
    assert not closed_and_oriented(mesh.faces[1:])  # a hole is caught
    flipped = mesh.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not closed_and_oriented(flipped)  # so is one face turned inside out
    assert components(len(mesh.vertices), mesh.faces) == 1
    # without the torso the limbs fall apart: the same count sees it
    shapes = [s for s in body_mesh.body_shapes(skeleton, rig.rest_pose(skeleton)) if s.segment != "torso"]
    lo, hi = body_mesh._bounds(shapes)
    step = 0.02
    lo, hi = lo - 2 * step, hi + 2 * step
    n = np.ceil((hi - lo) / step).astype(int) + 1
    grid = np.stack(np.meshgrid(*(lo[i] + step * np.arange(n[i]) for i in range(3)), indexing="ij"), axis=-1)
    field = body_mesh.body_field(grid.reshape(-1, 3), shapes, 0.012).reshape(tuple(n))
    v, f = body_mesh.surface_nets(field, lo, step)
    assert components(len(v), f) > 1


def test_size_floor_and_thumbs(body):
    skeleton, mesh = body
    v = mesh.vertices
    e = directed_edges(mesh.faces)
    tri = np.vstack([mesh.faces[:, [0, 1, 2]], mesh.faces[:, [0, 2, 3]]])
    volume = np.einsum("ij,ij->i", v[tri[:, 0]], np.cross(v[tri[:, 1]], v[tri[:, 2]])).sum() / 6.0
    assert 0.7 < volume * 1000.0 / skeleton.mass_kg < 1.15  # about the density of water
    assert abs(v[:, 2].max() - skeleton.height_m) < 0.03 * skeleton.height_m
    assert -0.01 < v[:, 2].min() < 0.005  # the soles on the floor, nothing under it
    edge_len = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    assert edge_len.max() < 0.05  # no stretched faces
    for shape in body_mesh.body_shapes(skeleton, rig.rest_pose(skeleton)):
        if shape.kind == "capsule" and shape.segment.startswith("hand"):
            tip = shape.b + shape.rb * (shape.b - shape.a) / np.linalg.norm(shape.b - shape.a)
            assert np.linalg.norm(v - tip, axis=1).min() < 0.008, "the thumb's tip is on the surface"
            # the thumb stands off the palm: its middle is on the surface, not buried in it
            mid = 0.5 * (shape.a + shape.b)
            assert np.linalg.norm(v - mid, axis=1).min() < shape.ra + 0.006


def test_smooth_weights_and_uvs(body):
    skeleton, mesh = body
    W = np.stack(list(mesh.weights.values()), axis=1)
    assert np.allclose(W.sum(axis=1), 1.0) and (W > 0).sum(axis=1).max() <= 4
    assert max_weight_jump(mesh.faces, mesh.weights) < 0.35
    # the negative control: rigid weights (each vertex to its nearest segment) jump by 1 at the joints
    rigid = {k: (W.argmax(axis=1) == i).astype(float) for i, k in enumerate(mesh.weights)}
    assert max_weight_jump(mesh.faces, rigid) > 0.99
    assert {"hand_r", "toes_l", "head", "clavicle_r", "pelvis"} <= set(mesh.weights)
    uv = mesh.uv
    assert uv.shape == (len(mesh.faces), 4, 2) and uv.min() >= 0.0 and uv.max() <= 1.5
    # a cylindrical projection: faces wrap across the seam, only a few by the axis (crown, crotch) spread wide
    wide = np.ptp(uv[..., 0], axis=1) > 0.25
    assert wide.mean() < 0.01, f"{wide.mean():.3%} of the faces spread over a quarter of the texture"
