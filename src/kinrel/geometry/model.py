"""Immutable serial-arm models and their elementary-transform chain.

A :class:`RobotModel` stores its kinematic convention explicitly:

``"dh"`` (standard Denavit-Hartenberg, with Hayati's beta)
    ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)`` with
    ``theta_i = offset_i + q_mech_i``. ``beta_i`` (nominally 0) is Hayati's rotation about
    the new y axis: it lets a small misalignment of two nominally parallel consecutive axes
    be expressed continuously (plain DH jumps: its common normal is undefined there).
``"mdh"`` (modified DH, Craig)
    ``A_i = Rx(alpha_i) Tx(a_i) Ry(beta_i) Rz(theta_i) Tz(d_i)`` (``alpha_i, a_i`` are
    Craig's ``alpha_{i-1}, a_{i-1}``: the twist and length *before* joint i).
``"frame"`` (general frames, URDF-like)
    ``A_i = Origin_i * Joint(axis_i, q_mech_i)`` with ``Origin_i`` any rigid transform,
    ``axis_i`` any unit vector and ``Joint`` a rotation about the axis (revolute joint) or a
    translation along it (prismatic joint). In the chain, ``Origin_i = Tx(x_i) Ty(y_i)
    Tz(z_i) R0_i`` with ``x_i, y_i, z_i`` the origin's translation in the parent frame (their
    nominal values) and ``R0_i`` its rotation, followed by the small rotations ``Rx(rx_i)
    Ry(ry_i) Rz(rz_i)`` about the joint frame's own axes (nominally 0; well defined at every
    origin rotation, unlike Euler-angle increments) and by the joint zero: ``theta_i``
    (revolute) or ``d_i`` (prismatic), nominally 0. Named joints (``joint_names``, e.g. from
    a URDF) name these parameters after the joint: ``<joint>.x, .y, .z, .roll, .pitch,
    .yaw`` and ``<joint>.theta`` / ``<joint>.d``; unnamed joints use ``x_i, y_i, z_i, rx_i,
    ry_i, rz_i, theta_i`` (i = 1..n).

Whatever the convention, the model compiles to one flat chain of elementary transforms
(``Tx, Ty, Tz, Rx, Ry, Rz`` or a constant 4x4). Each elementary carries a nominal value,
the mechanical joint it is driven by (if any) and the name of the geometric error
parameter it represents. FK, both Jacobians and the Monte Carlo kernels work on that
chain, so every convention gets the same exact, closed-form derivatives.

Joint conventions
-----------------
Users give joint angles in the *user* convention (e.g. the FANUC controller's, where J3
is measured from the horizontal). The model maps them to mechanical angles with an
affine coupling ``q_mech = coupling @ q_user``. Joint limits are stored on mechanical
angles (that is how the maker's robot description gives them) and checked there.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType
from typing import Any, Literal, Mapping

import numpy as np
from numpy.typing import ArrayLike

from kinrel._core.display import field_item, summary
from kinrel._core.validation import KinrelError, as_float_array, check_choice
from kinrel.geometry.rotations import is_rotation, make_transform, rotx, roty, rotz

__all__ = ["RobotModel", "Chain", "Convention", "JointType", "TX", "TY", "TZ", "RX", "RY", "RZ", "CONST"]

Convention = Literal["dh", "mdh", "frame"]
_CONVENTIONS = ("dh", "mdh", "frame")
JointType = Literal["revolute", "prismatic"]
_JOINT_TYPES = ("revolute", "prismatic")

# elementary kinds
TX, TY, TZ, RX, RY, RZ, CONST = 0, 1, 2, 3, 4, 5, 6
_KIND_NAMES = ("tx", "ty", "tz", "rx", "ry", "rz", "const")

BASE_TOOL_PARAMS = ("x", "y", "z", "rx", "ry", "rz")
_BT_KINDS = (TX, TY, TZ, RX, RY, RZ)
# the elementaries of one DH / MDH joint, in order (theta is driven by the joint)
_JOINT_ELEMENTS = {
    "dh": ((RZ, "theta"), (TZ, "d"), (TX, "a"), (RX, "alpha"), (RY, "beta")),
    "mdh": ((RX, "alpha"), (TX, "a"), (RY, "beta"), (RZ, "theta"), (TZ, "d")),
}
# the error parameters of one general-frame joint, in chain order: the origin's translation
# (parent frame), small rotations about the joint frame's axes, the joint zero (theta or d);
# named joints use the URDF words for the rotations
_FRAME_KINDS = ("x", "y", "z", "rx", "ry", "rz")
_FRAME_SUFFIX = {"x": "x", "y": "y", "z": "z", "rx": "roll", "ry": "pitch", "rz": "yaw", "theta": "theta", "d": "d"}


@dataclass(frozen=True, eq=False)
class Chain:
    """A flat elementary-transform chain (what the kernels consume).

    Attributes
    ----------
    kinds : (E,) int64
        TX, TY, TZ, RX, RY, RZ or CONST.
    values : (E,) float64
        Nominal value of each elementary (m or rad; 0 for CONST).
    joints : (E,) int64
        Mechanical joint index that adds to the value, or -1.
    params : (E,) int64
        Index into :attr:`RobotModel.parameter_names`, or -1 (CONST).
    const_index : (E,) int64
        Row of ``consts`` for CONST elements, else -1.
    consts : (C, 4, 4) float64
        Constant transforms.
    """

    kinds: np.ndarray
    values: np.ndarray
    joints: np.ndarray
    params: np.ndarray
    const_index: np.ndarray
    consts: np.ndarray

    @property
    def size(self) -> int:
        return int(self.kinds.shape[0])


def _axis_alignment(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is ``axis`` (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _check_transform(T: ArrayLike, name: str) -> np.ndarray:
    T = as_float_array(T, name)
    if T.shape != (4, 4):
        raise KinrelError(f"{name}: expected a 4x4 homogeneous transform, got shape {T.shape}")
    if not is_rotation(T[:3, :3], 1e-9):
        raise KinrelError(f"{name}: expected an orthonormal rotation block with det +1, got {np.round(T[:3, :3], 6).tolist()}")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-12):
        raise KinrelError(f"{name}: expected last row [0, 0, 0, 1], got {T[3].tolist()}")
    return T.copy()


def _freeze(a: ArrayLike) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@summary("name", "convention", field_item("n", "dof"), "joint_convention", field_item("ik", "ik"),
         field_item(lambda m: tuple(m.configurations), "configurations"))
@dataclass(frozen=True, eq=False)
class RobotModel:
    """An immutable serial arm of revolute (and, for general frames, prismatic) joints.

    Parameters
    ----------
    name : str
    convention : {"dh", "mdh", "frame"}
    a, d, alpha, offset, beta : (n,) float, optional
        DH/MDH geometry (m, rad). ``beta`` defaults to zeros.
    origins : (n, 4, 4) float, optional
        For ``"frame"``: the fixed transform before each joint.
    axes : (n, 3) float, optional
        For ``"frame"``: each joint's unit rotation axis in its own frame.
    base, tool : (4, 4) float
        Base (world -> chain root) and tool (flange -> tool point) transforms.
    limits : (n, 2) float
        Mechanical joint limits (rad).
    coupling : (n, n) float
        ``q_mech = coupling @ q_user``; identity by default.
    joint_convention : str
        Name of the user joint convention (e.g. ``"controller"``).
    configurations : mapping of str -> (n,) float
        Named configurations in the user convention (rad).
    description : str
    ik : str or None
        Name of a closed-form IK solver valid for this structure (``"fanuc"``), or None.
    joint_names : sequence of str, optional
        One unique name per joint (e.g. the URDF's). For ``"frame"`` models the error
        parameters are then named after them (``<joint>.x`` ... ``<joint>.theta``).
    joint_types : sequence of {"revolute", "prismatic"}, optional
        Default: all revolute. Prismatic joints need convention ``"frame"``, joint names and
        explicit limits (m).
    source : mapping of str -> str, optional
        Where the model was read from (``{"urdf": path, "base_link": ..., "tip_link": ...}``
        for a URDF), so that it can be written back (:func:`kinrel.geometry.write_urdf`).
    """

    name: str
    convention: Convention
    # Array fields are typed Any: array_like (or None) goes in, and after construction each is
    # a read-only float64 ndarray (a ... beta None for "frame", origins/axes None for DH/MDH).
    a: Any = None
    d: Any = None
    alpha: Any = None
    offset: Any = None
    beta: Any = None
    origins: Any = None
    axes: Any = None
    base: Any = field(default_factory=lambda: np.eye(4))
    tool: Any = field(default_factory=lambda: np.eye(4))
    limits: Any = None
    coupling: Any = None
    joint_convention: str = "mechanical"
    configurations: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    ik: str | None = None
    joint_names: Any = None
    joint_types: Any = None
    source: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if not isinstance(self.name, str) or not self.name:
            raise KinrelError(f"name: expected a non-empty string, got {self.name!r}")
        check_choice(self.convention, "convention", _CONVENTIONS)
        if self.convention in ("dh", "mdh"):
            for f in ("a", "d", "alpha", "offset"):
                if getattr(self, f) is None:
                    if f == "offset":
                        continue
                    raise KinrelError(f"{f}: required for convention {self.convention!r}, got None")
            n = len(np.atleast_1d(self.a))
            for f in ("a", "d", "alpha", "offset", "beta"):
                v = getattr(self, f)
                v = np.zeros(n) if v is None else as_float_array(v, f)
                if v.shape != (n,):
                    raise KinrelError(f"{f}: expected {n} values (one per joint), got shape {v.shape}")
                set_(f, _freeze(v))
            if self.origins is not None or self.axes is not None:
                raise KinrelError(f"origins/axes: only for convention 'frame', got convention {self.convention!r}")
        else:
            if self.origins is None or self.axes is None:
                raise KinrelError("origins, axes: required for convention 'frame'")
            o = as_float_array(self.origins, "origins", tail=(4, 4))
            if o.ndim != 3:
                raise KinrelError(f"origins: expected shape (n, 4, 4), got {o.shape}")
            n = o.shape[0]
            for i in range(n):
                _check_transform(o[i], f"origins[{i}]")
            ax = as_float_array(self.axes, "axes", tail=(3,))
            if ax.shape != (n, 3):
                raise KinrelError(f"axes: expected shape ({n}, 3), got {ax.shape}")
            norms = np.linalg.norm(ax, axis=1)
            if np.any(np.abs(norms - 1) > 1e-9):
                raise KinrelError(f"axes: expected unit vectors, got norms {np.round(norms, 9).tolist()}")
            set_("origins", _freeze(o))
            set_("axes", _freeze(ax))
            for f in ("a", "d", "alpha", "offset", "beta"):
                if getattr(self, f) is not None:
                    raise KinrelError(f"{f}: not used by convention 'frame' (use origins/axes)")
        if n < 1:
            raise KinrelError("joints: expected at least one joint, got 0")
        self._check_joint_fields(n)
        set_("base", _freeze(_check_transform(self.base, "base")))
        set_("tool", _freeze(_check_transform(self.tool, "tool")))
        if self.limits is None and "prismatic" in self.joint_types:
            raise KinrelError("limits: required for a model with prismatic joints (m for those, rad for revolute ones)")
        lim = np.tile([-np.pi, np.pi], (n, 1)) if self.limits is None else as_float_array(self.limits, "limits")
        if lim.shape != (n, 2):
            raise KinrelError(f"limits: expected shape ({n}, 2), got {lim.shape}")
        if np.any(lim[:, 0] >= lim[:, 1]):
            i = int(np.argmax(lim[:, 0] >= lim[:, 1]))
            raise KinrelError(f"limits[{i}]: expected lower < upper, got {lim[i].tolist()}")
        set_("limits", _freeze(lim))
        C = np.eye(n) if self.coupling is None else as_float_array(self.coupling, "coupling")
        if C.shape != (n, n):
            raise KinrelError(f"coupling: expected shape ({n}, {n}), got {C.shape}")
        if abs(np.linalg.det(C)) < 1e-12:
            raise KinrelError("coupling: expected an invertible joint-coupling matrix, got a singular one")
        set_("coupling", _freeze(C))
        configs = {}
        for k, v in dict(self.configurations).items():
            v = as_float_array(v, f"configurations[{k!r}]")
            if v.shape != (n,):
                raise KinrelError(f"configurations[{k!r}]: expected {n} joint values, got shape {v.shape}")
            configs[k] = _freeze(v)
        set_("configurations", MappingProxyType(configs))
        if self.ik is not None:
            check_choice(self.ik, "ik", ("fanuc",))
        set_("source", MappingProxyType({str(k): v for k, v in dict(self.source).items()}))

    def _check_joint_fields(self, n: int) -> None:
        """Validate and freeze ``joint_names`` (None or n unique names) and ``joint_types`` (n types)."""
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if self.joint_names is not None:
            names = self.joint_names
            if isinstance(names, str) or not all(isinstance(x, str) and x.strip() for x in names):
                raise KinrelError(f"joint_names: expected {n} non-empty names, got {names!r}")
            names = tuple(names)
            if len(names) != n:
                raise KinrelError(f"joint_names: expected {n} names (one per joint), got {len(names)}")
            if len(set(names)) != n:
                dup = sorted({x for x in names if names.count(x) > 1})
                raise KinrelError(f"joint_names: expected unique names, got {', '.join(dup)} more than once")
            set_("joint_names", names)
        types = ("revolute",) * n if self.joint_types is None else self.joint_types
        if isinstance(types, str):
            raise KinrelError(f"joint_types: expected {n} types (revolute or prismatic), got the text {types!r}")
        types = tuple(check_choice(t, "joint_types", _JOINT_TYPES) for t in types)
        if len(types) != n:
            raise KinrelError(f"joint_types: expected {n} types (one per joint), got {len(types)}")
        if "prismatic" in types:
            if self.convention != "frame":
                raise KinrelError(f"joint_types: prismatic joints need convention 'frame' (origins and axes), "
                                  f"got convention {self.convention!r}")
            if self.joint_names is None:
                raise KinrelError("joint_names: required with prismatic joints (their parameters are named "
                                  "<joint>.x ... <joint>.d)")
        set_("joint_types", types)

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        # pickle by the constructor arguments (the cached chains and the read-only
        # mapping are rebuilt), so that models travel to Dask workers
        from dataclasses import fields

        kwargs = {f.name: getattr(self, f.name) for f in fields(self)}
        kwargs["configurations"] = dict(self.configurations)
        kwargs["source"] = dict(self.source)
        return (_rebuild_model, (kwargs,))

    # ------------------------------------------------------------------ structure
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.limits.shape[0])

    @cached_property
    def prismatic(self) -> np.ndarray:
        """(n,) bool: which joints are prismatic (their values are lengths, m)."""
        return _freeze(np.array([t == "prismatic" for t in self.joint_types], dtype=bool))

    @cached_property
    def joint_labels(self) -> tuple[str, ...]:
        """The joints' names: ``joint_names``, or ``J1 .. Jn``."""
        return self.joint_names if self.joint_names is not None else tuple(f"J{i + 1}" for i in range(self.n))

    @cached_property
    def joint_parameter_names(self) -> tuple[str, ...]:
        """Per-joint geometric parameter kinds of this convention (of a revolute joint)."""
        if self.convention == "frame":
            return _FRAME_KINDS + ("theta",)
        return ("a", "d", "alpha", "theta", "beta")

    @cached_property
    def _slots(self) -> tuple[tuple[str, int, str], ...]:
        """(name, joint index or -1, kind) of every parameter, in parameter order.

        kind: ``a d alpha theta beta`` (DH/MDH), ``x y z rx ry rz theta d`` (frame; ``d`` is
        a prismatic joint's zero), or the base/tool component ``x ... rz`` (joint -1 for the
        base, -2 for the tool).
        """
        out = []
        for i in range(self.n):
            kinds = self.joint_parameter_names
            if self.convention == "frame" and self.joint_types[i] == "prismatic":
                kinds = _FRAME_KINDS + ("d",)
            for kind in kinds:
                if self.convention == "frame" and self.joint_names is not None:
                    name = f"{self.joint_names[i]}.{_FRAME_SUFFIX[kind]}"
                else:
                    name = f"{kind}_{i + 1}"
                out.append((name, i, kind))
        out += [(f"base_{p}", -1, p) for p in BASE_TOOL_PARAMS] + [(f"tool_{p}", -2, p) for p in BASE_TOOL_PARAMS]
        return tuple(out)

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of every geometric error parameter, in a fixed order.

        Per joint i (1-based): ``a_i, d_i, alpha_i, theta_i, beta_i`` (DH/MDH) or
        ``x_i, y_i, z_i, rx_i, ry_i, rz_i, theta_i`` (frame; with ``joint_names``:
        ``<joint>.x, .y, .z, .roll, .pitch, .yaw, .theta`` — ``.d`` for a prismatic joint);
        then ``base_x, base_y, base_z, base_rx, base_ry, base_rz`` and ``tool_x ... tool_rz``
        (small transforms applied after the nominal base and tool frames, in those frames' axes).
        """
        return tuple(s[0] for s in self._slots)

    @cached_property
    def joint_value_parameters(self) -> tuple[str, ...]:
        """The parameter of each joint's zero (its encoder error): ``theta_i`` or ``<joint>.theta`` / ``.d``, (n,)."""
        return tuple(name for name, j, kind in self._slots if j >= 0 and kind in ("theta", "d")
                     and (self.convention == "frame" or kind == "theta"))

    @cached_property
    def parameter_index(self) -> Mapping[str, int]:
        return MappingProxyType({k: i for i, k in enumerate(self.parameter_names)})

    @cached_property
    def nominal_parameters(self) -> np.ndarray:
        """Nominal value of every parameter (theta = the joint offset; frame x, y, z = the origin's translation), (P,)."""
        vals = np.zeros(len(self.parameter_names))
        for k, (_, i, kind) in enumerate(self._slots):
            if i < 0:
                continue
            if self.convention == "frame":
                if kind in ("x", "y", "z"):
                    vals[k] = self.origins[i][_FRAME_KINDS.index(kind), 3]
            else:
                vals[k] = (self.offset if kind == "theta" else getattr(self, kind))[i]
        return _freeze(vals)

    def chain(self, keep: np.ndarray | None = None) -> Chain:
        """Compile to an elementary chain.

        Parameters
        ----------
        keep : (P,) bool, optional
            Parameters to keep even when their nominal value is 0. By default all
            zero-valued, joint-free elementaries are dropped (an exact simplification);
            the Jacobian and the Monte Carlo kernels pass ``keep`` for parameters that vary.
        """
        if keep is None:
            return self._chain_min
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (len(self.parameter_names),):
            raise KinrelError(f"keep: expected {len(self.parameter_names)} flags, got shape {keep.shape}")
        return self._build_chain(keep)

    @cached_property
    def _chain_min(self) -> Chain:
        return self._build_chain(np.zeros(len(self.parameter_names), dtype=bool))

    @cached_property
    def _chain_full(self) -> Chain:
        return self._build_chain(np.ones(len(self.parameter_names), dtype=bool))

    def _build_chain(self, keep: np.ndarray) -> Chain:
        kinds: list[int] = []
        values: list[float] = []
        joints: list[int] = []
        params: list[int] = []
        cidx: list[int] = []
        consts: list[np.ndarray] = []
        idx = self.parameter_index
        nominal = self.nominal_parameters

        def elem(kind: int, p: int, joint: int = -1) -> None:
            v = nominal[p]
            if joint < 0 and v == 0.0 and not keep[p]:
                return
            kinds.append(kind)
            values.append(v)
            joints.append(joint)
            params.append(p)
            cidx.append(-1)

        def const(T: np.ndarray) -> None:
            if np.array_equal(T, np.eye(4)):
                return
            if kinds and kinds[-1] == CONST:  # two constants in a row: one product
                consts[-1] = consts[-1] @ T
                return
            kinds.append(CONST)
            values.append(0.0)
            joints.append(-1)
            params.append(-1)
            cidx.append(len(consts))
            consts.append(np.asarray(T, dtype=np.float64))

        const(self.base)
        for p, k in zip(BASE_TOOL_PARAMS, _BT_KINDS):
            elem(k, idx[f"base_{p}"])
        first = 0
        for i in range(self.n):
            if self.convention in _JOINT_ELEMENTS:
                for kind, pname in _JOINT_ELEMENTS[self.convention]:
                    elem(kind, idx[f"{pname}_{i + 1}"], i if pname == "theta" else -1)
                continue
            for k in range(3):  # the origin's translation, parent frame
                elem(_BT_KINDS[k], first + k)
            const(make_transform(self.origins[i][:3, :3]))
            for k in range(3, 6):  # small rotations about the joint frame's axes
                elem(_BT_KINDS[k], first + k)
            A, kind = self._joint_frames[i]
            const(A)
            elem(kind, first + 6, i)
            const(A.T)
            first += 7
        const(self.tool)
        for p, k in zip(BASE_TOOL_PARAMS, _BT_KINDS):
            elem(k, idx[f"tool_{p}"])
        consts_arr = np.array(consts) if consts else np.zeros((1, 4, 4))
        ints = lambda x: np.array(x, dtype=np.int64)  # noqa: E731
        return Chain(ints(kinds), np.array(values, dtype=np.float64), ints(joints), ints(params), ints(cidx), consts_arr)

    @cached_property
    def _joint_frames(self) -> tuple[tuple[np.ndarray, int], ...]:
        """Per general-frame joint: (A, kind) with ``A @ elementary(kind) @ A.T`` the joint's motion.

        An axis along +x, +y or +z needs no frame (A = I, the elementary about/along it); along
        -x, -y or -z a half turn A about another coordinate axis (exact entries); otherwise a
        frame whose z is the axis.
        """
        out = []
        for ax, typ in zip(self.axes, self.joint_types):
            off = 0 if typ == "prismatic" else 3
            k = int(np.argmax(np.abs(ax)))
            if np.count_nonzero(ax) == 1 and ax[k] > 0:
                out.append((np.eye(4), off + k))
            elif np.count_nonzero(ax) == 1:
                A = np.diag([-1.0, -1.0, -1.0, 1.0])
                A[(k + 1) % 3, (k + 1) % 3] = 1.0  # half turn about the next axis: maps +e_k to -e_k
                out.append((A, off + k))
            else:
                out.append((make_transform(_axis_alignment(ax)), off + 2))
        return tuple(out)

    # ------------------------------------------------------------------ joints
    def to_mechanical(self, q: ArrayLike) -> np.ndarray:
        """User joint angles (..., n) -> mechanical angles (..., n)."""
        q = np.asarray(q, dtype=np.float64)
        return q @ self.coupling.T

    def from_mechanical(self, q_mech: ArrayLike) -> np.ndarray:
        """Mechanical joint angles (..., n) -> user convention (..., n)."""
        q_mech = np.asarray(q_mech, dtype=np.float64)
        return q_mech @ np.linalg.inv(self.coupling).T

    def check_joints(self, q: ArrayLike, *, name: str = "q", limits: Literal["raise", "warn", "ignore"] = "raise") -> np.ndarray:
        """Validate joint angles (..., n) in the user convention; check mechanical limits."""
        q = as_float_array(q, name, tail=(self.n,))
        mode = check_choice(limits, "limits", ("raise", "warn", "ignore"))
        if mode != "ignore":
            qm = self.to_mechanical(q)
            lo, hi = self.limits[:, 0], self.limits[:, 1]
            bad = (qm < lo - 1e-12) | (qm > hi + 1e-12)
            if np.any(bad):
                where = np.argwhere(bad)[0]
                j = int(where[-1])
                f, u = (1e3, "mm") if self.joint_types[j] == "prismatic" else (180 / np.pi, "deg")
                label = f"J{j + 1}" if self.joint_names is None else f"J{j + 1} ({self.joint_names[j]})"
                msg = (
                    f"{name}: joint {label} (mechanical) = {qm[tuple(where)] * f:.4g} {u} is outside its limits "
                    f"[{lo[j] * f:.4g}, {hi[j] * f:.4g}] {u}"
                )
                if mode == "raise":
                    raise KinrelError(msg)
                import warnings

                from kinrel._core.validation import KinrelWarning

                warnings.warn(msg, KinrelWarning, stacklevel=2)
        return q

    def within_limits(self, q: ArrayLike) -> np.ndarray:
        """Boolean (...,): whether each configuration (user convention) is inside the limits."""
        qm = self.to_mechanical(q)
        return np.all((qm >= self.limits[:, 0] - 1e-12) & (qm <= self.limits[:, 1] + 1e-12), axis=-1)

    def configuration(self, name: str) -> np.ndarray:
        """A named configuration (user convention, rad)."""
        return np.array(check_choice(name, "configuration", self.configurations))

    # ------------------------------------------------------------------ variants
    def with_tool(self, tool: ArrayLike) -> RobotModel:
        """The same arm with another tool transform (flange -> tool point)."""
        return replace(self, tool=tool)

    def with_base(self, base: ArrayLike) -> RobotModel:
        return replace(self, base=base)

    def with_joint_convention(self, convention: Literal["user", "mechanical"]) -> RobotModel:
        """The same arm taking mechanical joint angles (identity coupling)."""
        check_choice(convention, "joint_convention", ("mechanical",))
        configs = {k: self.to_mechanical(v) for k, v in self.configurations.items()}
        return replace(self, coupling=None, joint_convention="mechanical", configurations=configs)

    def with_parameters(self, values: Mapping[str, float]) -> RobotModel:
        """A model whose nominal parameters are shifted by ``values`` (name -> increment).

        Used for calibrated models and to build perturbed arms in tests; base/tool
        increments compose a small ``Tx Ty Tz Rx Ry Rz`` transform onto base/tool. For general
        frames the increments are folded exactly into the joint origins (translation in the
        parent frame, small rotations after the origin's rotation, the joint zero as a rotation
        about / translation along the axis), so the result is again a plain frame model.
        """
        idx = self.parameter_index
        slots = self._slots
        upd: dict = {}
        inc = {-1: np.zeros(6), -2: np.zeros(6)}  # base, tool
        joint_inc: dict[str, np.ndarray] = {}
        for k, v in values.items():
            if k not in idx:
                raise KinrelError(
                    f"parameter: unknown name {k!r}; valid names look like {', '.join(self.parameter_names[:5])}, ..."
                )
            _, j, kind = slots[idx[k]]
            if j < 0:
                inc[j][BASE_TOOL_PARAMS.index(kind)] += float(v)
            else:
                joint_inc.setdefault(kind, np.zeros(self.n))[j] += float(v)
        if self.convention == "frame":
            zero = np.zeros(self.n)
            origins = np.array(self.origins)
            for i in range(self.n):
                O = origins[i]
                O[:3, 3] += [joint_inc.get(k, zero)[i] for k in ("x", "y", "z")]
                small = np.r_[0, 0, 0, [joint_inc.get(k, zero)[i] for k in _FRAME_KINDS[3:]]]
                O[:3, :3] = O[:3, :3] @ _small_transform(small)[:3, :3]
                A, motion = self._joint_frames[i]
                dz = joint_inc.get("d" if self.joint_types[i] == "prismatic" else "theta", zero)[i]
                if dz:  # the joint zero: a rotation about (translation along) the axis
                    origins[i] = O @ A @ _elem_T(motion, dz) @ A.T
            upd["origins"] = origins
        else:
            for kind, d in joint_inc.items():
                key = "offset" if kind == "theta" else kind
                upd[key] = getattr(self, key) + d
        if np.any(inc[-1]):
            upd["base"] = self.base @ _small_transform(inc[-1])
        if np.any(inc[-2]):
            upd["tool"] = self.tool @ _small_transform(inc[-2])
        return replace(self, **upd)

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description (SI units: m, rad; prismatic joints' limits in m)."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "dof": self.n,
            "convention": self.convention,
            "joint_convention": self.joint_convention,
            "joint_names": list(self.joint_labels),
            "joint_types": list(self.joint_types),
            "limits_rad": self.limits.tolist(),
            "configurations": {k: v.tolist() for k, v in self.configurations.items()},
            "closed_form_ik": self.ik is not None,
        }
        if self.convention != "frame":
            out["dh"] = {k: getattr(self, k).tolist() for k in ("a", "d", "alpha", "offset", "beta")}
        else:
            out["frames"] = {"origins": self.origins.tolist(), "axes": self.axes.tolist()}
        out["base"] = self.base.tolist()
        out["tool"] = self.tool.tolist()
        if self.source:
            out["source"] = dict(self.source)
        return out


def _rebuild_model(kwargs: dict[str, Any]) -> RobotModel:
    return RobotModel(**kwargs)


def _elem_T(kind: int, v: float) -> np.ndarray:
    T = np.eye(4)
    if kind < 3:
        T[kind, 3] = v
    else:
        T[:3, :3] = (rotx, roty, rotz)[kind - 3](v)
    return T


def _small_transform(v6: np.ndarray) -> np.ndarray:
    """Tx(x) Ty(y) Tz(z) Rx(rx) Ry(ry) Rz(rz)."""
    T = np.eye(4)
    for k, v in zip(_BT_KINDS, v6):
        T = T @ _elem_T(k, v)
    return T
