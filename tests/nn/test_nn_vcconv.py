"""Fast vcConv layers against the loop reference (values and gradients, float64, 1e-8)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

import nn_reference as ref
from spectralmesh.nn.hierarchy import build_hierarchy
from spectralmesh.nn.inference import inference_cache
from spectralmesh.nn.vcconv import DownBlock, ResidualDown, ResidualUp, UpBlock, VCConv, VCConvTranspose, gather_rows

TOL = dict(rtol=1e-8, atol=1e-8)


@pytest.fixture(autouse=True, params=["one bucket", "buckets"])
def bucketing(request, monkeypatch):
    """Run every layer test with the default plan (small levels: one bucket) and forced K-buckets."""
    from spectralmesh.nn import vcconv

    if request.param == "buckets":
        monkeypatch.setattr(vcconv, "BUCKET_MIN_SAVING", 0)
        monkeypatch.setattr(vcconv, "BUCKET_OVERHEAD", 0.0)
    return request.param


@pytest.fixture(scope="module")
def small_hierarchy():
    """Two icospheres (2 components, 324 vertices) -> 84 -> 24 -> 8 -> 8 -> 8."""
    s = trimesh.creation.icosphere(2)
    n = len(s.vertices)
    faces = np.concatenate([s.faces, s.faces + n])
    return build_hierarchy(faces, 2 * n, n_levels=5, n_latent=8)


# random parameters everywhere, padded slots included (they must be ignored)
_randomise = ref.randomise


def _check(fast_fn, ref_fn, params, x, seed=1):
    """Compare outputs and gradients of sum(y * g) w.r.t. x and every parameter."""
    g = torch.Generator().manual_seed(seed)
    y_fast = fast_fn(x)
    y_ref = ref_fn(x)
    assert y_fast.shape == y_ref.shape
    torch.testing.assert_close(y_fast, y_ref, **TOL)
    w = torch.randn(y_ref.shape, generator=g, dtype=torch.float64)
    grads_fast = torch.autograd.grad((y_fast * w).sum(), [x, *params])
    grads_ref = torch.autograd.grad((y_ref * w).sum(), [x, *params], allow_unused=True)
    for gf, gr in zip(grads_fast, grads_ref):
        gr = torch.zeros_like(gf) if gr is None else gr
        torch.testing.assert_close(gf, gr, **TOL)
    return grads_fast


@pytest.mark.parametrize("level_id,n_basis", [(0, 5), (1, 35), (2, 35)])
def test_conv_matches_reference(small_hierarchy, level_id, n_basis):
    lv = small_hierarchy.levels[level_id]
    layer = _randomise(VCConv(lv.pool_idx, lv.pool_mask, lv.n_in, 3, 4, n_basis)).double()
    x = torch.randn(lv.n_in, 2, 3, dtype=torch.float64, requires_grad=True)  # (V, B, C)
    grads = _check(lambda x: layer(x).transpose(0, 1),
                   lambda x: ref.conv(x.transpose(0, 1), lv, layer.padded(layer.coeff), layer.basis, layer.bias),
                   [layer.coeff, layer.basis, layer.bias], x)
    assert torch.all(grads[1][~layer.slot_mask()] == 0), "padded coefficients must get no gradient"


@pytest.mark.parametrize("level_id,n_basis", [(0, 5), (1, 35), (3, 35)])
def test_conv_transpose_matches_reference(small_hierarchy, level_id, n_basis):
    lv = small_hierarchy.levels[level_id]
    layer = _randomise(VCConvTranspose(lv.pool_idx, lv.pool_mask, lv.n_in, 4, 3, n_basis)).double()
    x = torch.randn(lv.n_out, 2, 4, dtype=torch.float64, requires_grad=True)  # coarse input
    grads = _check(lambda x: layer(x).transpose(0, 1),
                   lambda x: ref.conv_transpose(x.transpose(0, 1), lv, layer.padded(layer.coeff), layer.basis,
                                                layer.bias),
                   [layer.coeff, layer.basis, layer.bias], x)
    assert torch.all(grads[1][~layer.slot_mask()] == 0)


@pytest.mark.parametrize("c_in,c_out", [(3, 3), (3, 5)])
def test_residual_down_matches_reference(small_hierarchy, c_in, c_out):
    lv = small_hierarchy.levels[0]
    layer = _randomise(ResidualDown(lv.pool_idx, lv.pool_mask, lv.n_in, c_in, c_out)).double()
    x = torch.randn(lv.n_in, 2, c_in, dtype=torch.float64, requires_grad=True)
    params = [layer.rho] + ([layer.mix] if layer.mix is not None else [])
    _check(lambda x: layer(x).transpose(0, 1),
           lambda x: ref.residual_down(x.transpose(0, 1), lv, layer.padded(layer.rho), layer.mix), params, x)


@pytest.mark.parametrize("c_in,c_out", [(4, 4), (4, 2)])
def test_residual_up_matches_reference(small_hierarchy, c_in, c_out):
    lv = small_hierarchy.levels[0]
    layer = _randomise(ResidualUp(lv.pool_idx, lv.pool_mask, lv.n_in, c_in, c_out)).double()
    x = torch.randn(lv.n_out, 2, c_in, dtype=torch.float64, requires_grad=True)
    params = [layer.rho] + ([layer.mix] if layer.mix is not None else [])
    _check(lambda x: layer(x).transpose(0, 1),
           lambda x: ref.residual_up(x.transpose(0, 1), lv, layer.padded(layer.rho), layer.mix), params, x)


def test_residual_weights_are_convex(small_hierarchy):
    """Down: weights of each centre sum to 1; up: weights reaching each fine vertex sum to 1."""
    lv = small_hierarchy.levels[0]
    down = _randomise(ResidualDown(lv.pool_idx, lv.pool_mask, lv.n_in, 2, 2)).double()
    up = _randomise(ResidualUp(lv.pool_idx, lv.pool_mask, lv.n_in, 2, 2)).double()
    wd = down.weights()
    torch.testing.assert_close(down.padded(wd).sum(1), torch.ones(lv.n_out, dtype=torch.float64))
    wu = up.weights()
    s = torch.zeros(lv.n_in, dtype=torch.float64).index_add_(0, up.slot_targets(), wu)
    torch.testing.assert_close(s, torch.ones(lv.n_in, dtype=torch.float64))
    assert (wd >= 0).all() and (wu >= 0).all()
    # a constant signal stays constant through both (a weighted average, no mix)
    x = torch.full((lv.n_in, 1, 2), 3.0, dtype=torch.float64)
    torch.testing.assert_close(down(x), torch.full((lv.n_out, 1, 2), 3.0, dtype=torch.float64))
    torch.testing.assert_close(up(down(x)), x)


def test_blocks_match_reference(small_hierarchy):
    """ELU(conv) + residual, with and without the activation, down and up."""
    lv = small_hierarchy.levels[1]
    for act in (True, False):
        down = _randomise(DownBlock(lv, 3, 5, activation=act, n_basis=6)).double()
        x = torch.randn(lv.n_in, 2, 3, dtype=torch.float64, requires_grad=True)

        def ref_down(x):
            xb = x.transpose(0, 1)
            y = ref.conv(xb, lv, down.conv.padded(down.conv.coeff), down.conv.basis, down.conv.bias)
            y = torch.nn.functional.elu(y) if act else y
            return y + ref.residual_down(xb, lv, down.res.padded(down.res.rho), down.res.mix)

        _check(lambda x: down(x).transpose(0, 1), ref_down, list(down.parameters()), x)
        up = _randomise(UpBlock(lv, 5, 3, activation=act, n_basis=6)).double()
        z = torch.randn(lv.n_out, 2, 5, dtype=torch.float64, requires_grad=True)

        def ref_up(z):
            zb = z.transpose(0, 1)
            y = ref.conv_transpose(zb, lv, up.conv.padded(up.conv.coeff), up.conv.basis, up.conv.bias)
            y = torch.nn.functional.elu(y) if act else y
            return y + ref.residual_up(zb, lv, up.res.padded(up.res.rho), up.res.mix)

        _check(lambda z: up(z).transpose(0, 1), ref_up, list(up.parameters()), z)


def test_weight_only_values_are_cached_at_inference_and_follow_every_weight_change(small_hierarchy):
    """With the inference cache on, inference (eval + no_grad) reuses the masked pair coefficients
    and residual weights, and the outputs equal those of a fresh computation bit for bit; an
    (unfused) optimiser step, load_state_dict or an in-place edit of a weight makes the next
    inference recompute. The cache is off unless switched on: a fused Adam step does not bump the
    version counter the cache is keyed on, so a model that trains must never use it."""
    lv = small_hierarchy.levels[1]
    torch.manual_seed(0)
    p = torch.nn.Parameter(torch.randn(3))
    p.grad = torch.ones(3)
    v = p._version
    torch.optim.Adam([p], fused=True).step()
    assert p._version == v  # why the cache is opt-in (if PyTorch starts bumping it, still safe)
    for cls, shape in ((DownBlock, (lv.n_in, 2, 3)), (UpBlock, (lv.n_out, 2, 3))):
        blk = _randomise(cls(lv, 3, 4, activation=True, n_basis=6)).double()
        x = torch.randn(*shape, dtype=torch.float64)
        blk.eval()
        with torch.no_grad():
            blk(x)
        assert blk.conv._frozen is None and blk.res._frozen is None  # off by default
        assert inference_cache(blk) == 2
        with torch.no_grad():
            first = blk(x)
            assert len(blk.conv._frozen) and len(blk.res._frozen)  # filled by the first inference
            cached = blk.conv._frozen.states()
            assert torch.equal(blk(x), first)
            assert blk.conv._frozen.states() == cached  # reused, not rebuilt
        with torch.enable_grad():  # what records gradients computes afresh, cache or not
            assert torch.equal(blk(x), first)
        for change in ("step", "load", "edit"):
            if change == "step":
                opt = torch.optim.SGD(blk.parameters(), lr=0.1)
                blk.train()
                blk(x).square().sum().backward()
                opt.step()
                blk.eval()
            elif change == "load":
                state = {k: v + 0.01 for k, v in blk.state_dict().items()}
                blk.load_state_dict(state)
            else:
                with torch.no_grad():
                    blk.conv.coeff.mul_(1.5)
                    blk.res.rho.add_(0.2)
            with torch.no_grad():
                got = blk(x)
            with torch.enable_grad():
                fresh = blk(x)
            assert torch.equal(got, fresh.detach()), change
            assert not torch.equal(got, first), change
            first = got


def test_a_dtype_change_or_an_in_place_update_makes_every_kept_value_new(small_hierarchy):
    """The one rule of spectralmesh.nn.inference: every kept value (pair coefficients, residual
    weights, sparse scatter and weight matrices, folded kernels) is rebuilt after ``.to(dtype)``
    (float64 -> float32 -> float64), after new tensors of the same dtype (what ``.to(device)``
    makes), and after an in-place weight update: each result equals a fresh module's."""
    lv = small_hierarchy.levels[1]
    torch.manual_seed(0)
    blk = _randomise(UpBlock(lv, 5, 3, activation=False, n_basis=6)).double().eval()
    z = torch.randn(lv.n_out, 2, 5, dtype=torch.float64)  # a few meshes: folded kernels, sparse sums

    def fresh_output(x):
        twin = UpBlock(lv, 5, 3, activation=False, n_basis=6).to(x.dtype).eval()
        twin.load_state_dict(blk.state_dict())
        inference_cache(twin)  # an empty cache: everything made now
        with torch.no_grad():
            return twin(x)

    def states():
        return {**blk.conv._frozen.states(), **{f"res {k}": v for k, v in blk.res._frozen.states().items()}}

    def check(x, what, rebuilt):
        """The output equals a fresh module's; the kept values named by ``rebuilt`` were made anew."""
        before = states()
        with torch.no_grad():
            got = blk(x)
        assert torch.equal(got, fresh_output(x)), what
        after = states()
        assert [k for k in before if rebuilt(k) and after[k] == before[k]] == [], what
        return got

    inference_cache(blk)
    with torch.no_grad():
        blk(z)
    assert {"coeff0", "scatter torch.float64", "folded", "res weights"} <= set(states())

    def weights_made(k):  # the scatter matrix is made from the (integer) pair lists alone: no dtype to change
        return not k.startswith("scatter")

    blk.float()
    assert check(z.float(), "to float32", weights_made).dtype == torch.float32
    blk.double()
    assert check(z, "back to float64", weights_made).dtype == torch.float64
    blk._apply(lambda t: t.clone())  # new tensors everywhere (what .to(device) makes), same values
    check(z, "new tensors", lambda k: "float32" not in k)  # (the float32 entries wait, unused, for their next use)
    with torch.no_grad():
        blk.conv.basis.mul_(-0.5)  # in place: its version counter alone changes
    check(z, "in-place update", lambda k: k == "folded")


@pytest.mark.parametrize("batch", [1, 3, 5])
def test_last_block_folds_at_inference_to_the_same_output(small_hierarchy, batch):
    """At inference on <= FOLD_MAX_BATCH meshes the last (linear) UpBlock runs as one folded kernel
    per pair; it equals the two-product path that training runs (float64: to 1e-12), and follows a
    weight change; a block with an ELU, or a larger batch, never folds."""
    from spectralmesh.nn import vcconv

    lv = small_hierarchy.levels[1]
    torch.manual_seed(0)
    blk = _randomise(UpBlock(lv, 5, 3, activation=False, n_basis=6)).double().eval()
    z = torch.randn(lv.n_out, batch, 5, dtype=torch.float64)
    with torch.no_grad():  # the cache off (a model in training): never folded
        orig_calls = UpBlock._folded
        UpBlock._folded = lambda self, x: pytest.fail("folded without the inference cache")
        try:
            blk(z)
        finally:
            UpBlock._folded = orig_calls
    inference_cache(blk)
    calls = []
    orig = UpBlock._folded
    try:
        UpBlock._folded = lambda self, x: calls.append(1) or orig(self, x)
        for step in range(2):
            with torch.enable_grad():
                ref = blk(z).detach()
            with torch.no_grad():
                got = blk(z)
            torch.testing.assert_close(got, ref, rtol=1e-12, atol=1e-12)
            with torch.no_grad():
                blk.conv.basis.mul_(-0.5)
                blk.res.rho.add_(0.3)
        assert len(calls) == (2 if batch <= vcconv.FOLD_MAX_BATCH else 0)
        calls.clear()
        act = _randomise(UpBlock(lv, 5, 3, activation=True, n_basis=6)).double().eval()
        inference_cache(act)
        with torch.no_grad():
            act(z)
        assert not calls
    finally:
        UpBlock._folded = orig


def test_gather_rows_backward_is_index_add():
    x = torch.randn(7, 3, dtype=torch.float64, requires_grad=True)
    idx = torch.tensor([0, 3, 3, 6, 0, 0])
    g = torch.randn(6, 3, dtype=torch.float64)
    (gx,) = torch.autograd.grad((gather_rows(x, idx) * g).sum(), [x])
    (gx_ref,) = torch.autograd.grad((x[idx] * g).sum(), [x])
    torch.testing.assert_close(gx, gx_ref, **TOL)


def test_flops_formula_counts_the_contractions(small_hierarchy):
    """flops() = 2 x (slots x M x Cin + V_out x M x Cin x Cout) (gather form), slots = bucket-padded pairs."""
    lv = small_hierarchy.levels[0]
    R = lv.pool_idx.shape[0]
    conv = VCConv(lv.pool_idx, lv.pool_mask, lv.n_in, 3, 4, 35)
    assert lv.n_pairs <= conv.n_slots <= lv.pool_mask.size
    assert conv.flops() == 2 * (conv.n_slots * 35 * 3 + R * 35 * 3 * 4)
    tconv = VCConvTranspose(lv.pool_idx, lv.pool_mask, lv.n_in, 4, 3, 35)
    assert tconv.flops() == 2 * (R * 4 * 35 * 3 + tconv.n_slots * 35 * 3)


def test_rows_in_any_order(small_hierarchy, bucketing):
    """Pair lists whose rows are not numbered by size (buckets need a permutation) still match."""
    from types import SimpleNamespace

    lv = small_hierarchy.levels[0]
    perm = np.random.default_rng(0).permutation(lv.n_out)
    inv = np.argsort(perm)  # old centre id -> new row
    shuffled = SimpleNamespace(pool_idx=lv.pool_idx[perm], pool_mask=lv.pool_mask[perm], n_out=lv.n_out, n_in=lv.n_in,
                               unpool_idx=inv[lv.unpool_idx], unpool_slot=lv.unpool_slot, unpool_mask=lv.unpool_mask)
    conv = _randomise(VCConv(shuffled.pool_idx, shuffled.pool_mask, lv.n_in, 3, 4, 5)).double()
    assert not conv.in_order or len(conv.buckets) == 1
    x = torch.randn(lv.n_in, 2, 3, dtype=torch.float64, requires_grad=True)
    _check(lambda x: conv(x).transpose(0, 1),
           lambda x: ref.conv(x.transpose(0, 1), shuffled, conv.padded(conv.coeff), conv.basis, conv.bias),
           [conv.coeff, conv.basis, conv.bias], x)
    down = _randomise(ResidualDown(shuffled.pool_idx, shuffled.pool_mask, lv.n_in, 3, 2)).double()
    _check(lambda x: down(x).transpose(0, 1),
           lambda x: ref.residual_down(x.transpose(0, 1), shuffled, down.padded(down.rho), down.mix),
           [down.rho, down.mix], x)
    tconv = _randomise(VCConvTranspose(shuffled.pool_idx, shuffled.pool_mask, lv.n_in, 4, 3, 5)).double()
    z = torch.randn(lv.n_out, 2, 4, dtype=torch.float64, requires_grad=True)
    _check(lambda z: tconv(z).transpose(0, 1),
           lambda z: ref.conv_transpose(z.transpose(0, 1), shuffled, tconv.padded(tconv.coeff), tconv.basis, tconv.bias),
           [tconv.coeff, tconv.basis, tconv.bias], z)
    up = _randomise(ResidualUp(shuffled.pool_idx, shuffled.pool_mask, lv.n_in, 4, 3)).double()
    _check(lambda z: up(z).transpose(0, 1),
           lambda z: ref.residual_up(z.transpose(0, 1), shuffled, up.padded(up.rho), up.mix), [up.rho, up.mix], z)


def test_forced_buckets_split_rows(small_hierarchy, bucketing):
    lv = small_hierarchy.levels[0]
    conv = VCConv(lv.pool_idx, lv.pool_mask, lv.n_in, 3, 4, 5)
    assert (len(conv.buckets) > 1) == (bucketing == "buckets")


def test_buckets_cover_every_row_once():
    from spectralmesh.nn.vcconv import plan_buckets

    rng = np.random.default_rng(0)
    counts = np.r_[rng.integers(15, 24, 3000), [27, 26, 10]]
    buckets = plan_buckets(counts)
    rows = np.concatenate(buckets)
    assert sorted(rows.tolist()) == list(range(len(counts)))
    padded = sum(len(b) * counts[b].max() for b in buckets)
    assert padded < 0.9 * len(counts) * counts.max()  # less padding than one bucket
    assert len(plan_buckets(np.full(50, 7))) == 1


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("batch", [1, 3, 5])
def test_small_inference_takes_sparse_products_with_the_same_sums(small_hierarchy, dtype, batch):
    """With the cache on, inference on <= FOLD_MAX_BATCH meshes sums a transposed layer's slot rows
    and the up residual as sparse products of cached matrices; they equal the per-bucket index_add
    of training (float64 to 1e-12, float32 to 1e-6) and follow a weight change; a larger batch or
    the cache off never takes them."""
    from spectralmesh.nn import vcconv

    lv = small_hierarchy.levels[1]
    torch.manual_seed(3)
    blk = _randomise(UpBlock(lv, 5, 3, activation=True, n_basis=6)).to(dtype).eval()
    z = torch.randn(lv.n_out, batch, 5, dtype=dtype)
    tol = dict(rtol=1e-12, atol=1e-12) if dtype == torch.float64 else dict(rtol=1e-6, atol=1e-6)
    calls = []
    orig = VCConvTranspose.scatter_sum, ResidualUp.weight_matrix
    VCConvTranspose.scatter_sum = lambda self, u: calls.append("scatter") or orig[0](self, u)
    ResidualUp.weight_matrix = lambda self, d: calls.append("residual") or orig[1](self, d)
    try:
        for cache in (False, True):
            inference_cache(blk, cache)
            for step in range(2):
                with torch.enable_grad():
                    ref = blk(z).detach()
                with torch.no_grad():
                    got = blk(z)
                torch.testing.assert_close(got, ref, **tol)
                with torch.no_grad():
                    blk.conv.coeff.mul_(-0.7)
                    blk.res.rho.add_(0.25)
            small = cache and batch <= vcconv.FOLD_MAX_BATCH
            assert sorted(set(calls)) == (["residual", "scatter"] if small else []), (cache, calls)
            calls.clear()
    finally:
        VCConvTranspose.scatter_sum, ResidualUp.weight_matrix = orig
