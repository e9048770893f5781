"""Headless rendering of meshes and paper-style figure grids (Figures 4-5, 9, 10).

``render_mesh`` draws one smooth-shaded mesh (pyrender/EGL offscreen, or the numpy rasteriser
fallback); ``Framing`` fixes one camera for every tile of a figure; ``figure_*`` compose grids.
Importing this package does not import OpenGL (that happens on the first pyrender render).
"""
from .backends import (
    BACKENDS, backend_in_use, pyrender_available, render_mesh, render_numpy, render_pyrender, resolve_backend,
    vertex_normals,
)
from .camera import VIEWS, Framing, view_rotation
from .colormap import ColorScale, colorbar_image, scalar_colors
from .figures import (
    figure_edit_rows, figure_grid, figure_interpolation_grid, figure_reconstruction_rows, save_png,
)

__all__ = [
    "BACKENDS", "VIEWS", "ColorScale", "Framing", "backend_in_use", "colorbar_image", "figure_edit_rows",
    "figure_grid",
    "figure_interpolation_grid", "figure_reconstruction_rows", "pyrender_available", "render_mesh",
    "render_numpy", "render_pyrender", "resolve_backend", "save_png", "scalar_colors", "vertex_normals",
    "view_rotation",
]
