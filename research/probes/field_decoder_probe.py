"""Probe (issue 27, item 2): a per-vertex ("field") decoder for a band's detail.

The question: can a decoder that reads the code *and the vertex position* carry, with K numbers,
what the band's PCA of K components cannot? The generator's wrinkles are cosines of a position
along a rotated, shifted axis (docs/data_ict_multi.md, D1): their phase, wavelength, angle and
offset enter non-linearly, which a decoder evaluated per vertex can in principle express.

Model (the start is the band's PCA of K components, exactly):

    c      = whitened coefficients of the band's displacement on its first MMAX principal directions
    z      = c[:K] + E(c)                             E: MLP, last layer 0
    d(v)   = V_K(v) diag(sigma_K) z + F(z, g(x_v))    F: FiLM MLP on Fourier features g of the
                                                      mean-mesh position x_v, last layer 0

F: h <- GELU((W h) * (1 + S_l m) + B_l m), m = MLP(z), g(x) = [sin 2 pi x B, cos 2 pi x B] with
B ~ N(0, FREQ^2) (3 x NFEAT). Trained on random vertex subsets (VERTS per mesh, BATCH meshes per
step; F's output is scaled by the RMS of the PCA-K residual on the training meshes), L1 of the displacements (eq. 7's L1, aligned cube units); val L1 at every EVAL steps on
every vertex; the best-val state scored on the test split. Printed x1e-3, beside PCA with K and
MMAX components and the per-vertex mean.

    NTRAIN=2550 python -m research.probes.field_decoder_probe PREPARED [band high] [K 32] [steps 2000] [lr 1e-3]
    (environment: MMAX 512, BATCH 16, VERTS 1024, FREQ 8, NFEAT 128, WIDTH 128, DEPTH 3, EVAL 250,
    EVAL_VERTS 4096: the monitoring L1 on a fixed random vertex subset; the test L1 on every vertex)

The logs in docs/evaluation/learning_curve/probe/ came from this script (field_*.log).
"""
import math
import os
import sys
import time

import torch

from spectralmesh.features import FeaturePipeline
from spectralmesh.train.loop import band_displacements

env = lambda k, d: type(d)(os.environ.get(k, d))  # noqa: E731
torch.manual_seed(0)
prep = sys.argv[1]
band = sys.argv[2] if len(sys.argv) > 2 else "high"
K = int(sys.argv[3]) if len(sys.argv) > 3 else 32
steps = int(sys.argv[4]) if len(sys.argv) > 4 else 2000
lr = float(sys.argv[5]) if len(sys.argv) > 5 else 1e-3
NT, MMAX, BATCH, VERTS = env("NTRAIN", 0), env("MMAX", 512), env("BATCH", 16), env("VERTS", 1024)
FREQ, NFEAT, WIDTH, DEPTH, EVAL = env("FREQ", 8.0), env("NFEAT", 128), env("WIDTH", 128), env("DEPTH", 3), env("EVAL", 250)
EVAL_VERTS = env("EVAL_VERTS", 4096)
torch.set_num_threads(env("THREADS", 2))

E = {s: band_displacements(prep, s)[band].double() for s in ("train", "val", "test")}
if NT:
    E["train"] = E["train"][:NT]
n, N, _ = E["train"].shape
mean = E["train"].mean(0)
Y = {s: (e - mean) for s, e in E.items()}
_, S, Vt = torch.linalg.svd(Y["train"].reshape(n, -1), full_matrices=False)
keep = S > S[0] * 1e-6
keep[MMAX:] = False
Vt, S = Vt[keep], S[keep]
M = Vt.shape[0]
sig = S / math.sqrt(n - 1)
C = {s: (y.reshape(len(y), -1) @ Vt.T / sig).float() for s, y in Y.items()}  # whitened coefficients
VK = (Vt[:K].T * sig[:K]).float().reshape(N, 3, K)  # code -> displacement, per vertex
Yf = {s: y.float() for s, y in Y.items()}
X = torch.from_numpy(FeaturePipeline.load(prep).mean).float()  # (N, 3) mean mesh, model frame


def l1(s, D):
    return float((D - Yf[s]).abs().mean())


def pca(s, k):
    V = Vt[:k]
    return ((Y[s].reshape(len(Y[s]), -1) @ V.T) @ V).reshape(Y[s].shape).float()


print(f"{band}: n={n} N={N} span={M} K={K} steps={steps} lr={lr} batch={BATCH}x{VERTS} freq={FREQ} "
      f"feat={NFEAT} width={WIDTH} depth={DEPTH}")
for k in sorted({K, M}):
    print(f"  pca{k}: train {l1('train', pca('train', k)) * 1e3:.5f} val {l1('val', pca('val', k)) * 1e3:.5f} "
          f"test {l1('test', pca('test', k)) * 1e3:.5f}")
print(f"  mean: val {float(Y['val'].abs().mean()) * 1e3:.5f}", flush=True)


class Field(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("B", torch.randn(3, NFEAT) * FREQ)
        self.enc = torch.nn.Sequential(torch.nn.Linear(M, 512), torch.nn.GELU(), torch.nn.Linear(512, 512),
                                       torch.nn.GELU(), torch.nn.Linear(512, K))
        self.map = torch.nn.Sequential(torch.nn.Linear(K, 256), torch.nn.GELU(), torch.nn.Linear(256, 256), torch.nn.GELU())
        self.inp = torch.nn.Linear(2 * NFEAT, WIDTH)
        self.hid = torch.nn.ModuleList(torch.nn.Linear(WIDTH, WIDTH) for _ in range(DEPTH))
        self.film = torch.nn.ModuleList(torch.nn.Linear(256, 2 * WIDTH) for _ in range(DEPTH + 1))
        self.out = torch.nn.Linear(WIDTH, 3)
        for m in (self.enc[-1], self.out):
            torch.nn.init.zeros_(m.weight)
            torch.nn.init.zeros_(m.bias)

    def code(self, c):
        return c[:, :K] + self.enc(c)

    def decode(self, z, idx):
        """z (B, K), vertex indices idx (V,) -> displacements (B, V, 3)."""
        lin = torch.einsum("vck,bk->bvc", VK[idx], z)
        p = 2 * math.pi * X[idx] @ self.B
        g = torch.cat([p.sin(), p.cos()], -1)  # (V, 2F)
        m = self.map(z)  # (B, 256)
        layers = [self.inp, *self.hid]
        h = g.unsqueeze(0)
        for lay, film in zip(layers, self.film):
            s, b = film(m).chunk(2, -1)
            h = torch.nn.functional.gelu(lay(h) * (1 + s.unsqueeze(1)) + b.unsqueeze(1))
        return lin + RES * self.out(h)

    @torch.no_grad()
    def full(self, c, idx=None, chunk=8):
        idx = torch.arange(N) if idx is None else idx
        out = []
        for i in range(0, len(c), chunk):
            z = self.code(c[i:i + chunk])
            out.append(torch.cat([self.decode(z, idx[j:j + 4096]) for j in range(0, len(idx), 4096)], 1))
        return torch.cat(out)


def sub_l1(s, rows=None):
    """L1 on the monitoring vertex subset: the field decoder and the PCA of K components."""
    Yt = Yf[s][:rows][:, SUB]
    return float((f.full(C[s][:rows], SUB) - Yt).abs().mean()), float((pca(s, K)[:rows][:, SUB] - Yt).abs().mean())


RES = float((pca("train", K) - Yf["train"]).pow(2).mean().sqrt())  # output scale of F
SUB = torch.randperm(N, generator=torch.Generator().manual_seed(1))[:EVAL_VERTS]
f = Field()
opt = torch.optim.Adam(f.parameters(), lr=lr)
sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
t0 = time.time()
best = (float("inf"), 0, None)
for it in range(steps + 1):
    if it % EVAL == 0 or it == steps:
        (v, pv), (tr, ptr) = sub_l1("val"), sub_l1("train", 150)
        if v < best[0]:
            best = (v, it, {k: t.clone() for k, t in f.state_dict().items()})
        print(f"  it {it}: subset L1 train[:150] {tr * 1e3:.5f} (pca{K} {ptr * 1e3:.5f}) val {v * 1e3:.5f} "
              f"(pca{K} {pv * 1e3:.5f}) ({time.time() - t0:.0f}s)", flush=True)
    if it == steps:
        break
    bi = torch.randint(0, n, (BATCH,))
    vi = torch.randint(0, N, (VERTS,))
    z = f.code(C["train"][bi])
    loss = (f.decode(z, vi) - Yf["train"][bi][:, vi]).abs().mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    sched.step()
f.load_state_dict(best[2])
te = l1("test", f.full(C["test"]))
print(f"best subset val {best[0] * 1e3:.5f} at it {best[1]}; test (every vertex) {te * 1e3:.5f} "
      f"(pca{K} val {l1('val', pca('val', K)) * 1e3:.5f} test {l1('test', pca('test', K)) * 1e3:.5f})")
