"""Measurement files: measured poses, commanded poses, joint angles with measured tool points.

Files are plain delimited text (see ``docs/measurement.md``); every reader converts to SI
(metres, radians) once, on reading, and names the file, line and field of a mistake.

* :func:`read_measurements` -> :class:`MeasurementSet` of :class:`PoseMeasurements`
  (repeated cycles per pose; several reflectors per pose give a tool orientation).
* :func:`read_commanded` -> :class:`CommandedPose` per pose id.
* :func:`read_joint_poses` -> :class:`JointPoseData` (calibration data).

Orientation angles ``a, b, c`` are rotations about x, y and z composed as the FANUC
W, P, R fixed-axis angles: ``R = Rz(c) @ Ry(b) @ Rx(a)`` (ISO 9283 names the angles but
leaves the composition to the manufacturer).
"""
from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from kinrel._core.display import field_item, quantity, summary
from kinrel._core.units import ANGLE_UNITS
from kinrel._core.validation import KinrelError, KinrelWarning, as_float_array, check_choice
from kinrel.geometry.rotations import make_transform, matrix_to_wpr, wpr_to_matrix
from kinrel.measurement._common import _readonly, _tuple_of, _unit_factors
from kinrel.measurement.registration import kabsch

__all__ = [
    "PoseMeasurements",
    "MeasurementSet",
    "CommandedPose",
    "JointPoseData",
    "read_measurements",
    "read_commanded",
    "read_joint_poses",
]


# --------------------------------------------------------------------------------------
# Delimited text tables
# --------------------------------------------------------------------------------------

_FIELD_ALIASES = {
    "pose_id": ("pose_id", "pose", "id", "pose_name"),
    "reflector": ("reflector", "reflector_id", "target", "smr", "point"),
    "x": ("x",), "y": ("y",), "z": ("z",),
    "a": ("a", "w", "rx"), "b": ("b", "p", "ry"), "c": ("c", "r", "rz"),
    "skip": ("skip", "-", "_"),
}
_ALIAS = {alias: name for name, aliases in _FIELD_ALIASES.items() for alias in aliases}
_JOINT_PREFIXES = ("j", "q", "joint_", "joint")

# Default column layouts of header-less files, by number of fields.
_MEAS_LAYOUTS = {
    4: ("pose_id", "x", "y", "z"),
    5: ("pose_id", "reflector", "x", "y", "z"),
    7: ("pose_id", "x", "y", "z", "a", "b", "c"),
}
_CMD_LAYOUTS = {
    4: ("pose_id", "x", "y", "z"),
    7: ("pose_id", "x", "y", "z", "a", "b", "c"),
}


def _field_name(token: str, *, joints: bool) -> str | None:
    t = token.strip().lower()
    if t in _ALIAS:
        return _ALIAS[t]
    if joints:
        for pre in _JOINT_PREFIXES:
            if t.startswith(pre) and t[len(pre):].isdigit() and int(t[len(pre):]) >= 1:
                return f"j{int(t[len(pre):])}"
    return None


def _split(line: str) -> list[str]:
    if "," in line:
        parts = line.split(",")
    elif ";" in line:
        parts = line.split(";")
    else:
        parts = line.split()
    parts = [p.strip() for p in parts]
    if len(parts) > 1 and parts[-1] == "":  # trailing delimiter
        parts = parts[:-1]
    return parts


def _read_text(source) -> tuple[str, str]:
    """(text, label) from a path or from an object with ``read()``."""
    if hasattr(source, "read"):
        return source.read(), getattr(source, "name", "<stream>")
    path = os.fspath(source)
    try:
        with open(path, encoding="utf-8-sig") as fh:
            return fh.read(), path
    except OSError as exc:
        raise KinrelError(f"measurement file: cannot read {path!r} ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise KinrelError(f"measurement file: {path!r} is not UTF-8 text") from None


def _parse_rows(text: str, label: str, columns, layouts, *, joints: bool, what: str):
    """Rows of a delimited text table as (line_number, {field: token}), plus field names."""
    lines = [(i + 1, ln.split("#", 1)[0].strip()) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln]
    if not lines:
        raise KinrelError(f"{label}: expected {what} rows, got an empty file")
    names = None
    if columns is not None:
        if isinstance(columns, str):
            columns = [c for c in columns.split(",")]
        names = []
        for c in columns:
            f = _field_name(str(c), joints=joints)
            if f is None:
                valid = sorted(set(_ALIAS) - {"-", "_"})
                raise KinrelError(
                    f"columns: expected names among {', '.join(valid)}{' or j1, j2, ...' if joints else ''}; got {c!r}"
                )
            names.append(f)
    first_no, first = lines[0]
    tokens = _split(first)
    header_fields = [_field_name(t, joints=joints) for t in tokens]
    is_header = all(f is not None for f in header_fields) and any(
        f not in ("pose_id", "reflector", "skip") for f in header_fields)
    if is_header:
        lines = lines[1:]
        if names is None:
            names = header_fields
        if not lines:
            raise KinrelError(f"{label}: expected {what} rows after the header on line {first_no}, got none")
    if names is None:
        n = len(tokens)
        if n not in layouts:
            shown = "; ".join(f"{k}: {', '.join(v)}" for k, v in layouts.items())
            raise KinrelError(
                f"{label}, line {first_no}: expected one of the header-less layouts ({shown}) or a header/columns "
                f"option, got {n} field(s)"
            )
        names = list(layouts[n])
    real = [f for f in names if f != "skip"]
    dup = sorted({f for f in real if real.count(f) > 1})
    if dup:
        raise KinrelError(f"{label}: columns: expected each field once, got {', '.join(dup)} more than once")
    for need in ("x", "y", "z"):
        if need not in names:
            raise KinrelError(f"{label}: columns: expected x, y and z columns, got {', '.join(names)}")
    ori = [f for f in ("a", "b", "c") if f in names]
    if ori and len(ori) != 3:
        raise KinrelError(f"{label}: columns: expected all of a, b, c or none, got only {', '.join(ori)}")
    rows = []
    for no, ln in lines:
        toks = _split(ln)
        if len(toks) != len(names):
            raise KinrelError(
                f"{label}, line {no}: expected {len(names)} fields ({', '.join(names)}), got {len(toks)}"
            )
        rows.append((no, dict(zip(names, toks))))
    return rows, names


def _number(tok: str, label: str, no: int, fld: str, scale: float) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise KinrelError(f"{label}, line {no}, field {fld}: expected a number, got {tok!r}") from None
    if not math.isfinite(v):
        raise KinrelError(f"{label}, line {no}, field {fld}: expected a finite number, got {tok!r}")
    if abs(v * scale) > _MAX_SI:
        raise KinrelError(f"{label}, line {no}, field {fld}: expected a measured value (at most {_MAX_SI:g} m or rad "
                          f"in magnitude), got {tok!r}; check the file's unit (--length-unit, --angle-unit)")
    return v * scale


#: the largest magnitude a measured coordinate or angle may have in SI (1000 km): beyond it, squares overflow
_MAX_SI = 1e6


def _ident(tok: str, label: str, no: int, fld: str) -> str:
    if tok == "":
        raise KinrelError(f"{label}, line {no}, field {fld}: expected an identifier, got an empty field")
    return tok


def _numbers(rec: dict, fields, label: str, no: int, scale: float) -> list[float]:
    """The fields of one row as numbers times ``scale``."""
    return [_number(rec[f], label, no, f, scale) for f in fields]


def _joint_columns(names) -> list[str]:
    """The joint fields ``j1, j2, ...`` among the column names, in joint order."""
    return sorted((f for f in names if f.startswith("j")), key=lambda f: int(f[1:]))


# --------------------------------------------------------------------------------------
# Measured and commanded poses
# --------------------------------------------------------------------------------------

@summary("pose_id", field_item("positions", "positions_m"), "orientation_source",
         field_item(lambda p: len(p.reflector_ids) or None, "reflectors"))
@dataclass(frozen=True)
class PoseMeasurements:
    """The measured cycles of one pose, SI units.

    Attributes
    ----------
    pose_id : str
        Pose identifier as written in the file.
    positions : numpy.ndarray, shape (n, 3)
        Tool point per cycle (m): the reflector centroid when there are reflectors.
    orientations : numpy.ndarray, shape (n, 3), or None
        Tool orientation ``(a, b, c)`` per cycle (rad), W,P,R composition.
    orientation_source : {"file", "reflectors", "none"}
        ``"reflectors"``: best-fit rotation of each cycle's constellation relative to
        the mean constellation (so the angles are small and relative, not absolute).
    reflectors : numpy.ndarray, shape (n, r, 3), or None
        Reflector positions per cycle (m).
    reflector_ids : tuple of str
        Reflector identifiers in cycle order (empty without reflectors).
    lines : tuple of int, length n
        Line number of each cycle's first row in the file.
    """

    pose_id: str
    positions: np.ndarray
    orientations: np.ndarray | None = None
    orientation_source: Literal["file", "reflectors", "none"] = "none"
    reflectors: np.ndarray | None = None
    reflector_ids: tuple[str, ...] = ()
    lines: tuple[int, ...] = ()

    def __post_init__(self):
        P = as_float_array(self.positions, "positions", tail=(None, 3))
        if P.ndim != 2 or P.shape[0] < 1:
            raise KinrelError(f"positions: expected shape (n, 3) with n >= 1, got {P.shape}")
        n = P.shape[0]
        object.__setattr__(self, "pose_id", str(self.pose_id))
        object.__setattr__(self, "positions", _readonly(P))
        check_choice(self.orientation_source, "orientation_source", ("file", "reflectors", "none"))
        if self.orientations is not None:
            O = as_float_array(self.orientations, "orientations", tail=(None, 3))
            if O.shape != (n, 3):
                raise KinrelError(f"orientations: expected shape ({n}, 3), got {O.shape}")
            object.__setattr__(self, "orientations", _readonly(O))
            if self.orientation_source == "none":
                object.__setattr__(self, "orientation_source", "file")
        elif self.orientation_source != "none":
            raise KinrelError(f"orientation_source: expected 'none' without orientations, got {self.orientation_source!r}")
        if self.reflectors is not None:
            Rf = as_float_array(self.reflectors, "reflectors", tail=(None, 3))
            if Rf.ndim != 3 or Rf.shape[0] != n:
                raise KinrelError(f"reflectors: expected shape ({n}, r, 3), got {Rf.shape}")
            if len(self.reflector_ids) != Rf.shape[1]:
                raise KinrelError(f"reflector_ids: expected {Rf.shape[1]} ids, got {len(self.reflector_ids)}")
            object.__setattr__(self, "reflectors", _readonly(Rf))
        object.__setattr__(self, "reflector_ids", tuple(str(r) for r in self.reflector_ids))
        object.__setattr__(self, "lines", tuple(int(v) for v in self.lines))

    @property
    def n(self) -> int:
        """Number of cycles."""
        return int(self.positions.shape[0])


@summary(field_item(lambda m: len(m.poses), "poses"), field_item(lambda m: sum(p.positions.shape[0] for p in m.poses), "rows"), "source")
@dataclass(frozen=True)
class MeasurementSet:
    """All poses of one measurement file, in order of first appearance."""

    poses: tuple[PoseMeasurements, ...]
    source: str = ""

    def __post_init__(self):
        poses = _tuple_of(self.poses, PoseMeasurements, "poses")
        ids = [p.pose_id for p in poses]
        if len(set(ids)) != len(ids):
            raise KinrelError(f"poses: expected distinct pose ids, got {ids}")
        object.__setattr__(self, "poses", poses)

    @property
    def pose_ids(self) -> tuple[str, ...]:
        return tuple(p.pose_id for p in self.poses)

    def pose(self, pose_id: str) -> PoseMeasurements:
        """The pose with this id."""
        for p in self.poses:
            if p.pose_id == str(pose_id):
                return p
        raise KinrelError(f"pose_id: expected one of {', '.join(self.pose_ids)}; got {pose_id!r}")


@summary("pose_id", quantity("position", "position", "mm", fmt=".6g"), field_item(lambda c: c.orientation is not None, "orientation"),
         field_item(lambda c: c.joints is not None, "joints"))
@dataclass(frozen=True)
class CommandedPose:
    """A commanded (programmed) pose, SI units.

    Attributes
    ----------
    pose_id : str
    position : numpy.ndarray, shape (3,)
        Commanded tool point (m).
    orientation : numpy.ndarray, shape (3,), or None
        Commanded ``(a, b, c)`` (rad).
    joints : numpy.ndarray, shape (k,), or None
        Commanded joint angles (rad), as given.
    line : int
        Line number in the file (0 when built in code).
    """

    pose_id: str
    position: np.ndarray
    orientation: np.ndarray | None = None
    joints: np.ndarray | None = None
    line: int = 0

    def __post_init__(self):
        object.__setattr__(self, "pose_id", str(self.pose_id))
        p = as_float_array(self.position, "position", tail=(3,))
        if p.shape != (3,):
            raise KinrelError(f"position: expected shape (3,), got {p.shape}")
        object.__setattr__(self, "position", _readonly(p))
        if self.orientation is not None:
            o = as_float_array(self.orientation, "orientation", tail=(3,))
            if o.shape != (3,):
                raise KinrelError(f"orientation: expected shape (3,), got {o.shape}")
            object.__setattr__(self, "orientation", _readonly(o))
        if self.joints is not None:
            j = as_float_array(self.joints, "joints", ndim_min=1)
            if j.ndim != 1:
                raise KinrelError(f"joints: expected shape (k,), got {j.shape}")
            object.__setattr__(self, "joints", _readonly(j))


def _reflector_pose(pid: str, rows, label: str, warn_collinear: bool = True) -> PoseMeasurements:
    """Group one pose's reflector rows into cycles (a cycle ends when a reflector repeats)."""
    order: list[str] = []
    for _, r, _ in rows:
        if r not in order:
            order.append(r)
    cycles, current = [], []
    for row in rows:
        if any(row[1] == c[1] for c in current):
            cycles.append(current)
            current = []
        current.append(row)
    cycles.append(current)
    for k, cyc in enumerate(cycles):
        got = [c[1] for c in cyc]
        if got != order:
            raise KinrelError(
                f"{label}, line {cyc[0][0]}: pose {pid!r} cycle {k + 1}: expected reflectors "
                f"{', '.join(order)} in this order, got {', '.join(got)}"
            )
    refl = np.array([[c[2] for c in cyc] for cyc in cycles])  # (n, r, 3)
    positions = refl.mean(axis=1)
    orientations, source = None, "none"
    if len(order) >= 3:
        mean_const = refl.mean(axis=0)
        sv = np.linalg.svd(mean_const - mean_const.mean(axis=0), compute_uv=False)
        if sv[1] > 1e-9 * max(sv[0], 1e-300) and sv[1] > 1e-9:
            R = kabsch(mean_const, refl)
            orientations, source = matrix_to_wpr(R), "reflectors"
        elif warn_collinear:
            warnings.warn(f"pose {pid!r}: reflectors are collinear; no orientation", KinrelWarning, stacklevel=3)
    return PoseMeasurements(pid, positions, orientations, source, refl, tuple(order),
                            tuple(c[0][0] for c in cycles))


def read_measurements(
    source,
    *,
    columns: Sequence[str] | str | None = None,
    length_unit: str = "mm",
    angle_unit: str = "deg",
    pose_id: str | None = None,
) -> MeasurementSet:
    """Read a measurement file (CSV) into SI units.

    Rows are ``pose_id, x, y, z`` (lengths), optionally ``a, b, c`` (angles), in cycle
    order. Several reflectors per pose are given by a ``reflector`` column: one cycle of a
    pose is one row per reflector, always in the same order, and a cycle ends when a
    reflector id repeats. Without a ``pose_id`` column the whole file is one pose
    (``pose_id`` argument, else the file name without extension). A first line made only
    of column names is a header; otherwise header-less layouts are recognised by their
    number of fields: 4 ``pose_id,x,y,z``; 5 ``pose_id,reflector,x,y,z``;
    7 ``pose_id,x,y,z,a,b,c``. ``#`` starts a comment; fields are separated by commas,
    semicolons or white space.

    The shared laser-tracker files (``reflector_id, x, y, z`` per row, one pose per
    file) are read with ``columns=("reflector", "x", "y", "z")``.

    Parameters
    ----------
    source : str, os.PathLike or text stream
        The file.
    columns : sequence of str or comma-separated str, optional
        Field of each column (names: pose_id, reflector, x, y, z, a, b, c, skip; aliases
        pose, id, target, w, p, r, ...). Overrides the header (which is then skipped).
    length_unit : {"mm", "m", "cm", "um", "in"}
        Unit of x, y, z in the file.
    angle_unit : {"deg", "rad", "mrad", "arcmin", "arcsec"}
        Unit of a, b, c in the file.
    pose_id : str, optional
        Pose name for files without a pose_id column.

    Returns
    -------
    MeasurementSet
        Poses in order of first appearance; positions (n, 3) in m, orientations (n, 3)
        in rad.

    Raises
    ------
    KinrelError
        On a malformed file; the message gives the file and the line number.
    """
    ls, an = _unit_factors(length_unit, angle_unit)
    text, label = _read_text(source)
    rows, names = _parse_rows(text, label, columns, _MEAS_LAYOUTS, joints=False, what="measurement")
    if any(f.startswith("j") for f in names):
        raise KinrelError(f"{label}: columns: joint angles belong in the commanded-pose file, got {', '.join(names)}")
    has_pose = "pose_id" in names
    has_refl = "reflector" in names
    has_ori = "a" in names
    if has_refl and has_ori:
        raise KinrelError(f"{label}: columns: expected either a reflector column or a, b, c orientation, got both")
    default_id = pose_id if pose_id is not None else (
        os.path.splitext(os.path.basename(label))[0] if label and not label.startswith("<") else "pose")
    grouped: dict[str, list] = {}
    for no, rec in rows:
        pid = _ident(rec["pose_id"], label, no, "pose_id") if has_pose else str(default_id)
        xyz = _numbers(rec, ("x", "y", "z"), label, no, ls)
        abc = _numbers(rec, ("a", "b", "c"), label, no, an) if has_ori else None
        refl = _ident(rec["reflector"], label, no, "reflector") if has_refl else None
        grouped.setdefault(pid, []).append((no, refl, xyz, abc))
    poses = []
    for pid, recs in grouped.items():
        if has_refl:
            poses.append(_reflector_pose(pid, [(no, r, xyz) for no, r, xyz, _ in recs], label))
        else:
            P = np.array([r[2] for r in recs])
            O = np.array([r[3] for r in recs]) if has_ori else None
            poses.append(PoseMeasurements(pid, P, O, "file" if has_ori else "none",
                                          lines=tuple(r[0] for r in recs)))
    return MeasurementSet(tuple(poses), label)


def read_commanded(
    source,
    *,
    columns: Sequence[str] | str | None = None,
    length_unit: str = "mm",
    angle_unit: str = "deg",
) -> dict[str, CommandedPose]:
    """Read commanded poses (and joint angles) per pose id into SI units.

    Rows are ``pose_id, x, y, z`` optionally followed by ``a, b, c`` and joint angles
    ``j1, j2, ...`` (joint columns need a header or ``columns``). Header-less layouts:
    4 ``pose_id,x,y,z``; 7 ``pose_id,x,y,z,a,b,c``.

    Parameters
    ----------
    source : str, os.PathLike or text stream
    columns : sequence of str, optional
        As in :func:`read_measurements`, plus ``j1``, ``j2``, ... (or ``q1``, ``joint_1``).
    length_unit, angle_unit : str
        Units of the file (joint angles use ``angle_unit``).

    Returns
    -------
    dict of str to CommandedPose
        In file order.
    """
    ls, an = _unit_factors(length_unit, angle_unit)
    text, label = _read_text(source)
    rows, names = _parse_rows(text, label, columns, _CMD_LAYOUTS, joints=True, what="commanded-pose")
    if "pose_id" not in names:
        raise KinrelError(f"{label}: columns: expected a pose_id column, got {', '.join(names)}")
    if "reflector" in names:
        raise KinrelError(f"{label}: columns: a commanded pose has no reflector column")
    jcols = _joint_columns(names)
    if jcols and [int(f[1:]) for f in jcols] != list(range(1, len(jcols) + 1)):
        raise KinrelError(f"{label}: columns: expected joints j1..jk without gaps, got {', '.join(jcols)}")
    out: dict[str, CommandedPose] = {}
    for no, rec in rows:
        pid = _ident(rec["pose_id"], label, no, "pose_id")
        if pid in out:
            raise KinrelError(f"{label}, line {no}: pose {pid!r} already commanded on line {out[pid].line}")
        xyz = _numbers(rec, ("x", "y", "z"), label, no, ls)
        abc = _numbers(rec, ("a", "b", "c"), label, no, an) if "a" in names else None
        q = _numbers(rec, jcols, label, no, an) if jcols else None
        out[pid] = CommandedPose(pid, xyz, abc, q, no)
    return out


# --------------------------------------------------------------------------------------
# Joint angles with measured tool points (calibration data)
# --------------------------------------------------------------------------------------

@summary(field_item(lambda d: d.q.shape[0], "poses"), field_item(lambda d: d.q.shape[-1], "joints"),
         field_item(lambda d: d.orientations is not None, "orientations"), "source")
@dataclass(frozen=True)
class JointPoseData:
    """Joint angles with the measured tool point (and orientation) of each row, SI units.

    Attributes
    ----------
    q : numpy.ndarray, shape (K, n)
        Joint angles (rad).
    positions : numpy.ndarray, shape (K, 3)
        Measured tool points (m).
    orientations : numpy.ndarray, shape (K, 3), or None
        Measured W,P,R angles (rad).
    pose_ids : tuple of str
        From a ``pose_id`` column, else the line numbers.
    lines : tuple of int
        Line number of each row.
    source : str
    """

    q: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray | None
    pose_ids: tuple[str, ...]
    lines: tuple[int, ...]
    source: str = ""

    def __post_init__(self):
        for f in ("q", "positions", "orientations"):
            object.__setattr__(self, f, _readonly(getattr(self, f)))

    @property
    def measured(self) -> np.ndarray:
        """Points (K, 3), or poses (K, 4, 4) when orientations were given."""
        if self.orientations is None:
            return np.array(self.positions)
        return make_transform(wpr_to_matrix(self.orientations), self.positions)


def read_joint_poses(
    source,
    n_joints: int,
    *,
    columns: Sequence[str] | str | None = None,
    joint_unit: str = "rad",
    length_unit: str = "mm",
    angle_unit: str = "deg",
) -> JointPoseData:
    """Read calibration data: one row per measured pose, ``j1..jn, x, y, z`` (+ ``a, b, c``).

    Fields are separated by commas, semicolons or white space; ``#`` starts a comment; a
    first line of column names (``pose_id``, ``j1`` ... ``jn``, ``x, y, z``, ``a, b, c``,
    ``skip``) is a header. Header-less layouts by number of fields: ``n+3``
    ``j1..jn,x,y,z``; ``n+4`` ``pose_id,j1..jn,x,y,z``; ``n+6`` ``j1..jn,x,y,z,a,b,c``;
    ``n+7`` with a leading ``pose_id``.

    Parameters
    ----------
    source : str, os.PathLike or text stream
    n_joints : int
        Number of joints of the robot.
    columns : sequence of str or comma-separated str, optional
        Field of each column (overrides a header).
    joint_unit : {"rad", "deg", ...}
        Unit of the joint angles.
    length_unit : {"mm", "m", ...}
        Unit of x, y, z.
    angle_unit : {"deg", "rad", ...}
        Unit of a, b, c.

    Returns
    -------
    JointPoseData
    """
    n = int(n_joints)
    js = check_choice(joint_unit, "joint_unit", ANGLE_UNITS)
    ls, an = _unit_factors(length_unit, angle_unit)
    text, label = _read_text(source)
    jn = tuple(f"j{i + 1}" for i in range(n))
    layouts = {n + 3: jn + ("x", "y", "z"), n + 4: ("pose_id",) + jn + ("x", "y", "z"),
               n + 6: jn + ("x", "y", "z", "a", "b", "c"), n + 7: ("pose_id",) + jn + ("x", "y", "z", "a", "b", "c")}
    rows, names = _parse_rows(text, label, columns, layouts, joints=True, what="joint/position")
    if "reflector" in names:
        raise KinrelError(f"{label}: columns: a calibration file has no reflector column (one tool point per row)")
    jcols = _joint_columns(names)
    if jcols != list(jn):
        raise KinrelError(f"{label}: columns: expected joints {', '.join(jn)} for a {n}-joint robot, "
                          f"got {', '.join(jcols) or 'none'}")
    has_ori = "a" in names
    q, P, O, ids, lines = [], [], [], [], []
    for no, rec in rows:
        q.append(_numbers(rec, jn, label, no, js))
        P.append(_numbers(rec, ("x", "y", "z"), label, no, ls))
        if has_ori:
            O.append(_numbers(rec, ("a", "b", "c"), label, no, an))
        ids.append(_ident(rec["pose_id"], label, no, "pose_id") if "pose_id" in names else str(no))
        lines.append(no)
    return JointPoseData(np.array(q), np.array(P), np.array(O) if has_ori else None, tuple(ids), tuple(lines),
                         label)
