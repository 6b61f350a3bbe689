"""Figure style and output: the colours, rcParams, argument checks and savers every figure shares.

Figures are drawn without pyplot state (a :class:`matplotlib.figure.Figure` per call, Agg
rendering) inside :data:`STYLE`; save them with :func:`save_figure` (PNG and SVG) or embed
them with :func:`figure_png` / :func:`figure_svg`.

Units at this edge: inputs are SI (pose deviations in m and rad, covariances in m^2); axes
show millimetres (:data:`MM`) and degrees. Planes are those of the *nominal tool frame*
(:data:`PLANES`), like the pose deviation vector ``x = (dp, dw)`` of ``docs/DEVELOPING.md``.

The helpers below :func:`styled` (figure and axes creation, input checks, square limits) are
shared by the figure modules of this package; the package exports only :data:`__all__`.
"""
from __future__ import annotations

import functools
import io
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib as mpl  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from kinrel._core.validation import KinrelError, check_choice  # noqa: E402

__all__ = ["PLANES", "STYLE", "save_figure", "figure_png", "figure_svg"]

#: Tool-frame planes: name -> (horizontal axis index, vertical axis index).
PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
#: Names of the tool-frame axes, by index.
AXIS_NAMES = ("x", "y", "z")
MM = 1e3  # m -> mm

# Okabe-Ito colours (safe for the common colour-vision deficiencies)
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000")
TOLERANCE_COLOR = "#009E73"
NOMINAL_COLOR = "#D55E00"
ELLIPSE_COLOR = "#000000"
UNREACHABLE_COLOR = "0.82"
OUTSIDE_COLOR = "#C0172B"

#: rcParams applied while a figure is drawn.
STYLE = {
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.prop_cycle": mpl.cycler(color=list(OKABE_ITO)),
    "image.cmap": "viridis",
    "legend.framealpha": 0.85,
    "svg.fonttype": "none",
    "savefig.bbox": "tight",
}


# ----------------------------------------------------------------------------- shared helpers
def styled(func):
    """Draw inside :data:`STYLE` (rcParams are read when artists are created)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with mpl.rc_context(STYLE):
            return func(*args, **kwargs)

    return wrapper


def new_figure(figsize=(6.0, 4.5)) -> Figure:
    """A new figure with the constrained layout; ``figsize`` in inches."""
    return Figure(figsize=figsize, layout="constrained")


def figure_axes(ax, figsize, **kw):
    """(figure, axes): the given axes, or a new figure with one axes (``kw`` as for ``add_subplot``)."""
    if ax is not None:
        return ax.figure, ax
    fig = new_figure(figsize)
    return fig, fig.add_subplot(1, 1, 1, **kw)


def plane_axes(plane: str) -> tuple[int, int]:
    """(horizontal, vertical) axis indices of a tool-frame plane name (:data:`PLANES`)."""
    return check_choice(plane, "plane", PLANES)


def as_samples(x, name="samples", *, dims=3) -> np.ndarray:
    """Deviation samples as an (n, max(k, dims)) float array, missing trailing axes zero-filled.

    ``x`` must be (n, k) with k >= 2 (e.g. (n, 2), (n, 3) or (n, 6)).
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] < 2:
        raise KinrelError(f"{name}: expected an (n, 2), (n, 3) or (n, 6) array of deviations, got shape {a.shape}")
    if a.shape[1] < dims:
        a = np.concatenate([a, np.zeros((a.shape[0], dims - a.shape[1]))], axis=1)
    return a


def position_cov(cov, name="cov") -> np.ndarray:
    """The (3, 3) position block of a (2, 2), (3, 3) or (6, 6) covariance (a 2-D one padded with z = 0)."""
    c = np.asarray(cov, dtype=float)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] < 2:
        raise KinrelError(f"{name}: expected a square covariance matrix, got shape {c.shape}")
    if c.shape[0] == 2:
        c = np.pad(c, ((0, 1), (0, 1)))
    return c[:3, :3]


def square_limits(points_uv, extra_boxes, pad=0.08):
    """((u0, u1), (v0, v1)): square axes limits holding the (n, 2) points and each (2, 2) box, padded."""
    pts = [np.asarray(points_uv).reshape(-1, 2)] + [np.asarray(b).reshape(-1, 2) for b in extra_boxes]
    allp = np.concatenate([p for p in pts if p.size], axis=0) if any(p.size for p in pts) else np.zeros((1, 2))
    lo, hi = np.nanmin(allp, axis=0), np.nanmax(allp, axis=0)
    span = max(float(np.max(hi - lo)), 1e-9) * (1 + 2 * pad)
    mid = 0.5 * (lo + hi)
    return (mid[0] - span / 2, mid[0] + span / 2), (mid[1] - span / 2, mid[1] + span / 2)


# ----------------------------------------------------------------------------- output
def save_figure(fig: Figure, path, *, formats: Sequence[str] = ("png", "svg"), dpi: int = 200) -> list[Path]:
    """Save a figure as PNG and SVG (or the given formats) next to each other.

    Parameters
    ----------
    fig : Figure
    path : path-like
        File name with or without a suffix; the suffix is replaced by each format.
    formats : sequence of str
        Any matplotlib format (``"png"``, ``"svg"``, ``"pdf"``).
    dpi : int
        Resolution of raster formats.

    Returns
    -------
    list of Path
        The files written.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for f in formats:
        q = p.with_suffix("." + f.lstrip("."))
        fig.savefig(q, format=f.lstrip("."), dpi=dpi, bbox_inches="tight")
        out.append(q)
    return out


def figure_png(fig: Figure, *, dpi: int = 120) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", facecolor="white")
    return buf.getvalue()


def figure_svg(fig: Figure) -> str:
    """The figure as an SVG document (text; fonts as text, no external references)."""
    buf = io.StringIO()
    with mpl.rc_context({"svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", bbox_inches="tight", facecolor="white")
    return buf.getvalue()
