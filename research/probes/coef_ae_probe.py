"""Probe (issue 27, item 2): does a nonlinear autoencoder in a band's principal-coefficient space beat
the band's PCA of the same code size on held-out meshes?

The band's Euclidean displacements (eq. 5) of a prepared directory's splits; the first MMAX
principal directions of the (first NTRAIN) training meshes; an MLP autoencoder on the whitened
coefficients whose code is the first K coefficients plus an MLP correction and whose decoder is the
identity onto those K coefficients plus an MLP onto all MMAX (last layers zero: it starts as the
PCA model of K components). L1 of the displacements (aligned cube units, x1e-3 as printed) on the
train / val / test splits every 250 steps, beside PCA with K, 64, 128, 256 and MMAX components.

    NTRAIN=2550 MMAX=512 BATCH=64 python -m research.probes.coef_ae_probe PREPARED high 32 STEPS LR
    (positional: prepared dir, band, K, steps [3000], lr [3e-4], code weight decay [0])

The logs in docs/evaluation/learning_curve/probe/ came from this script (their names give n and lr).
"""
import sys, time, math, torch
from spectralmesh.train.loop import band_displacements
torch.manual_seed(0)
prep = sys.argv[1]; band = sys.argv[2] if len(sys.argv) > 2 else "high"
K = int(sys.argv[3]) if len(sys.argv) > 3 else 32
steps = int(sys.argv[4]) if len(sys.argv) > 4 else 3000
import os
NT = int(os.environ.get("NTRAIN", "0")); MMAX = int(os.environ.get("MMAX", "512"))
E = {}
for s_ in ("train", "val", "test"):
    e = band_displacements(prep, s_)[band]
    E[s_] = e.reshape(e.shape[0], -1).double()
if NT: E["train"] = E["train"][:NT]
mean = E["train"].mean(0)
Y = {s: (e - mean) for s, e in E.items()}
n = len(Y["train"])
U, S, Vt = torch.linalg.svd(Y["train"], full_matrices=False)
keep = S > S[0] * 1e-6
keep[MMAX:] = False
Vt, S = Vt[keep], S[keep]
M = Vt.shape[0]
sig = S / math.sqrt(n - 1)
def err(s, Yh): return float((Yh - Y[s]).abs().mean())
def pca(s, k):
    V = Vt[:k]; return (Y[s] @ V.T) @ V
print(f"{band}: n={n} D={Y['train'].shape[1]} span={M}")
for k in sorted({K, 64, 128, 256, M}):
    print(f"  pca{k}: train {err('train', pca('train',k))*1e3:.5f} val {err('val', pca('val',k))*1e3:.5f} test {err('test', pca('test',k))*1e3:.5f}")
print(f"  mean: val {float(Y['val'].abs().mean())*1e3:.5f}")
C = {s: (Y[s] @ Vt.T / sig).float() for s in Y}  # whitened coefficients
Vf = (Vt.T * sig).float()  # (D, M): coeffs -> displacement
Yf = {s: y.float() for s, y in Y.items()}
class AE(torch.nn.Module):
    def __init__(s, M, K, H=512):
        super().__init__()
        s.K = K
        s.enc = torch.nn.Sequential(torch.nn.Linear(M, H), torch.nn.GELU(), torch.nn.Linear(H, H), torch.nn.GELU(), torch.nn.Linear(H, K))
        s.dec = torch.nn.Sequential(torch.nn.Linear(K, H), torch.nn.GELU(), torch.nn.Linear(H, H), torch.nn.GELU(), torch.nn.Linear(H, M))
        for m in (s.enc[-1], s.dec[-1]):
            torch.nn.init.zeros_(m.weight); torch.nn.init.zeros_(m.bias)
    def forward(s, c):
        z = c[:, :s.K] + s.enc(c)
        out = s.dec(z)
        out = out + torch.nn.functional.pad(z, (0, out.shape[1] - s.K))
        return out, z
ae = AE(M, K)
opt = torch.optim.Adam(ae.parameters(), lr=float(sys.argv[5]) if len(sys.argv) > 5 else 3e-4)
wd = float(sys.argv[6]) if len(sys.argv) > 6 else 0.0
t0 = time.time()
best = (1e9, 0)
for it in range(steps + 1):
    if it % 250 == 0:
        with torch.no_grad():
            r = {s: err(s, (ae(C[s])[0] @ Vf.T).double()) for s in ("train", "val", "test")}
        best = min(best, (r["val"], it))
        print(f"  it {it}: train {r['train']*1e3:.5f} val {r['val']*1e3:.5f} test {r['test']*1e3:.5f} ({time.time()-t0:.0f}s)", flush=True)
    idx = torch.randint(0, n, (int(os.environ.get('BATCH', '32')),))
    out, z = ae(C["train"][idx])
    loss = ((out @ Vf.T) - Yf["train"][idx]).abs().mean() + wd * z.pow(2).mean()
    opt.zero_grad(); loss.backward(); opt.step()
print("best val", best)
