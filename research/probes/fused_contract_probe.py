"""How fast can vcConv's gather-contract go on this CPU? A hand-written AVX2 kernel against PyTorch's
``index_select`` + ``bmm`` (issue 28, item 6; BENCHMARKS.md).

The product that dominates a training step: for every output vertex ``v`` of the busiest encoder
block, ``t[v, j, m] = sum_p x[idx[v, p], j] * A[v, p, m]`` (the gathered neighbours times the pair
coefficients; 798 vertices, 25 pairs, 35 basis functions, ``j`` = batch x channels). The kernel below
gathers the neighbour rows as it goes (no gathered copy) and keeps a 16 x 5 block of ``t`` in ten
AVX2 registers. It is compiled here with the system's gcc (``-O3 -march=native -fopenmp``) into a
temporary folder and called through ctypes. An experiment, not part of the package:

    python -m research.probes.fused_contract_probe

It prints, for 1 and 2 threads and for the training shape (batch 16 x 32 channels) and the studio's
(batch 1 x 64 channels), the time and GFLOP/s of both and their largest relative difference.
"""
import ctypes
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

SOURCE = r"""
#include <stdint.h>
#include <immintrin.h>
/* t[v, j, m] = sum_p x[idx[v,p], j] * A[v,p,m];  x (n_in, J), idx (R, K), A (R, K, M), t (R, J, M); J % 16 == 0, M % 5 == 0 */
void gather_contract(const float *x, const int64_t *idx, const float *A, float *t,
                     int R, int K, int J, int M) {
  #pragma omp parallel for schedule(static)
  for (int v = 0; v < R; v++) {
    const int64_t *iv = idx + (int64_t)v * K;
    const float *Av = A + (int64_t)v * K * M;
    float *tv = t + (int64_t)v * J * M;
    for (int jb = 0; jb < J; jb += 16) {
      for (int mb = 0; mb < M; mb += 5) {
        __m256 c00 = _mm256_setzero_ps(), c01 = _mm256_setzero_ps();
        __m256 c10 = _mm256_setzero_ps(), c11 = _mm256_setzero_ps();
        __m256 c20 = _mm256_setzero_ps(), c21 = _mm256_setzero_ps();
        __m256 c30 = _mm256_setzero_ps(), c31 = _mm256_setzero_ps();
        __m256 c40 = _mm256_setzero_ps(), c41 = _mm256_setzero_ps();
        for (int p = 0; p < K; p++) {
          const float *row = x + iv[p] * J + jb;
          const float *a = Av + p * M + mb;
          __m256 r0 = _mm256_loadu_ps(row), r1 = _mm256_loadu_ps(row + 8);
          __m256 s;
          s = _mm256_broadcast_ss(a + 0); c00 = _mm256_fmadd_ps(s, r0, c00); c01 = _mm256_fmadd_ps(s, r1, c01);
          s = _mm256_broadcast_ss(a + 1); c10 = _mm256_fmadd_ps(s, r0, c10); c11 = _mm256_fmadd_ps(s, r1, c11);
          s = _mm256_broadcast_ss(a + 2); c20 = _mm256_fmadd_ps(s, r0, c20); c21 = _mm256_fmadd_ps(s, r1, c21);
          s = _mm256_broadcast_ss(a + 3); c30 = _mm256_fmadd_ps(s, r0, c30); c31 = _mm256_fmadd_ps(s, r1, c31);
          s = _mm256_broadcast_ss(a + 4); c40 = _mm256_fmadd_ps(s, r0, c40); c41 = _mm256_fmadd_ps(s, r1, c41);
        }
        float buf[5][16];
        _mm256_storeu_ps(buf[0], c00); _mm256_storeu_ps(buf[0] + 8, c01);
        _mm256_storeu_ps(buf[1], c10); _mm256_storeu_ps(buf[1] + 8, c11);
        _mm256_storeu_ps(buf[2], c20); _mm256_storeu_ps(buf[2] + 8, c21);
        _mm256_storeu_ps(buf[3], c30); _mm256_storeu_ps(buf[3] + 8, c31);
        _mm256_storeu_ps(buf[4], c40); _mm256_storeu_ps(buf[4] + 8, c41);
        for (int jj = 0; jj < 16; jj++)
          for (int mi = 0; mi < 5; mi++) tv[(int64_t)(jb + jj) * M + mb + mi] = buf[mi][jj];
      }
    }
  }
}
"""


def build(folder: Path) -> ctypes.CDLL:
    src, lib = folder / "fused.c", folder / "fused.so"
    src.write_text(SOURCE)
    subprocess.run(["gcc", "-O3", "-march=native", "-fopenmp", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    return ctypes.CDLL(str(lib))


def median_ms(fn, n: int = 11) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3


def main() -> int:
    if sys.platform != "linux":
        print("this probe builds with gcc on Linux")
        return 2
    omp = ctypes.CDLL("libgomp.so.1")
    with tempfile.TemporaryDirectory() as tmp:
        lib = build(Path(tmp))
        R, K, M, n_in = 798, 25, 35, 3089
        for label, J in (("training, batch 16 x 32 channels", 16 * 32), ("studio, batch 1 x 64 channels", 64)):
            g = torch.Generator().manual_seed(0)
            x, idx = torch.randn(n_in, J, generator=g), torch.randint(0, n_in, (R, K), generator=g)
            A, out = torch.randn(R, K, M, generator=g), torch.empty(R, J, M)
            flops = 2 * R * K * J * M

            def torch_path():
                return torch.bmm(x.index_select(0, idx.reshape(-1)).view(R, K, J).transpose(1, 2), A)

            def fused():
                lib.gather_contract(ctypes.c_void_p(x.data_ptr()), ctypes.c_void_p(idx.data_ptr()),
                                    ctypes.c_void_p(A.data_ptr()), ctypes.c_void_p(out.data_ptr()), R, K, J, M)
                return out

            for threads in (1, 2):
                torch.set_num_threads(threads)
                omp.omp_set_num_threads(threads)
                ref, got = torch_path(), fused()
                err = float((ref - got).abs().max() / ref.abs().max())
                tt, tf = median_ms(torch_path), median_ms(fused)
                print(f"{label}, {threads} thread(s): index_select + bmm {tt:.2f} ms ({flops / tt / 1e6:.0f} GFLOP/s); "
                      f"fused AVX2 {tf:.2f} ms ({flops / tf / 1e6:.0f} GFLOP/s); {tt / tf:.1f}x; "
                      f"largest relative difference {err:.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
