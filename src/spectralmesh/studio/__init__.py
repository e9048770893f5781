"""``spectralmesh studio``: a local web app over a trained model (project issue 13).

* :mod:`.state` -- :class:`~.state.StudioState`: the model, the current codes, every action
  (paper 7.2-7.3: band sliders, eq. 10 blends, eq. 11 vertex lerp, detail transfer), the decode
  (eq. 9) and its per-band cache, the exports;
* :mod:`.directions` -- the sliders' principal directions of each band's code (the rig's shapes);
* :mod:`.library` -- the meshes the picker offers;
* :mod:`.pose` -- the pose panel over a pose map (``--pose-map``, section 8);
* :mod:`.checks` -- the checks every value from the page goes through (bad values are logged
  and ignored);
* :mod:`.server` -- the viser server and its widgets (:class:`~.server.Studio`, :func:`~.server.run_studio`).
"""
