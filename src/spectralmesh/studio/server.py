"""``spectralmesh studio``: a local web app over a trained model (viser GUI on a StudioState).

The page (viser's bundled three.js client, works offline) shows the current mesh smooth-shaded
with orbit/zoom, optionally as a heat map of the per-vertex change from the start mesh with a
colour bar (cube units or the data's units), and a panel with

* a mesh picker (files given, the model's training/test meshes, samples from the model);
* with ``--pose-map``, a pose panel: a folder per joint group (wrist, thumb, index, ... for a
  hand) with a slider per degree of freedom (degrees over its drawn range, starting at the rig's
  rest pose), a slider per phenotype and a "Rest pose" button; a move sets every band's code to
  the pose map's prediction and shows its decode (:meth:`StudioState.set_pose`), and the heat
  map then shows the change from the synthesised rest pose of the same phenotype;
* per band, sliders over the band's main code directions (in standard deviations of the
  training codes) with "resample" and "reset" -- multi-frequency editing (paper 7.3): the low
  band moves the overall shape, the high band the fine detail; the header states the
  Conditioning Factor gamma (section 5) that bounds how independent the two are;
* a two-face blend: meshes A and B, alpha (high band) and beta (low band) of eq. 10 (7.2; with
  three or more bands, ``prepare --bands``, a weight slider per middle band), the
  plain vertex interpolation of eq. 11 beside it for comparison, and detail transfer (A's low
  band with B's high band);
* export of the current mesh (OBJ/PLY, the input's units and pose) and codes (JSON, the format
  ``spectralmesh decode`` reads).

Threads: viser runs each widget callback in its thread pool. A callback only validates the
value and changes the state (under its lock); one render thread decodes the latest codes and
pushes the vertices, so a fast slider drag costs one decode per frame, not one per message.
Callbacks never raise: a bad value is ignored with one logged line and the widget is put back.
"""
from __future__ import annotations

import collections
import html
import ipaddress
import logging
import threading
import time
from typing import Any, Callable

import numpy as np

from .checks import check_bool, check_choice, check_number, log
from .directions import SLIDER_RANGE
from .pose import HEAT_AGAINST
from .state import StudioState

#: hosts that only this machine can reach
LOOPBACK = ("127.0.0.1", "localhost", "::1")
MESH_COLOR = (186, 196, 214)
LERP_COLOR = (214, 190, 160)
STEP = 0.01  # slider step (std / weight units)
POSE_STEP = 0.5  # pose slider step (degrees)


def is_loopback(host: str) -> bool:
    if host in LOOPBACK:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ----------------------------------------------------------------------------- heat map mesh (GLB)

def mesh_glb(V: np.ndarray, F: np.ndarray, colors: np.ndarray) -> bytes:
    """The heat map's mesh as GLB bytes: per-vertex sRGB colours (N,3) in [0, 1], smooth normals
    (:func:`spectralmesh.apps.export.gltf.mesh_glb`, the package's one glTF writer)."""
    from ..apps.export.gltf import mesh_glb as glb

    return glb(V, F, colors=colors, generator="spectralmesh studio")


def colorbar_html(vmax: float, units: str, reference: str = "the start mesh") -> str:
    from ..render.colormap import scalar_colors

    stops = scalar_colors(np.linspace(0.0, 1.0, 9), 0.0, 1.0)
    css = ", ".join(f"rgb({int(r * 255)},{int(g * 255)},{int(b * 255)})" for r, g, b in stops)
    return (f'<div style="font-size:0.75em;margin:2px 0">change from {html.escape(reference)} '
            f'({html.escape(units)})</div>'
            f'<div style="height:10px;border-radius:2px;background:linear-gradient(to right,{css})"></div>'
            f'<div style="display:flex;justify-content:space-between;font-size:0.75em">'
            f"<span>0</span><span>{vmax:.3g} (99th percentile)</span></div>")


# ----------------------------------------------------------------------------- the app

class Studio:
    """The viser server and widgets over a :class:`StudioState`.

    ``port=0`` picks a free port (:attr:`port`). :meth:`wait_rendered` lets callers (tests, the
    benchmark) wait for the frame of a given decode. :attr:`timings` keeps the last 1000 renders'
    breakdown (ms): network decode, inverse (DR), assembly (eq. 9), transfer (queueing the
    vertices for the page).
    """

    def __init__(self, state: StudioState, host: str = "127.0.0.1", port: int = 8080, heatmap: bool = False):
        import viser

        self.state = state
        self.server = viser.ViserServer(host=host, port=port, label="spectralmesh studio", verbose=False)
        self.host = host
        self.port = int(self.server.get_port())
        self.timings: collections.deque[dict[str, float]] = collections.deque(maxlen=1000)
        self.frames = 0
        self.pushed_serial = 0
        self.errors = 0
        self._cv = threading.Condition()
        self._want = threading.Event()
        self._stop = threading.Event()
        self._faces32 = np.ascontiguousarray(state.model.faces, np.uint32)
        self._heat_on = bool(heatmap)
        self._units = "cube units"
        self._lerp_on = False
        self._delta = 0.5
        self._build()
        self._thread = threading.Thread(target=self._render_loop, name="studio-render", daemon=True)
        self._thread.start()
        self.request()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        st, srv, gui = self.state, self.server, self.server.gui
        # the model frame of the ICT heads is y-up with the face towards +z; viser's world is z-up:
        # the meshes hang under a frame turned +90 degrees about x (up is up, the face looks along -y)
        srv.scene.add_frame("/studio", wxyz=(np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0), show_axes=False)
        cam = srv.initial_camera
        cam.fov = 30.0 * np.pi / 180.0
        cam.position = (1.3, -3.0, 0.35)
        cam.look_at = (0.3, 0.15, -0.1)
        gui.configure_theme(control_width="large", show_share_button=False, dark_mode=False)
        gui.set_panel_label("spectralmesh studio")

        V0 = st.render().vertices.astype(np.float32)
        if st.pose is not None:  # an anny part (a hand, a body): the view framed on it, not on a head
            self._frame(V0)
        # smooth shading (three.js vertex normals); no shadows: software WebGL draws much faster
        self.mesh = srv.scene.add_mesh_simple("/studio/mesh", V0, self._faces32, color=MESH_COLOR,
                                              flat_shading=False, side="double", visible=not self._heat_on,
                                              cast_shadow=False, receive_shadow=False)
        self.heat = srv.scene.add_glb("/studio/heat", mesh_glb(V0, self._faces32, np.full((len(V0), 3), 0.27)),
                                      visible=self._heat_on, cast_shadow=False, receive_shadow=False)
        self.lerp = srv.scene.add_mesh_simple("/studio/lerp", V0, self._faces32, color=LERP_COLOR,
                                              flat_shading=False, side="double", position=(-1.2, 0.0, 0.0),
                                              visible=False, cast_shadow=False, receive_shadow=False)

        g = "n/a" if st.gamma is None else f"{float(st.gamma):g}"
        seen = {b: st.model.sees(b) for b in st.bands}
        if st.gamma == 0 or not any(seen.values()):
            cond = "gamma = 0: each band's decoder ignores the other band's code, so a band's edit stays in its band"
        elif all(len(v) == len(st.bands) - 1 for v in seen.values()):
            cond = ("each decoder also sees the other band's code scaled by gamma, so an edit of one band also "
                    "moves the other towards plausible faces")
        else:
            cond = "; ".join(f"the {b} decoder sees {', '.join(v)}" if v else f"the {b} decoder sees only its own code"
                             for b, v in seen.items()) + (": an edit of a band never moves the bands below it, an edit "
                                                          "of a lower band also moves the finer ones (gamma)")
        name = getattr(st.model, "path", None)
        gui.add_markdown(f"**Model** `{html.escape(str(name.name if name is not None else 'model'))}` · "
                         f"bands {', '.join(st.bands)} · **γ = {g}** (section 5: {cond})")
        self.status = gui.add_markdown("status: starting")

        self._labels = {mid: st.label(mid) for mid in st.mesh_ids()}
        self._ids_by_label = {v: k for k, v in self._labels.items()}
        with gui.add_folder("Mesh"):
            self.picker = gui.add_dropdown("mesh", options=list(self._labels.values()),
                                           initial_value=self._labels[st.base_id])
            self.sample_btn = gui.add_button("New sample from the model")
            self.heat_box = gui.add_checkbox("heat map of the change", initial_value=self._heat_on)
            self.units = gui.add_dropdown("units", options=["cube units", "data units"], initial_value=self._units)
            self.colorbar = gui.add_html(colorbar_html(0.0, self._units), visible=self._heat_on)
        self._on(self.picker, "mesh", lambda v: st.pick(self._id_of(v)), resync=True)
        self._on(self.sample_btn, "sample", lambda v: self._new_sample(), resync=True)
        self._on(self.heat_box, "heat map", self._set_heat)
        self._on(self.units, "units", self._set_units)
        self._build_pose()

        self.sliders: dict[str, list[Any]] = {}
        roles = {st.low_band: "overall shape", st.high_band: "fine detail", **{m: "middle frequencies" for m in st.mid_weights}}
        order = [st.low_band] + [b for b in st.bands if b != st.low_band]
        for b in order:
            dirs = st.directions[b]
            title = f"Band {b}" + (f" ({roles[b]})" if b in roles and len(st.bands) > 1 else "")
            with gui.add_folder(title):
                vals = st.slider_values(b)
                self.sliders[b] = []
                for j in range(dirs.n):
                    s = gui.add_slider(f"{b} PC{j + 1} (σ)", min=-SLIDER_RANGE, max=SLIDER_RANGE, step=STEP,
                                       initial_value=round(vals[j], 2),
                                       hint=f"{dirs.source}; standard deviations")
                    self._on(s, f"{b} slider {j}", lambda v, b=b, j=j: st.set_slider(b, j, v))
                    self.sliders[b].append(s)
                rs = gui.add_button(f"Resample {b} band")
                rr = gui.add_button(f"Reset {b} band")
                self._on(rs, f"resample {b}", lambda v, b=b: st.resample_band(b), resync=True)
                self._on(rr, f"reset {b}", lambda v, b=b: st.reset_band(b), resync=True)

        with gui.add_folder("Blend two faces (eq. 10, 11)"):
            self.blend_a = gui.add_dropdown("A", options=list(self._labels.values()),
                                            initial_value=self._labels[st.blend_a])
            self.blend_b = gui.add_dropdown("B", options=list(self._labels.values()),
                                            initial_value=self._labels[st.blend_b])
            self.alpha = gui.add_slider(f"alpha ({st.high_band} band)", min=0.0, max=1.0, step=STEP,
                                        initial_value=0.0, hint="eq. 10: weight of B's high-band code")
            self.beta = gui.add_slider(f"beta ({st.low_band} band)", min=0.0, max=1.0, step=STEP,
                                       initial_value=0.0, hint="eq. 10: weight of B's low-band code",
                                       disabled=len(st.bands) == 1)
            self.mid_sliders = {m: gui.add_slider(f"weight ({m} band)", min=0.0, max=1.0, step=STEP, initial_value=0.0,
                                                  hint=f"eq. 10: weight of B's {m}-band code")
                                for m in st.mid_weights}
            self.transfer_btn = gui.add_button("Detail transfer: A's shape + B's detail",
                                               disabled=not st.can_transfer)
            self.lerp_box = gui.add_checkbox("show eq. 11 vertex lerp (left)", initial_value=False)
            self.delta = gui.add_slider("delta (eq. 11)", min=0.0, max=1.0, step=STEP, initial_value=self._delta)
        self._on(self.blend_a, "blend A", lambda v: st.set_blend(a=self._id_of(v)), resync=True)
        self._on(self.blend_b, "blend B", lambda v: st.set_blend(b=self._id_of(v)), resync=True)
        self._on(self.alpha, "alpha", lambda v: st.set_blend(alpha=v), resync="sliders")
        self._on(self.beta, "beta", lambda v: st.set_blend(beta=v), resync="sliders")
        for m, h in self.mid_sliders.items():
            self._on(h, f"{m} weight", lambda v, m=m: st.set_blend(weights={m: v}), resync="sliders")
        self._on(self.transfer_btn, "transfer", lambda v: st.transfer(), resync=True)
        self._on(self.lerp_box, "vertex lerp", self._set_lerp)
        self._on(self.delta, "delta", self._set_delta)

        with gui.add_folder("Export"):
            self.export_name = gui.add_text("name", initial_value="", hint="file name stem (empty: automatic)")
            self.export_fmt = gui.add_dropdown("mesh format", options=["ply", "obj"], initial_value="ply")
            self.export_mesh_btn = gui.add_button("Export mesh")
            self.export_codes_btn = gui.add_button("Export codes (JSON)")
            self.export_note = gui.add_markdown(f"exports go to `{html.escape(str(st.out))}`")
        self._on(self.export_mesh_btn, "export mesh",
                 lambda v: self._exported(st.export_mesh(self.export_fmt.value, self.export_name.value or None)),
                 render=False)
        self._on(self.export_codes_btn, "export codes",
                 lambda v: self._exported(st.export_codes(self.export_name.value or None)), render=False)

    def _frame(self, V: np.ndarray) -> None:
        """Point the initial camera at the mesh ``V`` (model frame): the heads' view direction, the
        bounding sphere filling the height of the view, the mesh left of the control panel."""
        cam = self.server.initial_camera
        lo, hi = V.min(axis=0).astype(np.float64), V.max(axis=0).astype(np.float64)
        c = (lo + hi) / 2
        r = max(float(np.linalg.norm(V - c, axis=1).max()), 1e-6)
        centre = np.array([c[0], -c[2], c[1]])  # the model frame under /studio's +90 degree turn about x
        d = np.array([1.0, -3.15, 0.45])
        d /= np.linalg.norm(d)
        dist = 1.2 * r / np.sin(cam.fov / 2)
        right = np.cross(-d, (0.0, 0.0, 1.0))
        right /= np.linalg.norm(right)
        look = centre + 0.12 * dist * right
        cam.look_at = tuple(float(x) for x in look)
        cam.position = tuple(float(x) for x in look + dist * d)

    def _build_pose(self) -> None:
        """The pose panel (``--pose-map``): a folder per joint group, a slider per degree of freedom
        and per phenotype, and the rest-pose button; nothing without a pose map."""
        st, gui = self.state, self.server.gui
        self.pose_sliders: dict[str, Any] = {}
        self.phenotype_sliders: dict[str, Any] = {}
        self.rest_btn = None
        if st.pose is None:
            return
        pm, spec, vals = st.pose.map, st.pose.spec, st.pose.values()
        with gui.add_folder("Pose"):
            gui.add_markdown(f"{html.escape(pm.kind)} pose map of part {html.escape(spec.name)} (section 8): a move "
                             "sets every band's code to the map's prediction; the heat map shows the change from "
                             "the rest pose of the same phenotype")
            for g in spec.groups:
                with gui.add_folder(g):
                    for d in spec.dofs:
                        if d.group != g:
                            continue
                        bone = d.bone[:-2] if d.bone.endswith((".R", ".L")) else d.bone  # the group names the side
                        s = gui.add_slider(f"{bone} {d.motion} (°)", min=d.lo, max=d.hi, step=POSE_STEP,
                                           initial_value=vals[d.name],
                                           hint=f"{d.name}: degrees in [{d.lo:g}, {d.hi:g}], 0 = the rig's rest pose")
                        self._on(s, f"pose {d.name}", lambda v, n=d.name: st.set_pose(n, v), resync="pose")
                        self.pose_sliders[d.name] = s
            with gui.add_folder("phenotype", expand_by_default=False):
                for name, lo, hi in spec.phenotypes:
                    s = gui.add_slider(name, min=lo, max=hi, step=STEP, initial_value=vals[name],
                                       hint=f"anny phenotype {name} in [{lo:g}, {hi:g}]")
                    self._on(s, f"phenotype {name}", lambda v, n=name: st.set_phenotype(n, v), resync="pose")
                    self.phenotype_sliders[name] = s
            self.rest_btn = gui.add_button("Rest pose")
            self.pose_heat = gui.add_dropdown("heat map against", options=list(HEAT_AGAINST),
                                              initial_value=st.pose.heat_against,
                                              hint="the rest pose skinned to this pose: the heat is what the model "
                                                   "adds beyond skinning (the creases), not the bones' motion; "
                                                   "fine band only: the part of it in the model's highest band")
            self._on(self.pose_heat, "pose heat map", lambda v: st.set_pose_heat(v))
        self._on(self.rest_btn, "rest pose", lambda v: st.reset_pose(), resync=True)

    # ------------------------------------------------------------------ callbacks
    def _on(self, handle, what: str, action: Callable[[Any], Any], resync: bool | str = False,
            render: bool = True) -> None:
        """Wire a widget: validate + act under the state's lock; never let an error escape."""
        def cb(event) -> None:
            if event.client is None:  # our own programmatic update
                return
            try:
                with self.state.lock:
                    ok = action(handle.value)
                if not ok:
                    self._resync()  # put the widget back to the state's value
                    return
                if resync:  # "sliders": the band sliders only; "pose": all but the pose panel's sliders
                    self._resync(only_sliders=resync == "sliders", pose_sliders=resync != "pose")
                if render:
                    self.request()
            except Exception as e:  # a bug or an unexpected value: log one line, keep serving
                self.errors += 1
                log.error("studio: %s failed: %s: %s", what, type(e).__name__, str(e).splitlines()[0] if str(e) else "")
                try:
                    self._resync()
                except Exception as e2:  # the page may now disagree with the state: say so, keep serving
                    log.error("studio: resync after the failed %s failed too: %s: %s", what, type(e2).__name__,
                              str(e2).splitlines()[0] if str(e2) else "")

        if hasattr(handle, "on_click"):
            handle.on_click(cb)
        else:
            handle.on_update(cb)

    def _id_of(self, label: Any) -> Any:
        """Mesh id of a dropdown label (anything else is passed on for the state to reject)."""
        return self._ids_by_label.get(label, label) if isinstance(label, str) else label

    def _new_sample(self) -> bool:
        mid = self.state.new_sample()
        self._labels[mid] = self.state.label(mid)
        self._ids_by_label[self._labels[mid]] = mid
        opts = list(self._labels.values())
        for dd in (self.picker, self.blend_a, self.blend_b):
            dd.options = opts
        return True

    def _set_heat(self, v: Any) -> bool:
        if check_bool(v, "heat map") is None:
            return False
        self._heat_on = v
        self.colorbar.visible = v
        return True

    def _set_units(self, v: Any) -> bool:
        u = check_choice(v, ["cube units", "data units"], "units")
        if u is None:
            return False
        self._units = u
        return True

    def _set_lerp(self, v: Any) -> bool:
        if check_bool(v, "vertex lerp") is None:
            return False
        self._lerp_on = v
        return True

    def _set_delta(self, v: Any) -> bool:
        t = check_number(v, 0.0, 1.0, "delta")
        if t is None:
            return False
        self._delta = t
        return True

    def _exported(self, path) -> bool:
        if path is None:
            self.export_note.content = "export refused (see the server log)"
            return False
        self.export_note.content = f"wrote `{html.escape(str(path))}`"
        return True

    def _resync(self, only_sliders: bool = False, pose_sliders: bool = True) -> None:
        """Widgets <- state (programmatic updates; our callbacks ignore them). ``pose_sliders``
        False leaves the pose panel's sliders alone (a drag's own slider is not pulled back to a
        value it already left)."""
        st = self.state
        with st.lock:
            for b, handles in self.sliders.items():
                for h, v in zip(handles, st.slider_values(b)):
                    h.value = round(v, 2)
            if only_sliders:
                return
            self.picker.value = self._labels[st.base_id]
            self.blend_a.value = self._labels[st.blend_a]
            self.blend_b.value = self._labels[st.blend_b]
            self.alpha.value = round(st.alpha, 2)
            self.beta.value = round(st.beta, 2)
            for m, h in self.mid_sliders.items():
                h.value = round(st.mid_weights[m], 2)
            self.heat_box.value = self._heat_on
            self.lerp_box.value = self._lerp_on
            self.delta.value = round(self._delta, 2)
            self.units.value = self._units
            if st.pose is not None and pose_sliders:
                vals = st.pose.values()
                for n, h in (*self.pose_sliders.items(), *self.phenotype_sliders.items()):
                    h.value = vals[n]

    # ------------------------------------------------------------------ rendering
    def request(self) -> None:
        """Ask the render thread for a frame of the current state."""
        self._want.set()

    def _render_loop(self) -> None:
        while not self._stop.is_set():
            if not self._want.wait(timeout=0.25):
                continue
            self._want.clear()
            try:
                self._render_once()
            except Exception as e:  # keep the render thread alive whatever happens
                self.errors += 1
                log.error("studio: render failed: %s: %s", type(e).__name__, str(e).splitlines()[0] if str(e) else "")

    def _render_once(self) -> None:
        st = self.state
        t0 = time.perf_counter()
        with st.lock:
            d = st.render()
            heat_on, units, lerp_on = self._heat_on, self._units, self._lerp_on
            ref, ref_label = st.heat_reference() if heat_on else (None, "")
            change = np.linalg.norm(d.vertices - ref, axis=1) if heat_on else None
            lerp = st.vertex_lerp(self._delta) if lerp_on else None
        t1 = time.perf_counter()
        V32 = d.vertices.astype(np.float32)
        if heat_on:
            from ..render.colormap import scalar_colors

            vals = change if units == "cube units" else change / st.scale
            vmax = max(float(np.percentile(vals, 99)), 1e-12)  # robust top of the scale; above it: clipped
            self.heat.glb_data = mesh_glb(V32, self._faces32, scalar_colors(vals, 0.0, vmax))
            self.heat.visible = True
            self.mesh.visible = False
            self.colorbar.content = colorbar_html(vmax, units, ref_label)
        else:
            self.mesh.vertices = V32
            self.mesh.visible = True
            self.heat.visible = False
        if lerp is not None:
            self.lerp.vertices = lerp.astype(np.float32)
        self.lerp.visible = lerp is not None
        self.server.flush()
        t2 = time.perf_counter()
        tm = dict(d.timings)
        tm["transfer_ms"] = (t2 - t1) * 1e3
        tm["total_ms"] = sum(tm[k] for k in ("network_ms", "inverse_ms", "assembly_ms", "transfer_ms"))
        tm["frame_ms"] = (t2 - t0) * 1e3
        self.timings.append(tm)
        reused = f" · reused {', '.join(d.reused)} (features unchanged)" if d.reused else ""
        self.status.content = (f"decode #{d.serial}: network {tm['network_ms']:.0f} ms · inverse "
                               f"{tm['inverse_ms']:.0f} ms · assembly {tm['assembly_ms']:.1f} ms · transfer "
                               f"{tm['transfer_ms']:.1f} ms{reused}")
        with self._cv:
            self.frames += 1
            self.pushed_serial = d.serial
            self._cv.notify_all()

    def wait_rendered(self, after_serial: int, timeout: float = 30.0) -> bool:
        """Block until a frame with a decode serial > ``after_serial`` was pushed."""
        end = time.monotonic() + timeout
        with self._cv:
            while self.pushed_serial <= after_serial:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    # ------------------------------------------------------------------ lifetime
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def serve_forever(self) -> None:
        try:
            while not self._stop.is_set():
                self._stop.wait(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        self._stop.set()
        self._want.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)
        self.server.stop()


def run_studio(state: StudioState, host: str = "127.0.0.1", port: int = 8080, heatmap: bool = False,
               announce: Callable[[str], None] = print) -> Studio:
    """Start the studio; a host other than loopback gets a warning (the page can write files)."""
    studio = Studio(state, host=host, port=port, heatmap=heatmap)
    if not is_loopback(host):
        announce(f"spectralmesh studio: WARNING: serving on {host}, not only this machine: anyone who can "
                 f"reach port {studio.port} can drive the model and write files into {state.out}")
    announce(f"spectralmesh studio: open {studio.url} (Ctrl-C to stop); exports go to {state.out}")
    return studio


logging.getLogger("spectralmesh.studio").addHandler(logging.NullHandler())
