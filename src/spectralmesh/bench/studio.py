"""Studio latency: one band-slider move -> decoded, assembled mesh at the page (paper 7.3).

On a trained model (default ``runs/studio_model``: the 11,248-vertex ICT head, k = 500):

- ``move``: ``--moves`` slider moves sent to a running studio over viser's websocket by a
  Python client that speaks the page's protocol, one at a time; the time from sending the
  slider message to receiving the mesh's new vertices (median, p95), and the server's
  breakdown of each move: network decode (``MeshModel.decode_features``), inverse
  representation (the DR inverse of the high band, section 4.5), eq. 9 assembly, and transfer
  (queueing and flushing the vertices). The browser's own drawing is not included. The client
  runs in a process of its own, as a browser does (``--client process``, the default);
  ``--client thread`` runs it in this process, where its decoding of every message the server
  sends shares the interpreter lock with the studio's decode.
- ``decode``: the same chain called directly (no server), for comparison.
- ``assembly``: eq. 9 for one mesh with the numpy path the pipeline used before and with the
  single-mesh path of :mod:`spectralmesh.spectral.bands` (float64 as the pipeline calls it,
  and float32), and split + assembly per mesh (the ``bench spectral`` figure).

Each thread count of ``--thread-counts`` is measured (torch and BLAS threads).
"""
from __future__ import annotations

import statistics
import threading
import time
from pathlib import Path

import numpy as np

from ..errors import SpectralMeshError
from ..spectral.bands import DEFAULT_K
from .common import record, time_it

DEFAULT_MODEL = "runs/demo/model_gamma1"
#: ``--quick``: 3 moves, 2 timed assemblies, 1 thread (on a tiny model of its own with --make-model)
QUICK = {"moves": 3, "repeats": 2, "thread_counts": "1"}
#: ``bench all``: train a small model first when there is none
ALL = {"make_model": True}
#: options naming files this benchmark reads (never its --json output: cli.bench.json_output)
INPUTS = ("model",)
#: the model --make-model trains: (ICT heads, k, preset, epochs), normally and with --quick
MADE_MODEL = {False: (30, DEFAULT_K, "quick", 3), True: (8, 30, "tiny", 1)}
#: where the page client of the ``move`` measurement runs
CLIENTS = ("process", "thread")
MESH_NODE = "/studio/mesh"


def add_arguments(p) -> None:
    p.add_argument("--model", default=DEFAULT_MODEL, help="trained model directory (default: the demo's)")
    p.add_argument("--make-model", action="store_true",
                   help="if --model does not exist, train a small ICT head model in a temporary folder first "
                        "(30 heads, k = 500, quick preset, 3 epochs; with --quick 8 heads, k = 30, tiny, 1 epoch); "
                        "bench all does")
    p.add_argument("--moves", type=int, default=100, help="slider moves per measurement")
    p.add_argument("--repeats", type=int, default=30, help="timed runs of the assembly (median)")
    p.add_argument("--thread-counts", default="1,2", help="torch/BLAS thread counts to measure")
    p.add_argument("--client", choices=CLIENTS, default="process",
                   help="where the page client runs: a process of its own, as a browser (default), or a thread "
                        "of the benchmark's process, sharing the interpreter lock with the studio")
    p.add_argument("--run-idle", action="store_true",
                   help="run the graph paths even where the weights leave them idle (a model that kept its "
                        "closed-form start): what the decode of a model with trained graph decoders costs")


def _stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, dtype=np.float64)
    return {"median_ms": round(float(np.median(a)), 2), "p95_ms": round(float(np.percentile(a, 95)), 2),
            "min_ms": round(float(a.min()), 2)}


class PageClient:
    """A websocket client speaking viser's page protocol (what the browser page speaks): sends GUI
    updates (msgpack), drains what the server sends, counts frames, and, given ``mesh_name``, sets
    ``got`` when a window carrying new vertices of that scene node arrives. Used by this benchmark
    and by the studio's server tests (tests/workflows/test_studio_server.py)."""

    def __init__(self, port: int, mesh_name: str | None = None, open_timeout: float = 30):
        import msgspec
        import viser
        import zstandard
        from websockets.sync.client import connect

        self._decode = msgspec.msgpack.decode
        self._encode = msgspec.msgpack.encode
        self._z = zstandard.ZstdDecompressor()
        self.mesh_name = mesh_name
        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None,
                          open_timeout=open_timeout)
        self.got = threading.Event()
        self.frames = 0
        self.closed = False
        self._t = threading.Thread(target=self._drain, daemon=True)
        self._t.start()
        # viser counts a client as connected after its first camera report
        self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 3.0],
                   "fov": 0.6, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
                   "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 0.0, 1.0]})

    def _drain(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            for raw in self.ws:
                self.frames += 1
                if self.mesh_name is not None and self._carries_mesh(raw):
                    self.got.set()
        except (ConnectionClosed, OSError):  # the server went away: the end of the stream, not a fault
            pass
        finally:
            self.closed = True

    def _carries_mesh(self, raw) -> bool:
        if not isinstance(raw, bytes) or len(raw) < 16:
            return False
        n = int.from_bytes(raw[8:16], "little")
        inner = self._decode(self._z.decompress(raw[16:16 + n]))
        return any(isinstance(m, dict) and m.get("type") == "SceneNodeUpdateMessage"
                   and m.get("name") == self.mesh_name and "vertices" in m.get("updates", {})
                   for m in inner.get("messages", ()))

    def update(self, uuid: str, value) -> None:
        """What the page sends when a widget changes."""
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def send(self, msg) -> None:
        self.ws.send(self._encode(msg))

    def close(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            self.ws.close()
        except (ConnectionClosed, OSError):  # already closed by the server
            pass


def _wait_registered(studio, page_ready, end: float) -> None:
    """Wait until the page client got its first frames (``page_ready()``) and the studio counts it."""
    while not studio.state.mesh_ids() or not page_ready():
        if time.monotonic() > end:
            raise RuntimeError("the studio page client got no frames")
        time.sleep(0.05)
    while not studio.server.get_clients():
        if time.monotonic() > end:
            raise RuntimeError("the studio did not register the page client")
        time.sleep(0.05)


def _slider_value(i: int) -> float:
    return round(((i % 21) - 10) * 0.1 + 0.05, 2)


def page_moves(page: PageClient, slider: str, n: int, after_each=None, current: float | None = None) -> list[float]:
    """``n`` slider moves, one at a time: ms from sending each to the page receiving new vertices.
    Consecutive values differ, and the first differs from the slider's ``current`` value (a value
    the slider already has changes nothing, so the page would get no vertices)."""
    lat = []
    shift = 1 if current is not None and _slider_value(0) == round(float(current), 2) else 0
    for i in range(n):
        page.got.clear()
        t0 = time.perf_counter()
        page.send({"type": "GuiUpdateMessage", "uuid": slider, "updates": {"value": _slider_value(i + shift)}})
        if not page.got.wait(30):
            raise RuntimeError("no vertices reached the page client within 30 s")
        lat.append((time.perf_counter() - t0) * 1e3)
        if after_each is not None:
            after_each()
    return lat


WARMUP_MOVES = 3


def _moves(studio, n: int, client: str = "process") -> tuple[list[float], list[dict]]:
    st = studio.state
    handle = studio.sliders[st.low_band][0]
    slider, current = handle._impl.uuid, float(handle.value)
    end = time.monotonic() + 60
    if client == "process":
        return _moves_other_process(studio, slider, n, end, current)
    page = PageClient(studio.port, MESH_NODE)
    try:
        _wait_registered(studio, lambda: page.frames > 0, end)
        parts: list[dict] = []

        def rendered() -> None:  # the server's breakdown of the move just seen
            if not studio.wait_rendered(st.last.serial - 1, timeout=30):
                raise RuntimeError("the studio did not render the move")
            parts.append(dict(studio.timings[-1]))

        lat = page_moves(page, slider, n + WARMUP_MOVES, rendered, current)
        return lat[WARMUP_MOVES:], parts[WARMUP_MOVES:]
    finally:
        page.close()


def _moves_other_process(studio, slider: str, n: int, end: float, current: float) -> tuple[list[float], list[dict]]:
    """The moves sent by a page client in a new Python process (``client_main``), like a browser."""
    import json
    import subprocess
    import sys

    before = studio.frames
    proc = subprocess.Popen([sys.executable, "-m", "spectralmesh.bench.studio", str(studio.port), slider,
                             str(n + WARMUP_MOVES), repr(current)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        ready = threading.Event()
        lines: list[str] = []

        def read() -> None:
            for line in proc.stdout:
                lines.append(line)
                ready.set()

        threading.Thread(target=read, daemon=True).start()
        _wait_registered(studio, ready.is_set, end)
        proc.stdin.write("go\n")
        proc.stdin.flush()
        if proc.wait(timeout=max(60.0, 5.0 * (n + WARMUP_MOVES))) != 0:
            raise RuntimeError(f"the page client process exited with code {proc.returncode}")
        end = time.monotonic() + 5
        while not (lines and lines[-1].startswith("[")) and time.monotonic() < end:
            time.sleep(0.02)  # the reader thread takes the last line
        lat = json.loads(lines[-1])
        if not studio.wait_rendered(studio.state.last.serial - 1, timeout=30):
            raise RuntimeError("the studio did not finish the last move")
    finally:
        if proc.poll() is None:
            proc.kill()
    frames = studio.frames - before
    if frames < n + WARMUP_MOVES:
        raise RuntimeError(f"the studio rendered {frames} frames for {n + WARMUP_MOVES} moves")
    parts = [dict(t) for t in list(studio.timings)[-n:]]
    return lat[WARMUP_MOVES:], parts


def client_main(argv: list[str]) -> int:
    """The page client process: PORT SLIDER_UUID MOVES CURRENT_VALUE. Prints ``ready`` once frames arrive, waits
    for a line on stdin, makes the moves and prints their latencies (ms) as one JSON line."""
    import json
    import sys

    port, slider, n, current = int(argv[0]), argv[1], int(argv[2]), float(argv[3])
    page = PageClient(port, MESH_NODE)
    try:
        end = time.monotonic() + 60
        while page.frames == 0:
            if time.monotonic() > end:
                return 1
            time.sleep(0.05)
        print("ready", flush=True)
        sys.stdin.readline()
        print(json.dumps(page_moves(page, slider, n, current=current)), flush=True)
        return 0
    finally:
        page.close()


def missing_model_message(model: str) -> str:
    """The one line for a --model that does not exist."""
    return (f"--model {model}: no such model directory (`make demo` trains {DEFAULT_MODEL}, --model names another "
            "trained model, --make-model trains a small one first)")


def make_model(root: Path, quick: bool) -> Path:
    """A small ICT head model under ``root`` (data, prepared directory, model; see MADE_MODEL)."""
    from ..data.ict_dataset import build_ict_dataset
    from ..prepare import prepare
    from ..train import train

    n, k, preset, epochs = MADE_MODEL[bool(quick)]
    data = build_ict_dataset(root / "data", n=n, seed=0, progress=False)
    prep = prepare(data, root / "prep", k=k, progress=False, say=lambda s: None)
    train(prep, root / "model", preset=preset, epochs=epochs, device="cpu", progress=False, log=lambda s: None)
    return root / "model"


def run_idle_paths(model, on: bool):
    """``model`` (a loaded MeshModel) with every graph path run when ``on`` (``--run-idle``):
    ``MeshModel.load`` skips the paths the weights leave idle (exact), which a model with trained
    graph decoders cannot; this times what such a model costs."""
    if on:
        model.net.module.skip_idle(False)
    return model


def run(args) -> list[dict]:
    import tempfile

    if Path(args.model).is_dir():
        return _run(args, args.model)
    if not args.make_model:
        raise SpectralMeshError(missing_model_message(args.model))
    with tempfile.TemporaryDirectory() as tmp:
        model = make_model(Path(tmp), getattr(args, "quick", False))
        recs = _run(args, model)
    for r in recs:
        r["model"] = f"made by --make-model ({MADE_MODEL[bool(getattr(args, 'quick', False))]})"
    return recs


def _run(args, model_dir) -> list[dict]:
    import torch

    from ..apps.model import MeshModel
    from ..spectral import BandSplitter
    from ..spectral.threads import numpy_blas_threads
    from ..studio.server import Studio
    from ..studio.state import StudioState

    recs: list[dict] = []
    run_idle = bool(getattr(args, "run_idle", False))
    model = run_idle_paths(MeshModel.load(model_dir), run_idle)
    pipe = model.pipeline
    n = model.n_vertices
    k = int(pipe.cuts[-1]) if pipe.cuts else None
    counts = [int(x) for x in str(args.thread_counts).split(",") if x.strip()]
    base = {"model": str(model_dir), "gamma": model.gamma, "client": getattr(args, "client", "process"),
            "graph_paths": "all run" if run_idle else "idle ones skipped"}

    for threads in counts:
        torch.set_num_threads(threads)
        with numpy_blas_threads(threads):
            # ---- single-mesh assembly (eq. 9): the numpy path the pipeline took, and the fast path
            if pipe.cuts:
                rng = np.random.default_rng(0)
                for dtype in (np.float64, np.float32):
                    P = (pipe.mean + 0.01 * rng.standard_normal(pipe.mean.shape)).astype(dtype)
                    for label, mode in (("before: numpy", "numpy"), ("after: single-mesh path", "auto")):
                        bs = BandSplitter(pipe.basis, pipe.cuts, pipe.mean, narrow=mode)
                        parts = bs.split(P)
                        sec, _ = time_it(lambda: bs.assemble(parts), repeats=args.repeats, warmup=2)
                        sa, _ = time_it(lambda: bs.assemble(bs.split(P)), repeats=args.repeats, warmup=2)
                        err = float(np.abs(bs.assemble(parts) - P).max())
                        recs.append(record("single-mesh assembly", f"{label} {np.dtype(dtype).name}", n, sec,
                                           args.repeats, k=k, threads=threads, assembly_ms=round(sec * 1e3, 3),
                                           split_assembly_ms=round(sa * 1e3, 3), round_trip_err=err, **base))

            # ---- the decode chain called directly
            st = StudioState(model, out="/nonexistent-studio-bench-exports")
            tm = []
            for i in range(min(args.moves, 30) + 2):
                st.set_slider(st.low_band, 0, round(((i % 21) - 10) * 0.1 + 0.05, 2))
                d = st.render()
                if i >= 2:
                    tm.append(d.timings)
            tot = [t["network_ms"] + t["inverse_ms"] + t["assembly_ms"] for t in tm]
            recs.append(record("decode", "decode_features + inverse + eq. 9 (no server)", n,
                               statistics.median(tot) / 1e3, len(tot), k=k, threads=threads, **_stats(tot),
                               network_ms=round(statistics.median(t["network_ms"] for t in tm), 2),
                               inverse_ms=round(statistics.median(t["inverse_ms"] for t in tm), 2),
                               assembly_ms=round(statistics.median(t["assembly_ms"] for t in tm), 3), **base))

            # ---- slider move -> vertices at the page, through the running studio
            studio = Studio(st, port=0)
            try:
                if not studio.wait_rendered(0, timeout=60):
                    raise RuntimeError("the studio did not render")
                lat, parts = _moves(studio, args.moves, getattr(args, "client", "process"))
            finally:
                studio.stop()
            med = {key: round(statistics.median(p[key] for p in parts), 3)
                   for key in ("network_ms", "inverse_ms", "assembly_ms", "transfer_ms", "total_ms")}
            p95 = {f"{key}_p95": round(float(np.percentile([p[key] for p in parts], 95)), 2)
                   for key in ("network_ms", "inverse_ms", "assembly_ms", "transfer_ms", "total_ms")}
            recs.append(record("move", "slider move -> vertices at the page (websocket)", n,
                               statistics.median(lat) / 1e3, len(lat), k=k, threads=threads, **_stats(lat),
                               server=med, **p95, **base))
    return recs


if __name__ == "__main__":
    import sys

    raise SystemExit(client_main(sys.argv[1:]))
