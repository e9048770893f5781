"""Spiral sequences (hand-checked on a regular grid) and SpiralConv against the loop reference."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

import nn_reference as ref
from spectralmesh.geometry.normals import vertex_normals
from spectralmesh.nn.hierarchy import build_hierarchy
from spectralmesh.nn.spiral import (SpiralConv, dilate, graph_spirals, hierarchy_spirals, level_vertex_ids,
                                    mesh_edges, mesh_spirals, pad_spirals, spiral_starts, vertex_fans)



def grid(n=5):
    """n x n vertices at (x=j, y=i), index i n + j; cells split along (i,j)-(i+1,j+1); normals +z."""
    V = np.array([(j, i, 0.0) for i in range(n) for j in range(n)], dtype=np.float64)
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j
            F += [(a, b, c), (a, c, d)]
    return V, np.asarray(F, dtype=np.int64)


# ----------------------------------------------------------------------------- spiral orders

def test_one_ring_follows_face_orientation():
    """Interior vertex 12 = (2, 2): E 13, NE 18, N 17, W 11, SW 6, S 7 counter-clockwise (about +z)."""
    V, F = grid()
    fans, closed = vertex_fans(F, len(V))
    fan = fans[12].tolist()
    i = fan.index(13)
    assert fan[i:] + fan[:i] == [13, 18, 17, 11, 6, 7]
    assert closed[12]
    # boundary vertex 2 = (x 2, y 0): an open fan from one boundary neighbour to the other (E, NE, N, W)
    assert fans[2].tolist() == [3, 8, 7, 1] and not closed[2]
    assert fans[0].tolist() == [1, 6, 5] and not closed[0]  # corner: E, NE, N


def test_mesh_spiral_of_a_grid_vertex_by_hand():
    """Lowest-index start (6 = SW), ring 1 counter-clockwise, ring 2 walked from ring 1 (module docstring)."""
    V, F = grid()
    starts = spiral_starts(mesh_edges(F), len(V), "index")
    assert starts[12] == 6
    sp = mesh_spirals(F, len(V), starts, max_len=19)[12]
    assert sp[:7] == [12, 6, 7, 13, 18, 17, 11]
    assert sp[7:] == [5, 0, 1, 2, 8, 14, 19, 24, 23, 22, 16, 10]  # the hexagonal 2-ring, counter-clockwise
    # angles of ring 2 about the centre increase (mod 2 pi) from its first vertex
    d = V[sp[7:]] - V[12]
    ang = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    assert np.all(np.diff(ang) > 0) and ang[-1] - ang[0] < 2 * np.pi
    # a hop limit keeps whole rings; max_len stops after the ring that reaches it
    assert mesh_spirals(F, len(V), starts, max_len=100, max_hops=1)[12] == sp[:7]
    assert mesh_spirals(F, len(V), starts, max_len=5)[12] == sp[:7]


def test_graph_spiral_orders_rings_by_tangent_angle():
    """Without faces: hop rings ordered counter-clockwise about the normal from the start neighbour."""
    V, F = grid()
    E = mesh_edges(F)
    starts = spiral_starts(E, len(V), "index")
    N = vertex_normals(V, F)
    np.testing.assert_allclose(N, np.tile([0.0, 0.0, 1.0], (len(V), 1)))
    sp = graph_spirals(E, V, N, starts, max_len=19)[12]
    assert sp[:7] == [12, 6, 7, 13, 18, 17, 11]  # the same one-ring as the faces give
    assert sp[7:] == [0, 1, 2, 8, 14, 19, 24, 23, 22, 16, 10, 5]  # by angle from the SW direction
    # flipping the normal reverses the sense
    sp_flip = graph_spirals(E, V, -N, starts, max_len=7)[12]
    assert sp_flip == [12, 6, 11, 17, 18, 13, 7]


def test_reference_start_is_the_first_step_towards_the_reference():
    V, F = grid()
    E = mesh_edges(F)
    s = spiral_starts(E, len(V), "reference", V, references=[0])
    assert s[12] == 6  # (2,2) -> (1,1) -> (0,0): the diagonal path is the shortest
    assert s[4] == 3 and s[20] == 15  # corners walk along the boundary
    assert s[0] in (1, 5)  # the reference itself: its nearest neighbour (ties: lowest index)
    assert s[0] == 1


def test_dilation_and_padding():
    s = list(range(10))
    assert dilate(s, 1) == s
    assert dilate(s, 2) == [0, 1, 3, 5, 7, 9]
    assert dilate(s, 3) == [0, 1, 4, 7]
    t = pad_spirals([[0, 1, 2], [1, 0]], 3, pad=2)
    np.testing.assert_array_equal(t, [[0, 1, 2], [1, 0, 2]])


def test_hierarchy_spirals_cover_every_level():
    """Every level's table: row v starts at v, holds distinct real neighbours then the padding index."""
    s = trimesh.creation.icosphere(2)
    V, F = s.vertices, s.faces
    h = build_hierarchy(F, len(V), n_levels=3, n_latent=8)
    edges = [mesh_edges(F)] + [lv.coarse_edges for lv in h.levels[:-1]]
    tabs = hierarchy_spirals(h, F, edges, V, "index", [9, 9, 9], [None] * 3, [1, 2, 1])
    ids = level_vertex_ids(h)
    for l, t in enumerate(tabs):
        n = h.sizes[l]
        assert t.shape == (n, 9)
        np.testing.assert_array_equal(t[:, 0], np.arange(n))
        for row in t:
            real = row[row < n]
            assert len(set(real.tolist())) == len(real)
            assert np.all(row[len(real):] == n)  # padding only at the end
        assert len(np.unique(ids[l])) == n and ids[l].max() < len(V)  # distinct template vertices
    # neural3dmm's rule: length = int(mean + 2 std) of the dilated hop spirals
    tabs2 = hierarchy_spirals(h, F, edges, V, "reference", [None] * 3, [2, 1, 1], [2, 1, 1])
    raw = mesh_spirals(F, len(V), spiral_starts(edges[0], len(V), "reference", V, [0]), len(V) + 1, 2)
    lens = np.array([len(dilate(r, 2)) for r in raw], dtype=float)
    assert tabs2[0].shape[1] == int(lens.mean() + 2 * lens.std())


# ----------------------------------------------------------------------------- layer

@pytest.fixture(scope="module")
def sphere_spirals():
    s = trimesh.creation.icosphere(1)  # 42 vertices
    V, F = s.vertices, s.faces
    starts = spiral_starts(mesh_edges(F), len(V), "index")
    raw = mesh_spirals(F, len(V), starts, max_len=12)
    return pad_spirals(raw, 12, pad=len(V))  # 1 + 5/6 + part of ring 2; ring 2 of a pentagon vertex is short


@pytest.mark.parametrize("c_in,c_out", [(3, 5), (5, 3), (4, 4)], ids=["concat", "per-slot", "square"])
def test_spiral_conv_matches_reference(sphere_spirals, c_in, c_out):
    tab = sphere_spirals.copy()
    tab[::7, -3:] = len(tab)  # force padded slots
    layer = ref.randomise(SpiralConv(tab, c_in, c_out)).double()
    assert layer.per_slot == (c_out <= c_in)
    x = torch.randn(len(tab), 2, c_in, dtype=torch.float64, requires_grad=True)
    ref.compare(lambda x: layer(x).transpose(0, 1),
                lambda x: ref.spiral_conv(x.transpose(0, 1), tab, layer.weight, layer.bias),
                [layer.weight, layer.bias], x)


def test_spiral_conv_without_padding_and_flops(sphere_spirals):
    tab = np.minimum(sphere_spirals, len(sphere_spirals) - 1)  # no dummy index
    layer = ref.randomise(SpiralConv(tab, 2, 3)).double()
    assert layer.n_padded == 0
    x = torch.randn(len(tab), 3, 2, dtype=torch.float64, requires_grad=True)
    ref.compare(lambda x: layer(x).transpose(0, 1),
                lambda x: ref.spiral_conv(x.transpose(0, 1), tab, layer.weight, layer.bias),
                [layer.weight, layer.bias], x)
    assert layer.flops() == 2 * len(tab) * 12 * 2 * 3


def test_spiral_conv_init_options(sphere_spirals):
    """zero_init is the layer's own init option; the random draws do not depend on it."""
    torch.manual_seed(0)
    a = SpiralConv(sphere_spirals, 3, 4)
    torch.manual_seed(0)
    z = SpiralConv(sphere_spirals, 3, 4, zero_init=True)
    assert torch.count_nonzero(z.weight) == 0 and torch.count_nonzero(z.bias) == 0
    x = torch.randn(len(sphere_spirals), 2, 3)
    assert torch.count_nonzero(z(x)) == 0
    assert torch.count_nonzero(a.bias) == 0 and a.weight.abs().max() <= (6 / (12 * 3 + 4)) ** 0.5  # Xavier bound
    torch.manual_seed(1)
    z.reset_parameters(zero=False)
    torch.manual_seed(1)
    a.reset_parameters()
    assert torch.equal(a.weight, z.weight)
    z.reset_parameters()  # back to its own option
    assert torch.count_nonzero(z.weight) == 0
    assert "length=12" in repr(a) and "zero_init=True" in repr(z)
    bad = sphere_spirals.copy()
    bad[0, 1] = -1
    with pytest.raises(ValueError):
        SpiralConv(bad, 3, 4)
