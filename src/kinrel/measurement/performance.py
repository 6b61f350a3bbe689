"""ISO 9283 pose accuracy and repeatability, and the test-cube poses.

* :func:`pose_repeatability` — ``RP_l = l̄ + 3 S_l`` and ``RP_a,b,c = ±3 S_a,b,c``.
* :func:`pose_accuracy` — ``AP_P = |P̄ − P_c|`` and ``AP_a = ā − a_c`` (etc.).
* :func:`iso9283` — both for every pose of a :class:`~kinrel.measurement.MeasurementSet`,
  as an :class:`ISO9283Report` (text table, JSON-ready dictionary).
* :func:`iso_test_cube_poses` — the poses P1…P5 on a diagonal plane of the test cube.

Orientation angles are W,P,R (rad); means of angles are wrap-aware.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Mapping

import numpy as np

from kinrel._core.display import dataframe, field_item, quantity, summary, vector_columns
from kinrel._core.validation import KinrelError, as_float_array, check_choice, check_positive
from kinrel.geometry.rotations import make_transform
from kinrel.measurement._common import _output_scales, _readonly, _tuple_of
from kinrel.measurement.io import CommandedPose, MeasurementSet

__all__ = [
    "PoseRepeatability",
    "PoseAccuracy",
    "ISO9283Pose",
    "ISO9283Report",
    "pose_repeatability",
    "pose_accuracy",
    "iso9283",
    "iso_test_cube_poses",
]


def _wrap(angle):
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(angle, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _circular_mean(angles: np.ndarray, axis: int = 0) -> np.ndarray:
    """Mean of angles close to each other (rad): reference + mean of wrapped offsets."""
    ref = np.take(angles, 0, axis=axis)
    return _wrap(np.expand_dims(ref, axis) + np.mean(_wrap(angles - np.expand_dims(ref, axis)), axis=axis, keepdims=True)).squeeze(axis)


@summary("n", quantity("RP", "rp", "mm", fmt=".4g"), quantity("l_mean", "l_mean", "mm", fmt=".4g"), quantity("S_l", "s_l", "mm", fmt=".4g"),
         quantity("RP_abc", "rp_orientation", "deg", fmt=".3g"))
@dataclass(frozen=True)
class PoseRepeatability:
    """ISO 9283 pose repeatability of one measuring point (SI units).

    Attributes
    ----------
    n : int
        Number of cycles.
    barycentre : numpy.ndarray, shape (3,)
        Mean attained position ``P̄`` (m).
    l_mean, s_l : float
        Mean and standard deviation (n - 1) of ``l_j = |P_j - P̄|`` (m).
    rp : float
        ``RP_l = l_mean + 3 s_l`` (m).
    mean_orientation : numpy.ndarray, shape (3,), or None
        ``(ā, b̄, c̄)`` (rad, wrap-aware mean).
    s_orientation : numpy.ndarray, shape (3,), or None
        ``(S_a, S_b, S_c)`` (rad, n - 1).
    rp_orientation : numpy.ndarray, shape (3,), or None
        ``(RP_a, RP_b, RP_c) = 3 S`` (rad): the repeatability is ``±`` this value.
    """

    n: int
    barycentre: np.ndarray
    l_mean: float
    s_l: float
    rp: float
    mean_orientation: np.ndarray | None = None
    s_orientation: np.ndarray | None = None
    rp_orientation: np.ndarray | None = None

    def __post_init__(self):
        if int(self.n) < 2:
            raise KinrelError(f"n: expected at least 2 cycles, got {self.n}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "barycentre", _readonly(as_float_array(self.barycentre, "barycentre", tail=(3,))))
        for f in ("l_mean", "s_l", "rp"):
            object.__setattr__(self, f, float(getattr(self, f)))
        for f in ("mean_orientation", "s_orientation", "rp_orientation"):
            v = getattr(self, f)
            if v is not None:
                object.__setattr__(self, f, _readonly(as_float_array(v, f, tail=(3,))))


@summary(quantity("AP", "ap", "mm", fmt=".4g"), quantity("AP_xyz", "ap_xyz", "mm", fmt=".4g"),
         quantity("AP_abc", "ap_orientation", "deg", fmt=".3g"))
@dataclass(frozen=True)
class PoseAccuracy:
    """ISO 9283 pose accuracy (SI units).

    Attributes
    ----------
    ap : float
        ``AP_P = |P̄ - P_c|`` (m).
    ap_xyz : numpy.ndarray, shape (3,)
        ``(AP_x, AP_y, AP_z) = P̄ - P_c`` (m).
    ap_orientation : numpy.ndarray, shape (3,), or None
        ``(AP_a, AP_b, AP_c) = mean angle - commanded angle`` wrapped to (-pi, pi] (rad).
    """

    ap: float
    ap_xyz: np.ndarray
    ap_orientation: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "ap", float(self.ap))
        object.__setattr__(self, "ap_xyz", _readonly(as_float_array(self.ap_xyz, "ap_xyz", tail=(3,))))
        if self.ap_orientation is not None:
            object.__setattr__(self, "ap_orientation",
                               _readonly(as_float_array(self.ap_orientation, "ap_orientation", tail=(3,))))


def _positions_arg(positions) -> np.ndarray:
    P = as_float_array(positions, "positions", tail=(None, 3))
    if P.ndim != 2:
        raise KinrelError(f"positions: expected shape (n, 3), got {P.shape}")
    if P.shape[0] < 2:
        raise KinrelError(f"positions: expected at least 2 cycles, got {P.shape[0]}")
    return P


def _orientations_arg(orientations, n: int):
    if orientations is None:
        return None
    O = as_float_array(orientations, "orientations", tail=(None, 3))
    if O.shape != (n, 3):
        raise KinrelError(f"orientations: expected shape ({n}, 3) like positions, got {O.shape}")
    return O


def pose_repeatability(positions, orientations=None) -> PoseRepeatability:
    """ISO 9283 pose repeatability ``RP_l = l̄ + 3 S_l`` and ``RP_a,b,c = ±3 S_a,b,c``.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Attained positions ``P_j`` of one measuring point over n cycles (any length unit;
        the result is in the same unit).
    orientations : array_like, shape (n, 3), optional
        Attained ``(a, b, c)`` per cycle (rad).

    Returns
    -------
    PoseRepeatability
    """
    P = _positions_arg(positions)
    n = P.shape[0]
    bary = P.mean(axis=0)
    l = np.linalg.norm(P - bary, axis=1)
    l_mean = float(l.mean())
    s_l = float(np.sqrt(np.sum((l - l_mean) ** 2) / (n - 1)))
    mo = so = rpo = None
    O = _orientations_arg(orientations, n)
    if O is not None:
        mo = _circular_mean(O, axis=0)
        dev = _wrap(O - mo)
        so = np.sqrt(np.sum(dev ** 2, axis=0) / (n - 1))
        rpo = 3.0 * so
    return PoseRepeatability(n, bary, l_mean, s_l, l_mean + 3.0 * s_l, mo, so, rpo)


def pose_accuracy(positions, commanded_position, orientations=None, commanded_orientation=None) -> PoseAccuracy:
    """ISO 9283 pose accuracy ``AP_P = |P̄ - P_c|`` and ``AP_a = ā - a_c`` (etc.).

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Attained positions.
    commanded_position : array_like, shape (3,)
        Commanded position ``P_c`` (same unit).
    orientations : array_like, shape (n, 3), optional
        Attained ``(a, b, c)`` (rad).
    commanded_orientation : array_like, shape (3,), optional
        Commanded ``(a_c, b_c, c_c)`` (rad). Orientation accuracy needs both.

    Returns
    -------
    PoseAccuracy
    """
    P = as_float_array(positions, "positions", tail=(None, 3))
    if P.ndim != 2 or P.shape[0] < 1:
        raise KinrelError(f"positions: expected shape (n, 3) with n >= 1, got {P.shape}")
    c = as_float_array(commanded_position, "commanded_position", tail=(3,))
    if c.shape != (3,):
        raise KinrelError(f"commanded_position: expected shape (3,), got {c.shape}")
    d = P.mean(axis=0) - c
    apo = None
    if orientations is not None and commanded_orientation is not None:
        O = as_float_array(orientations, "orientations", tail=(None, 3))
        if O.shape != P.shape:
            raise KinrelError(f"orientations: expected shape {P.shape} like positions, got {O.shape}")
        oc = as_float_array(commanded_orientation, "commanded_orientation", tail=(3,))
        if oc.shape != (3,):
            raise KinrelError(f"commanded_orientation: expected shape (3,), got {oc.shape}")
        apo = _wrap(_circular_mean(O, axis=0) - oc)
    return PoseAccuracy(float(np.linalg.norm(d)), d, apo)


@summary("pose_id", "n", quantity("RP", "repeatability.rp", "mm", fmt=".4g"), quantity("AP", "accuracy.ap", "mm", fmt=".4g"),
         "orientation_source", field_item(lambda p: len(p.measuring_points) or None, "measuring_points"))
@dataclass(frozen=True)
class ISO9283Pose:
    """ISO 9283 figures of one pose: tool point and (with reflectors) each measuring point."""

    pose_id: str
    repeatability: PoseRepeatability
    accuracy: PoseAccuracy | None = None
    orientation_source: Literal["file", "reflectors", "none"] = "none"
    measuring_points: tuple[tuple[str, PoseRepeatability], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "pose_id", str(self.pose_id))
        if not isinstance(self.repeatability, PoseRepeatability):
            raise KinrelError("repeatability: expected a PoseRepeatability")
        if self.accuracy is not None and not isinstance(self.accuracy, PoseAccuracy):
            raise KinrelError("accuracy: expected a PoseAccuracy or None")
        check_choice(self.orientation_source, "orientation_source", ("file", "reflectors", "none"))
        object.__setattr__(self, "measuring_points", tuple((str(i), r) for i, r in self.measuring_points))

    @property
    def n(self) -> int:
        return self.repeatability.n


def _fmt(v: float | None, scale: float, width: int = 9, prec: int = 4) -> str:
    return f"{'-':>{width}}" if v is None else f"{v * scale:>{width}.{prec}f}"


@summary(field_item(lambda r: len(r.poses), "poses"), quantity("RP_max", "rp_max", "mm", fmt=".4g"),
         quantity("AP_max", "ap_max", "mm", fmt=".4g"), "source")
@dataclass(frozen=True)
class ISO9283Report:
    """ISO 9283 pose accuracy and repeatability of every pose of a measurement set."""

    poses: tuple[ISO9283Pose, ...]
    source: str = ""

    def __post_init__(self):
        poses = _tuple_of(self.poses, ISO9283Pose, "poses")
        object.__setattr__(self, "poses", poses)

    @property
    def rp_max(self) -> float:
        """Largest tool-point RP_l over the poses (m)."""
        return max(p.repeatability.rp for p in self.poses)

    @property
    def ap_max(self) -> float | None:
        """Largest tool-point AP_P over the poses with a commanded pose (m), or None."""
        v = [p.accuracy.ap for p in self.poses if p.accuracy is not None]
        return max(v) if v else None

    def to_dict(self, length_unit: str = "mm", angle_unit: str = "deg") -> dict:
        """A JSON-ready dictionary in the given units (see docs/measurement.md)."""
        ls, an = _output_scales(length_unit, angle_unit)

        def rep(r: PoseRepeatability) -> dict:
            return {"barycentre": [float(v) * ls for v in r.barycentre], "l_mean": r.l_mean * ls,
                    "s_l": r.s_l * ls, "rp": r.rp * ls}

        out_poses = []
        for p in self.poses:
            r = p.repeatability
            entry = {"pose_id": p.pose_id, "n": r.n, **rep(r), "ap": None}
            if p.accuracy is not None:
                a = p.accuracy
                entry["ap"] = {"ap_p": a.ap * ls, "ap_x": a.ap_xyz[0] * ls, "ap_y": a.ap_xyz[1] * ls,
                               "ap_z": a.ap_xyz[2] * ls}
                if a.ap_orientation is not None:
                    entry["ap"].update({f"ap_{k}": float(v) * an for k, v in zip("abc", a.ap_orientation)})
            entry["orientation_source"] = p.orientation_source
            if r.rp_orientation is not None:
                entry["rp_orientation"] = {k: float(v) * an for k, v in zip("abc", r.rp_orientation)}
                entry["s_orientation"] = {k: float(v) * an for k, v in zip("abc", r.s_orientation)}
            if p.measuring_points:
                entry["measuring_points"] = [{"id": i, "n": m.n, **rep(m)} for i, m in p.measuring_points]
            out_poses.append(entry)
        worst = max(self.poses, key=lambda p: p.repeatability.rp)
        with_ap = [p for p in self.poses if p.accuracy is not None]
        worst_ap = max(with_ap, key=lambda p: p.accuracy.ap) if with_ap else None
        refl = any(p.measuring_points for p in self.poses)
        tool = {
            "definition": "centroid of the reflectors of each cycle" if refl else "the measured point of each row",
            "rp_max": worst.repeatability.rp * ls,
            "rp_max_pose": worst.pose_id,
            "ap_max": None if worst_ap is None else worst_ap.accuracy.ap * ls,
            "ap_max_pose": None if worst_ap is None else worst_ap.pose_id,
        }
        return {"units": {"length": length_unit, "angle": angle_unit}, "source": self.source,
                "poses": out_poses, "tool_point": tool}

    def to_dataframe(self):
        """One row per pose (tool point; measuring points are in ``poses[k].measuring_points``) as a
        ``pandas.DataFrame`` (needs pandas): ``pose_id``, ``n``, ``rp_mm`` (RP_l), ``l_mean_mm``,
        ``s_l_mm``, the barycentre ``x_mm``, ``y_mm``, ``z_mm``, ``ap_mm`` (AP_P), ``ap_x_mm`` ...,
        ``rp_a_deg`` ... (± RP of the angles), ``ap_a_deg`` ..., ``orientation_source``; NaN where
        a figure is not available (no commanded pose, no orientation)."""
        nan3 = np.full(3, np.nan)
        reps = [p.repeatability for p in self.poses]
        accs = [p.accuracy for p in self.poses]
        cols = {"pose_id": [p.pose_id for p in self.poses], "n": np.array([r.n for r in reps]),
                **vector_columns(np.array([[r.rp, r.l_mean, r.s_l] for r in reps]), ["rp", "l_mean", "s_l"], "mm"),
                **vector_columns(np.array([r.barycentre for r in reps]), ["x", "y", "z"], "mm"),
                **vector_columns(np.array([[np.nan] if a is None else [a.ap] for a in accs]), ["ap"], "mm"),
                **vector_columns(np.array([nan3 if a is None else a.ap_xyz for a in accs]), ["ap_x", "ap_y", "ap_z"], "mm"),
                **vector_columns(np.array([nan3 if r.rp_orientation is None else r.rp_orientation for r in reps]),
                                 ["rp_a", "rp_b", "rp_c"], "deg"),
                **vector_columns(np.array([nan3 if a is None or a.ap_orientation is None else a.ap_orientation
                                           for a in accs]), ["ap_a", "ap_b", "ap_c"], "deg"),
                "orientation_source": [p.orientation_source for p in self.poses]}
        return dataframe(cols, "ISO9283Report")

    def table(self, length_unit: str = "mm", angle_unit: str = "deg") -> str:
        """A plain-text report table (one row per pose, tool point; measuring points below)."""
        ls, an = _output_scales(length_unit, angle_unit)
        lu, au = length_unit, angle_unit
        wid = max([10] + [len(p.pose_id) + 1 for p in self.poses] + [len(i) + 9 for p in self.poses for i, _ in p.measuring_points])
        head = (f"{'pose':<{wid}} {'n':>4} {'RP_l':>9} {'AP_P':>9} {'AP_x':>9} {'AP_y':>9} {'AP_z':>9}"
                f" {'RP_a':>9} {'RP_b':>9} {'RP_c':>9} {'AP_a':>9} {'AP_b':>9} {'AP_c':>9}")
        units = (f"{'':<{wid}} {'':>4} {'(' + lu + ')':>9} {'(' + lu + ')':>9} {'(' + lu + ')':>9} {'(' + lu + ')':>9}"
                 f" {'(' + lu + ')':>9} {'(±' + au + ')':>9} {'(±' + au + ')':>9} {'(±' + au + ')':>9}"
                 f" {'(' + au + ')':>9} {'(' + au + ')':>9} {'(' + au + ')':>9}")
        lines = [f"ISO 9283 pose accuracy (AP) and repeatability (RP){': ' + self.source if self.source else ''}",
                 head, units]
        for p in self.poses:
            r, a = p.repeatability, p.accuracy
            rpo = r.rp_orientation if r.rp_orientation is not None else [None] * 3
            apx = a.ap_xyz if a is not None else [None] * 3
            apo = a.ap_orientation if (a is not None and a.ap_orientation is not None) else [None] * 3
            lines.append(
                f"{p.pose_id:<{wid}} {r.n:>4} {_fmt(r.rp, ls)} {_fmt(None if a is None else a.ap, ls)}"
                + "".join(" " + _fmt(v, ls) for v in apx)
                + "".join(" " + _fmt(v, an) for v in rpo)
                + "".join(" " + _fmt(v, an) for v in apo)
            )
            for mid, m in p.measuring_points:
                lines.append(f"  {'point ' + mid:<{wid - 2}} {m.n:>4} {_fmt(m.rp, ls)}")
        if any(p.orientation_source == "reflectors" for p in self.poses):
            lines.append("orientation from the reflector constellation (best-fit rotation to its mean).")
        return "\n".join(lines)


def iso9283(measurements: MeasurementSet, commanded: Mapping[str, CommandedPose] | None = None) -> ISO9283Report:
    """ISO 9283 pose accuracy and repeatability of every pose of a measurement set.

    Parameters
    ----------
    measurements : MeasurementSet
        From :func:`read_measurements`.
    commanded : mapping of str to CommandedPose, optional
        Commanded poses by pose id (from :func:`read_commanded`); every measured pose
        must have one. Orientation accuracy needs an absolute orientation in both (a
        reflector-derived orientation is relative and gets none).

    Returns
    -------
    ISO9283Report
    """
    if not isinstance(measurements, MeasurementSet):
        raise KinrelError("measurements: expected a MeasurementSet (see read_measurements)")
    if commanded is not None:
        missing = [pid for pid in measurements.pose_ids if pid not in commanded]
        if missing:
            raise KinrelError(f"commanded: expected a commanded pose for every measured pose, missing {', '.join(missing)}")
    results = []
    for pm in measurements.poses:
        if pm.n < 2:
            raise KinrelError(f"pose {pm.pose_id!r}: expected at least 2 cycles, got {pm.n}")
        rep = pose_repeatability(pm.positions, pm.orientations)
        acc = None
        if commanded is not None:
            c = commanded[pm.pose_id]
            use_ori = pm.orientation_source == "file" and c.orientation is not None
            acc = pose_accuracy(pm.positions, c.position, pm.orientations if use_ori else None,
                                c.orientation if use_ori else None)
        mps = ()
        if pm.reflectors is not None:
            mps = tuple((rid, pose_repeatability(pm.reflectors[:, i, :])) for i, rid in enumerate(pm.reflector_ids))
        results.append(ISO9283Pose(pm.pose_id, rep, acc, pm.orientation_source, mps))
    return ISO9283Report(tuple(results), measurements.source)


# Diagonal planes of the cube: the plane contains the two cube edges parallel to axis k,
# through the corners where the other two cube coordinates are equal (+) or opposite (-).
_CUBE_PLANES = {
    "z+": (2, (1.0, 1.0)), "z-": (2, (1.0, -1.0)),
    "x+": (0, (1.0, 1.0)), "x-": (0, (1.0, -1.0)),
    "y+": (1, (1.0, 1.0)), "y-": (1, (1.0, -1.0)),
}


def iso_test_cube_poses(
    center,
    size: float,
    rotation=None,
    *,
    plane: Literal["z+", "z-", "x+", "x-", "y+", "y-"] = "z+",
    fraction: float = 0.1,
    tool_rotation=None,
) -> np.ndarray:
    """The ISO 9283 test poses P1…P5 on a diagonal plane of the test cube.

    ISO 9283 (§6.2): P1 is the centre of the cube (the intersection of the diagonals of
    the measuring plane); P2…P5 lie on the diagonals of the measuring plane — a
    rectangle through two opposite cube edges, of sides ``L`` and ``L√2`` — at a
    distance of ``fraction`` (10 % ± 2 %) of the length of that diagonal (``L√3``) from
    its corners, i.e. ``P_i = P1 + (1 - 2 fraction)(C_i - P1)``.

    In cube coordinates ``u, v, k`` (``k`` the axis of the two edges, ``u, v`` the other
    two in cyclic order, ``h = L/2``, ``s = ±1`` the plane's sign) the corners used are:
    P2 ``(+h, +s h, +h)``, P3 ``(-h, -s h, +h)``, P4 ``(-h, -s h, -h)``,
    P5 ``(+h, +s h, -h)`` — the two upper corners then the two lower ones, so P2–P3 and
    P4–P5 are the long sides (``L√2``) and P3–P4, P5–P2 the short ones (``L``).

    Parameters
    ----------
    center : array_like, shape (3,)
        Cube centre in the base frame (m).
    size : float
        Cube edge length ``L`` (m).
    rotation : array_like, shape (3, 3), optional
        Orientation of the cube's axes in the base frame (default: aligned).
    plane : {"z+", "z-", "x+", "x-", "y+", "y-"}
        Which diagonal plane (see above).
    fraction : float
        Distance of P2…P5 from the corners as a fraction of the plane's diagonal.
    tool_rotation : array_like, shape (3, 3), optional
        Tool orientation of all five poses (default: the cube's rotation).

    Returns
    -------
    numpy.ndarray, shape (5, 4, 4)
        Poses P1…P5 as homogeneous transforms.
    """
    c = as_float_array(center, "center", tail=(3,))
    if c.shape != (3,):
        raise KinrelError(f"center: expected shape (3,), got {c.shape}")
    L = check_positive(size, "size")
    f = float(fraction)
    if not (0.0 <= f < 0.5):
        raise KinrelError(f"fraction: expected a number in [0, 0.5), got {fraction!r}")
    k, (_, s) = check_choice(plane, "plane", _CUBE_PLANES)
    R = np.eye(3) if rotation is None else as_float_array(rotation, "rotation", tail=(3, 3))
    if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise KinrelError(f"rotation: expected a (3, 3) rotation matrix, got {R.shape if R.shape != (3, 3) else 'a non-rotation'}")
    Rt = R if tool_rotation is None else as_float_array(tool_rotation, "tool_rotation", tail=(3, 3))
    if Rt.shape != (3, 3) or not np.allclose(Rt.T @ Rt, np.eye(3), atol=1e-9) or np.linalg.det(Rt) < 0:
        raise KinrelError("tool_rotation: expected a (3, 3) rotation matrix")
    u, v = (k + 1) % 3, (k + 2) % 3
    h = L / 2.0
    corners_uvk = [(+h, +s * h, +h), (-h, -s * h, +h), (-h, -s * h, -h), (+h, +s * h, -h)]
    local = np.zeros((5, 3))
    for i, (cu, cv, ck) in enumerate(corners_uvk, start=1):
        local[i, u], local[i, v], local[i, k] = cu, cv, ck
    local[1:] *= (1.0 - 2.0 * f)
    positions = c + local @ R.T
    return make_transform(np.broadcast_to(Rt, (5, 3, 3)), positions)
