"""How much the studio's slider move varies on this machine (issue 28, item 3; BENCHMARKS.md).

    python -m research.probes.studio_rounds MODEL rounds CLIENT   # process | thread
    python -m research.probes.studio_rounds MODEL threads

``rounds``: one studio on MODEL (graph paths run, as ``bench studio --run-idle``; 1 thread), four
rounds of 40 slider moves from a page client (``bench studio``'s), alternating the interpreter's
switch interval between 5 ms (the default) and 0.5 ms; prints each round's median move and network
time. ``threads``: the decode called directly (``StudioState.render``, no server), 40 moves in the
main thread and then in a new thread, three times.
"""
import statistics
import sys
import threading

import torch

from spectralmesh.apps.model import MeshModel
from spectralmesh.bench.studio import _moves, run_idle_paths
from spectralmesh.spectral.threads import numpy_blas_threads
from spectralmesh.studio.server import Studio
from spectralmesh.studio.state import StudioState

torch.set_num_threads(1)
model = run_idle_paths(MeshModel.load(sys.argv[1]), True)
mode = sys.argv[2]


def direct(res: list) -> None:
    tm = []
    for i in range(40):
        st.set_slider(st.low_band, 0, round(((i % 21) - 10) * 0.1 + 0.05, 2))
        tm.append(st.render().timings["network_ms"])
    res.append(statistics.median(tm[3:]))


with numpy_blas_threads(1):
    st = StudioState(model, out="/nonexistent-studio-rounds")
    if mode == "threads":
        for _ in range(3):
            r: list = []
            direct(r)
            t = threading.Thread(target=direct, args=(r,))
            t.start()
            t.join()
            print(f"network: main thread {r[0]:.1f} ms, new thread {r[1]:.1f} ms", flush=True)
    else:
        client = sys.argv[3]
        studio = Studio(st, port=0)
        studio.wait_rendered(0, timeout=60)
        res: dict = {}
        try:
            for _ in range(4):
                for si in (0.005, 0.0005):
                    sys.setswitchinterval(si)
                    lat, parts = _moves(studio, 40, client)
                    res.setdefault(si, []).append((statistics.median(lat),
                                                   statistics.median(p["network_ms"] for p in parts)))
        finally:
            studio.stop()
        for si, v in res.items():
            print(f"client {client}, switch interval {si * 1e3:g} ms: move/network per round "
                  f"{[f'{a:.1f}/{b:.1f}' for a, b in v]}; median move {statistics.median(a for a, _ in v):.1f} ms")
