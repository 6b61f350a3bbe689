"""Reliability maps: R over two joints or over a workspace section, unreachable cells hatched grey.

* :func:`reliability_map` — a colour map over a 2-D grid (the paper's Figure 17);
* :func:`reliability_surface` — a 3-D surface over two joint angles (Figure 9).
"""
from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle

from kinrel._core.validation import KinrelError
from kinrel.report.style import UNREACHABLE_COLOR, figure_axes, styled

__all__ = ["reliability_map", "reliability_surface", "boundary_note"]

KEEP_OUT_COLOR = "#f2c4c4"


def _grid_inputs(x, y, R, mask):
    """(x (nx,), y (ny,), masked R (ny, nx)): the grid checked, non-finite and ``mask`` cells masked."""
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    Z = np.array(R, dtype=float)
    if Z.shape != (y.size, x.size):
        raise KinrelError(f"R: expected shape (len(y), len(x)) = ({y.size}, {x.size}), got {Z.shape}")
    bad = ~np.isfinite(Z)
    if mask is not None:
        mk = np.asarray(mask, dtype=bool)
        if mk.shape != Z.shape:
            raise KinrelError(f"mask: expected shape {Z.shape}, got {mk.shape}")
        bad |= mk
    return x, y, np.ma.array(Z, mask=bad)


def _edges(c):
    """Cell edges (n + 1,) around the cell centres ``c`` (n,) (half a step beyond each end)."""
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _interior(Z) -> np.ndarray:
    """(ny, nx) bool: valid cells that are not on the grid's edge and whose 8 neighbours are all valid."""
    ok = ~np.ma.getmaskarray(Z)
    inner = np.zeros_like(ok)
    if ok.shape[0] > 2 and ok.shape[1] > 2:
        inner[1:-1, 1:-1] = True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                inner[1:-1, 1:-1] &= ok[1 + di:ok.shape[0] - 1 + di, 1 + dj:ok.shape[1] - 1 + dj]
    return inner


def boundary_note(Z, iy: int, ix: int) -> str:
    """Where cell (iy, ix) of the masked grid Z lies: "" inside, else why it is a boundary cell."""
    ny, nx = Z.shape
    if iy in (0, ny - 1) or ix in (0, nx - 1):
        return "on the grid's edge"
    if not _interior(Z)[iy, ix]:
        return "next to an excluded / unreachable cell"
    return ""


def _extreme_markers(ax, x, y, Z, three_d=False):
    """Mark the cells of highest and lowest R (``gid="Rmax"`` / ``"Rmin"``).

    A maximum on the grid's edge or beside an excluded cell is a boundary value (the
    optimum may lie beyond the grid or inside the excluded region): its label says so and
    the best interior cell is marked too (``gid="Rmax_interior"``).
    """
    if Z.count() == 0:
        return
    for fn, color, what in ((np.ma.argmax, "#D55E00", "max"), (np.ma.argmin, "#000000", "min")):
        iy, ix = np.unravel_index(int(fn(Z)), Z.shape)
        val = float(Z[iy, ix])
        note = boundary_note(Z, iy, ix) if what == "max" else ""
        args = (x[ix], y[iy], val) if three_d else (x[ix], y[iy])
        ax.plot(*([a] for a in args), ls="", marker="o", ms=7, mfc=color, mec="white", mew=1.0, zorder=6,
                label=f"{what} R = {val:.4f}" + (f" ({note})" if note else ""), gid=f"R{what}")
        if note:
            inner = _interior(Z)
            if inner.any():
                Zi = np.ma.array(Z, mask=~inner | np.ma.getmaskarray(Z))
                jy, jx = np.unravel_index(int(np.ma.argmax(Zi)), Z.shape)
                v = float(Z[jy, jx])
                args = (x[jx], y[jy], v) if three_d else (x[jx], y[jy])
                ax.plot(*([a] for a in args), ls="", marker="*", ms=12, mfc="#E69F00", mec="black", mew=0.7,
                        zorder=6, label=f"best interior R = {v:.4f}", gid="Rmax_interior")


def _legend_and_labels(ax, x, y, Z, handles, *, loc, xlabel, ylabel, three_d=False):
    """Mark the best and worst cell, draw the legend (``handles`` first) and label the x and y axes."""
    _extreme_markers(ax, x, y, Z, three_d=three_d)
    h, _ = ax.get_legend_handles_labels()
    if loc == "outside":  # below the axes, never over the cells
        ax.figure.legend(handles=handles + h, loc="outside lower center", ncols=2, fontsize=7)
    else:
        ax.legend(handles=handles + h, loc=loc, fontsize=7)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)


@styled
def reliability_map(x, y, R, *, mask=None, excluded=None, xlabel: str = "x (mm)", ylabel: str = "y (mm)",
                    colorbar_label: str = "reliability R", r_min: float | None = None, vmin: float | None = None,
                    vmax: float | None = None, cmap: str = "cividis", title: str | None = None,
                    equal_aspect: bool = False, circles=(), boxes=(), ax=None) -> Figure:
    """R over a 2-D grid (two joints or a workspace section), the paper's Figure 17.

    Parameters
    ----------
    x : array_like, shape (nx,)
        Cell centres along the horizontal axis (in the unit of ``xlabel``).
    y : array_like, shape (ny,)
        Cell centres along the vertical axis.
    R : array_like, shape (ny, nx)
        Reliability per cell; NaN marks an unreachable cell.
    mask : array_like of bool, shape (ny, nx), optional
        True for further unreachable cells.
    excluded : array_like of bool, shape (ny, nx), optional
        Cells excluded by a keep-out (reachable only through the robot's body, the floor or
        a keep-out box): drawn in pale red (``gid="keep-out"``), legend "keep-out (excluded)".
    xlabel, ylabel, colorbar_label : str
    r_min : float, optional
        Draw the ``R = r_min`` contour.
    vmin, vmax : float, optional
        Colour limits (default: the finite range).
    cmap : str
        A colour-blind-safe map (default ``"cividis"``).
    title : str, optional
    equal_aspect : bool
        One unit on both axes (workspace maps).
    circles : sequence of (x, y, r, label)
        Outlines drawn over the map (e.g. the robot column), in the axes' units.
    boxes : sequence of ((x0, y0), (x1, y1), label)
        Rectangles drawn over the map (keep-out boxes cut by the plane).
    ax : Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
        The :class:`~matplotlib.collections.QuadMesh` holds the masked R (unreachable
        and excluded cells masked); unreachable cells show the grey hatched background
        (``gid="unreachable"``), with a legend entry "unreachable". The highest R is
        marked ``gid="Rmax"``; when it is a boundary cell (:func:`boundary_note`) its label
        says so and the best interior cell is marked ``gid="Rmax_interior"``.
    """
    if excluded is not None:
        ex = np.asarray(excluded, dtype=bool)
        if ex.shape != np.shape(R):
            raise KinrelError(f"excluded: expected shape {np.shape(R)}, got {ex.shape}")
        mask = ex if mask is None else (np.asarray(mask, dtype=bool) | ex)
    x, y, Z = _grid_inputs(x, y, R, mask)
    fig, ax = figure_axes(ax, (5.4, 4.4))
    xe, ye = _edges(x), _edges(y)
    bg = Rectangle((xe[0], ye[0]), xe[-1] - xe[0], ye[-1] - ye[0], facecolor=UNREACHABLE_COLOR, edgecolor="0.55",
                   hatch="///", linewidth=0.0, zorder=0, gid="unreachable")
    ax.add_patch(bg)
    mesh = ax.pcolormesh(xe, ye, Z, cmap=cmap, vmin=vmin, vmax=vmax, zorder=1, gid="R", rasterized=True)
    fig.colorbar(mesh, ax=ax, label=colorbar_label, shrink=0.9)
    handles = []
    if Z.mask.any():
        handles.append(Patch(facecolor=UNREACHABLE_COLOR, edgecolor="0.55", hatch="///", label="unreachable"))
    if excluded is not None and ex.any():
        ax.pcolormesh(xe, ye, np.ma.array(np.ones(ex.shape), mask=~ex), cmap=ListedColormap([KEEP_OUT_COLOR]),
                      linewidth=0.0, zorder=1.5, gid="keep-out", rasterized=True)
        handles.append(Patch(facecolor=KEEP_OUT_COLOR, edgecolor="#7a1f1f", label="keep-out (excluded)"))
    for cx, cy, r, lab in circles:
        ax.add_patch(Circle((cx, cy), r, facecolor="none", edgecolor="#7a1f1f", lw=1.3, ls="--", zorder=4,
                            gid="keep-out-outline"))
        handles.append(Line2D([], [], color="#7a1f1f", lw=1.3, ls="--", label=lab))
    for (bx0, by0), (bx1, by1), lab in boxes:
        ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, facecolor="none", edgecolor="#7a1f1f", lw=1.2,
                               ls="-.", zorder=4, gid="keep-out-box"))
        handles.append(Line2D([], [], color="#7a1f1f", lw=1.2, ls="-.", label=lab))
    if r_min is not None and Z.count() and Z.min() < r_min < Z.max():
        ax.contour(x, y, Z, levels=[r_min], colors=["#D55E00"], linewidths=1.5, zorder=3)
        handles.append(Line2D([], [], color="#D55E00", lw=1.5, label=f"R = {r_min:g}"))
    _legend_and_labels(ax, x, y, Z, handles, loc="outside", xlabel=xlabel, ylabel=ylabel)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    if equal_aspect:
        ax.set_aspect("equal", adjustable="box")
    ax.grid(False)
    ax.set_title(title if title is not None else "Reliability map", fontsize=8.5)
    return fig


@styled
def reliability_surface(x, y, R, *, mask=None, xlabel: str = "θ2 (deg)", ylabel: str = "θ3 (deg)",
                        zlabel: str = "reliability R", cmap: str = "viridis", title: str | None = None,
                        ax=None) -> Figure:
    """R over two joint angles as a 3-D surface (the paper's Figure 9).

    Parameters
    ----------
    x : array_like, shape (nx,)
        First joint angle of each column (in the unit of ``xlabel``, e.g. deg).
    y : array_like, shape (ny,)
        Second joint angle of each row.
    R : array_like, shape (ny, nx)
        Reliability; NaN marks an unreachable configuration (e.g. beyond the joint limits).
    mask : array_like of bool, shape (ny, nx), optional
        True for further unreachable cells.
    xlabel, ylabel, zlabel, cmap, title : str
    ax : Axes3D, optional

    Returns
    -------
    matplotlib.figure.Figure
        The surface leaves the unreachable cells out (holes); they are marked as grey
        points on the floor of the plot (``gid="unreachable"``) with a legend entry.
    """
    x, y, Z = _grid_inputs(x, y, R, mask)
    fig, ax = figure_axes(ax, (5.6, 4.6), projection="3d")
    X, Y = np.meshgrid(x, y)
    zf = Z.filled(np.nan)
    if Z.count():
        lo, hi = float(Z.min()), float(Z.max())
    else:
        lo, hi = 0.0, 1.0
    surf = ax.plot_surface(X, Y, zf, cmap=cmap, vmin=lo, vmax=hi, linewidth=0.2, edgecolor="0.4", antialiased=True,
                           rstride=1, cstride=1, gid="R")
    fig.colorbar(surf, ax=ax, shrink=0.65, pad=0.1, label=zlabel)
    floor = lo - 0.05 * max(hi - lo, 1e-6)
    handles = []
    if Z.mask.any():
        ax.scatter(X[Z.mask], Y[Z.mask], np.full(int(Z.mask.sum()), floor), marker="s", s=10, color=UNREACHABLE_COLOR,
                   edgecolors="0.5", linewidths=0.3, depthshade=False, gid="unreachable")
        handles.append(Line2D([], [], ls="", marker="s", ms=6, color=UNREACHABLE_COLOR, mec="0.5", label="unreachable"))
    _legend_and_labels(ax, x, y, Z, handles, loc="upper left", xlabel=xlabel, ylabel=ylabel, three_d=True)
    ax.set_zlim(floor, hi + 0.02 * max(hi - lo, 1e-6))
    ax.set_zlabel(zlabel)
    ax.set_title(title if title is not None else "Reliability over two joints")
    return fig

