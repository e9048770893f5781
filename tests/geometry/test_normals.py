"""The one vertex-normals rule (geometry.normals): radial on a sphere, a stack as its meshes, zero where undefined."""
from __future__ import annotations

import numpy as np
import trimesh

from spectralmesh.geometry.normals import vertex_normals


def test_vertex_normals_of_sphere_are_radial():
    s = trimesh.creation.icosphere(subdivisions=3)
    n = vertex_normals(s.vertices, s.faces)
    radial = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    assert n.shape == s.vertices.shape and n.dtype == np.float64
    assert np.einsum("ij,ij->i", n, radial).min() > 0.999


def test_a_stack_is_its_meshes_and_an_unused_vertex_gets_zero():
    s = trimesh.creation.icosphere(subdivisions=2)
    V = np.concatenate([s.vertices, [[5.0, 5.0, 5.0]]])  # the last vertex is in no face
    stack = np.stack([V, 2.0 * V + 1.0, V * [1.0, 0.5, 2.0]])
    nb = vertex_normals(stack, s.faces)
    assert nb.shape == stack.shape
    for b in range(len(stack)):
        assert np.allclose(nb[b], vertex_normals(stack[b], s.faces), rtol=0, atol=1e-15)
    assert np.all(nb[:, -1] == 0)
    assert np.allclose(np.linalg.norm(nb[:, :-1], axis=2), 1.0)


def test_every_layer_uses_the_one_rule():
    from spectralmesh import render
    from spectralmesh.data import detail
    from spectralmesh.nn import spiral

    assert render.vertex_normals is vertex_normals
    assert spiral.vertex_normals is vertex_normals
    assert detail.vertex_normals is vertex_normals
