"""Keep-out volumes of a workspace: the robot's own body, the floor, and user boxes (docs/maps.md).

A map cell whose configuration puts the arm inside a keep-out volume is not a place to put
a fixture, however reliable the pose would be: the best R of an x-y workspace map tends to
sit over the robot's own shoulder, on the J1 axis. :class:`KeepOut` describes

* the **robot column**: a vertical cylinder about the J1 axis (the z axis of the base
  frame) from the floor to a little above the J2 axis, the volume of the J1 housing, the
  shoulder and the upper arm's root (:func:`robot_keep_out` derives it from the model:
  radius ``|a_1| + 0.1 m``, top 0.1 m above the J2 axis). For the *tool point* the column
  has no top: a workpiece above the robot's own base would have to stand on the robot,
  so no task point lies over it at any height;
* **self-collision**: the wrist, flange and tool (the skeleton from the frame after J4 on)
  nearer than ``2 * link_radius`` to the upper arm (the segment from the J2 axis to the
  elbow) — a tool point folded back over the robot's own shoulder;
* the **floor**: the plane ``z = floor`` in World (the mounting surface; a model does not
  know how high it is mounted, so the floor is given, e.g. ``floor_mm = -330`` for an LR
  Mate 200iD, whose World origin is at the J2 axis height); nothing of the arm may go below it;
* **user boxes**: axis-aligned boxes in World (fixtures, a table, a wall).

:meth:`KeepOut.collides` tests the arm at many configurations at once: the joint origins
from the elbow (the frame after J2) to the flange, the tool point, and points between
them (the forearm, wrist and tool segments). The links before the elbow live inside the
column by construction and are not tested against it. This is a swept-skeleton test, not
a mesh collision check: links are segments with one radius ``link_radius`` for the
self-collision test; the column and boxes are tested against the skeleton itself (give
them the margin you need).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kinrel._core.validation import KinrelError, as_float_array
from kinrel.geometry.kinematics import fk
from kinrel.geometry.model import RobotModel
from kinrel.geometry.structure import screw_chain

__all__ = ["KeepOutBox", "KeepOut", "robot_keep_out", "arm_points"]

#: Margin added to the J2 offset for the column radius, and above the J2 axis for its top (m).
COLUMN_MARGIN = 0.1
#: Default link radius of the self-collision test (m).
LINK_RADIUS = 0.05
#: Points per segment between consecutive tested frames.
SEGMENT_POINTS = 4


@dataclass(frozen=True)
class KeepOutBox:
    """An axis-aligned box in World (m)."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    name: str = "box"

    def __post_init__(self):
        lo = as_float_array(self.lower, f"keep_out box {self.name!r} lower")
        hi = as_float_array(self.upper, f"keep_out box {self.name!r} upper")
        if lo.shape != (3,) or hi.shape != (3,):
            raise KinrelError(f"keep_out box {self.name!r}: expected lower and upper as 3 coordinates each, got shapes "
                              f"{lo.shape} and {hi.shape}")
        if not np.all(lo < hi):
            raise KinrelError(f"keep_out box {self.name!r}: expected lower < upper on every axis, got lower "
                              f"{np.round(lo * 1e3, 3).tolist()} mm, upper {np.round(hi * 1e3, 3).tolist()} mm")
        object.__setattr__(self, "lower", tuple(float(v) for v in lo))
        object.__setattr__(self, "upper", tuple(float(v) for v in hi))

    def contains(self, p: np.ndarray) -> np.ndarray:
        """(...,) bool: points ``p`` (..., 3) inside the box."""
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        return np.all((p >= lo) & (p <= hi), axis=-1)


@dataclass(frozen=True)
class KeepOut:
    """Keep-out volumes (World, m); see the module docstring.

    Attributes
    ----------
    column_axis : (3,) float or None
        A point of the robot column's axis (the base origin); None: no column.
    column_radius, column_bottom, column_top : float
        Radius and z extent of the column (World z; the bottom is the floor, or -inf).
    floor : float or None
        World z below which no arm point may go; None: no floor.
    link_radius : float or None
        Self-collision test: wrist, flange and tool points nearer than twice this to the
        upper arm collide; None: no self-collision test.
    boxes : tuple of KeepOutBox
    """

    column_axis: tuple[float, float, float] | None = None
    column_radius: float = 0.0
    column_bottom: float = -np.inf
    column_top: float = 0.0
    floor: float | None = None
    link_radius: float | None = None
    boxes: tuple[KeepOutBox, ...] = field(default_factory=tuple)

    def in_column(self, p: np.ndarray) -> np.ndarray:
        """(...,) bool: points ``p`` (..., 3) inside the robot column."""
        p = np.asarray(p, dtype=float)
        if self.column_axis is None:
            return np.zeros(p.shape[:-1], dtype=bool)
        c = np.asarray(self.column_axis)
        r = np.hypot(p[..., 0] - c[0], p[..., 1] - c[1])
        return (r < self.column_radius) & (p[..., 2] >= self.column_bottom) & (p[..., 2] <= self.column_top)

    def over_column(self, p: np.ndarray) -> np.ndarray:
        """(...,) bool: points ``p`` (..., 3) in the column or above it (a task point's test)."""
        p = np.asarray(p, dtype=float)
        if self.column_axis is None:
            return np.zeros(p.shape[:-1], dtype=bool)
        c = np.asarray(self.column_axis)
        return (np.hypot(p[..., 0] - c[0], p[..., 1] - c[1]) < self.column_radius) & (p[..., 2] >= self.column_bottom)

    def contains(self, p: np.ndarray, *, column: bool = True) -> np.ndarray:
        """(...,) bool: points ``p`` (..., 3) in any keep-out volume (the column only with ``column``)."""
        p = np.asarray(p, dtype=float)
        out = self.in_column(p) if column else np.zeros(p.shape[:-1], dtype=bool)
        if self.floor is not None:
            out |= p[..., 2] < self.floor
        for b in self.boxes:
            out |= b.contains(p)
        return out

    def collides(self, model: RobotModel, q) -> np.ndarray:
        """(m,) bool: the arm at configurations ``q`` (m, n) (user convention, rad) enters a keep-out volume.

        Tested: the skeleton from the elbow to the tool point (:func:`arm_points`) against the
        column (the tool point at any height above the floor); every skeleton point (the
        shoulder too) against the floor and the boxes;
        from the wrist on against the upper arm (self-collision). NaN rows (unreachable
        cells) are False.
        """
        q = np.asarray(q, dtype=float).reshape(-1, model.n)
        out = np.zeros(q.shape[0], dtype=bool)
        ok = np.all(np.isfinite(q), axis=1)
        if not ok.any():
            return out
        pts, first_arm = arm_points(model, q[ok])
        hit = self.contains(pts, column=False).any(axis=1)
        if self.column_axis is not None:
            hit |= self.in_column(pts[:, first_arm:]).any(axis=1)
            hit |= self.over_column(pts[:, -1])
        far = 3 * (1 + SEGMENT_POINTS)  # the knot after J4 (the wrist of a 6R arm)
        if self.link_radius is not None and pts.shape[1] > far:
            a, b = pts[:, :1], pts[:, first_arm:first_arm + 1]  # the upper arm: J2 axis -> elbow
            d = b - a
            t = np.clip(np.sum((pts[:, far:] - a) * d, axis=-1) / np.maximum(np.sum(d * d, axis=-1), 1e-300), 0, 1)
            dist = np.linalg.norm(pts[:, far:] - (a + t[..., None] * d), axis=-1)
            hit |= np.any(dist < 2.0 * self.link_radius, axis=1)
        out[ok] = hit
        return out

    def describe(self) -> str:
        """One line for captions and metadata (mm)."""
        parts = []
        if self.column_axis is not None:
            bottom = "floor" if not np.isfinite(self.column_bottom) else f"{self.column_bottom * 1e3:.0f} mm"
            parts.append(f"robot column r = {self.column_radius * 1e3:.0f} mm about the J1 axis, z from {bottom} "
                         f"to {self.column_top * 1e3:.0f} mm (no tool point above it)")
        if self.link_radius is not None:
            parts.append(f"wrist and tool ≥ {2 * self.link_radius * 1e3:.0f} mm from the upper arm")
        if self.floor is not None:
            parts.append(f"floor z = {self.floor * 1e3:.0f} mm")
        for b in self.boxes:
            parts.append(f"box {b.name!r} {np.round(np.array(b.lower) * 1e3, 1).tolist()}–"
                         f"{np.round(np.array(b.upper) * 1e3, 1).tolist()} mm")
        return "; ".join(parts) if parts else "none"

    def to_dict(self) -> dict:
        """JSON-ready description (SI)."""
        bottom = float(self.column_bottom) if np.isfinite(self.column_bottom) else None
        return {"column_axis": None if self.column_axis is None else list(self.column_axis),
                "column_radius": self.column_radius, "column_bottom": bottom, "column_top": self.column_top,
                "floor": self.floor, "link_radius": self.link_radius,
                "boxes": [{"name": b.name, "lower": list(b.lower), "upper": list(b.upper)} for b in self.boxes]}


def _truncated(model: RobotModel, k: int) -> RobotModel:
    """The first k joints of ``model`` (mechanical convention, no tool): the frame after joint k."""
    kw = dict(name=f"{model.name}[:{k}]", convention=model.convention, base=model.base)
    if model.convention == "frame":
        kw.update(origins=model.origins[:k], axes=model.axes[:k], joint_types=tuple(model.joint_types)[:k],
                  joint_names=None if model.joint_names is None else tuple(model.joint_names)[:k],
                  limits=model.limits[:k])
    else:
        kw.update(a=model.a[:k], d=model.d[:k], alpha=model.alpha[:k], offset=model.offset[:k],
                  beta=None if model.beta is None else model.beta[:k])
    return RobotModel(**kw)


def arm_points(model: RobotModel, q) -> tuple[np.ndarray, int]:
    """Skeleton points of the arm at configurations ``q`` (m, n) (user convention, rad), World (m).

    Returns
    -------
    points : (m, p, 3) float
        The joint frames' origins after joints 1 .. n, the tool point, and
        :data:`SEGMENT_POINTS` points on each segment between consecutive ones.
    first_arm : int
        Index of the elbow (the frame after J2): the points from it on are tested against
        the robot column. The frame after joint k is point ``(k - 1) * (1 + SEGMENT_POINTS)``.
    """
    q = np.asarray(q, dtype=float).reshape(-1, model.n)
    qm = model.to_mechanical(q)
    frames = [fk(_truncated(model, k), qm[:, :k], limits="ignore")[:, :3, 3] for k in range(1, model.n + 1)]
    frames.append(fk(model, q, limits="ignore")[:, :3, 3])
    knots = np.stack(frames, axis=1)  # (m, n + 1, 3)
    s = np.linspace(0.0, 1.0, SEGMENT_POINTS + 2)[1:-1]
    seg = knots[:, :-1, None, :] + s[None, None, :, None] * (knots[:, 1:, None, :] - knots[:, :-1, None, :])
    pts = [knots[:, :1]]
    for i in range(knots.shape[1] - 1):
        pts += [seg[:, i], knots[:, i + 1:i + 2]]
    first_arm = (1 + SEGMENT_POINTS) * (min(2, model.n) - 1)  # the knot after J2
    return np.concatenate(pts, axis=1), first_arm


def robot_keep_out(model: RobotModel, *, column: bool = True, column_radius: float | None = None,
                   column_top: float | None = None, floor: float | None = None,
                   link_radius: float | None = LINK_RADIUS, boxes=()) -> KeepOut:
    """The keep-out volumes of a robot: its column about J1, the floor, and user boxes.

    Parameters
    ----------
    model : RobotModel
    column : bool
        Include the robot column (a cylinder about the base frame's z axis).
    column_radius : float, optional
        Radius (m); default ``|a_1| + 0.1`` (DH/MDH) or the J2 origin's distance from the
        J1 axis + 0.1 (general frames).
    column_top : float, optional
        World z of the column's top (m); default 0.1 m above the J2 axis (the frame after J1).
    floor : float or None
        World z of the floor (m); None: no floor (the column then reaches down without end).
    link_radius : float or None
        Link radius of the self-collision test (m, default :data:`LINK_RADIUS`); None: off.
    boxes : sequence of KeepOutBox

    Returns
    -------
    KeepOut
    """
    base = np.asarray(model.base, dtype=float)
    o = base[:3, 3]
    if column and not np.allclose(base[:3, 2], [0.0, 0.0, 1.0], atol=1e-9):
        raise KinrelError("keep_out: the robot column needs a base whose z axis is World z (an upright robot); "
                          "set map.keep_out.robot = false and give boxes instead")
    # the frame after J1 at zero: NumPy (screw_chain), not the compiled FK (a second of a first run)
    shoulder = screw_chain(_truncated(model, 1)).home[:3, 3]
    r = top = 0.0
    if column:
        r = float(np.hypot(*(shoulder[:2] - o[:2]))) + COLUMN_MARGIN if column_radius is None else float(column_radius)
        top = float(max(shoulder[2], o[2]) + COLUMN_MARGIN) if column_top is None else float(column_top)
        if not r > 0:
            raise KinrelError(f"map.keep_out.column_radius_mm: expected > 0, got {r * 1e3:g} mm")
        if floor is not None and not top > floor:
            raise KinrelError(f"map.keep_out.column_top_mm: expected above the floor (z = {floor * 1e3:.0f} mm), "
                              f"got {top * 1e3:.0f} mm")
    if link_radius is not None and not float(link_radius) > 0:
        raise KinrelError(f"map.keep_out.link_radius_mm: expected > 0, got {link_radius!r} m")
    return KeepOut(column_axis=tuple(float(v) for v in o) if column else None,
                   column_radius=r if column else 0.0,
                   column_bottom=-np.inf if floor is None else float(floor),
                   column_top=top if column else 0.0,
                   floor=None if floor is None else float(floor),
                   link_radius=None if link_radius is None else float(link_radius), boxes=tuple(boxes))
