"""Study files (TOML): robot, tool, error model, targets, tolerance and estimator options.

Units: lengths and angles in a study file carry their unit in the key's suffix
(``_m``, ``_mm``, ``_um`` / ``_rad``, ``_deg``, ``_arcmin``, ``_arcsec``); everything is
converted to SI once, here. See ``docs/study-files.md`` for the complete format.
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from kinrel._core.display import field_item, summary
from kinrel._core.units import UNITS, scale, split_unit, to_si
from kinrel._core.validation import KinrelError, as_float_array
from kinrel.geometry.model import RobotModel
from kinrel.geometry.robots import get_robot
from kinrel.geometry.rotations import make_transform, wpr_to_matrix
from kinrel.uncertainty.errormodel import (
    GROUPS,
    ErrorModel,
    GeneralizedNormal,
    Mixture,
    Normal,
    TruncatedNormal,
    Uniform,
    is_angle,
    parameter_group,
)

__all__ = ["Study", "Target", "load_study", "parse_study", "parse_keep_out"]


@summary("name", "q", "source", "branch", "free_axis")
@dataclass(frozen=True, eq=False)
class Target:
    """A named target: a configuration (user convention, rad) and how it was given."""

    name: str
    q: np.ndarray
    source: str = "joints"
    branch: str | None = None
    pose: np.ndarray | None = None
    free_axis: str = "none"  # "tool_z": a symmetric tool, the rotation about its axis is free (docs/maps.md)


@summary("name", field_item("model.name", "robot"), field_item(lambda s: tuple(t.name for t in s.targets), "targets"),
         field_item(lambda s: type(s.tolerance).__name__, "tolerance"), field_item("errors.size", "error_parameters"), "source")
@dataclass(frozen=True, eq=False)
class Study:
    """A parsed, validated study (SI units throughout)."""

    name: str
    model: RobotModel
    errors: ErrorModel
    targets: tuple[Target, ...]
    tolerance: Any
    estimator: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict)

    def target(self, name: str) -> Target:
        for t in self.targets:
            if t.name == name:
                return t
        raise KinrelError(f"target: expected one of {', '.join(t.name for t in self.targets)}; got {name!r}")


def _number(value, where: str) -> float:
    """A finite real number from a study value (not a bool, not text)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise KinrelError(f"{where}: expected a number, got {_show(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise KinrelError(f"{where}: expected a finite number, got {value!r}")
    return v


def _show(value, limit: int = 60) -> str:
    """A short, one-line description of a value for an error message (never its whole content)."""
    text = repr(value)
    text = text if len(text) <= limit else text[: limit - 3] + "..."
    return f"{type(value).__name__} {text}"


def _table(value, where: str, expected: str = "a table") -> Mapping:
    if not isinstance(value, Mapping):
        raise KinrelError(f"{where}: expected {expected}, got {_show(value)}")
    return value


def _vector(value, n: int, where: str) -> list:
    if not isinstance(value, list) or len(value) != n:
        raise KinrelError(f"{where}: expected a list of {n} numbers, got {_show(value)}")
    return value


def _names(value, where: str) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise KinrelError(f"{where}: expected a list of names, e.g. [\"theta_1\", \"theta_2\"], got {_show(value)}")
    return value


def _quantity(table, name, kind, where, *, required=True, default=None):
    hits = [(k, u) for k in table for b, u in [split_unit(k)] if b == name and u is not None]
    if not hits:
        if name in table:
            raise KinrelError(f"{where}.{name}: give the unit in the key, e.g. {name}_{'mm' if kind == 'length' else 'deg'}")
        if required:
            raise KinrelError(f"{where}: missing {name}_{'mm' if kind == 'length' else 'deg'}")
        return default
    if len(hits) > 1:
        raise KinrelError(f"{where}: {name} given twice ({', '.join(k for k, _ in hits)})")
    key, unit = hits[0]
    if UNITS[unit][0] != kind:
        raise KinrelError(f"{where}.{key}: expected a {kind} unit for {name}, got {unit!r}")
    return scale(table[key], UNITS[unit][1], f"{where}.{key}")


def _transform(table, where) -> np.ndarray:
    if not isinstance(table, Mapping):
        raise KinrelError(f"{where}: expected a table with position_mm and wpr_deg, got {table!r}")
    unknown = {split_unit(k)[0] for k in table} - {"position", "wpr"}
    if unknown:
        raise KinrelError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; expected position_<unit>, wpr_<unit>")
    p = _quantity(table, "position", "length", where, required=False, default=[0.0, 0.0, 0.0])
    w = _quantity(table, "wpr", "angle", where, required=False, default=[0.0, 0.0, 0.0])
    _vector(p, 3, f"{where}.position")
    _vector(w, 3, f"{where}.wpr")
    return make_transform(wpr_to_matrix(w), p)


_ROBOT_FIELDS = {
    "catalogue": {"name", "joint_convention"},
    "urdf": {"urdf", "base_link", "tip_link", "joint_convention", "name", "description"},
    "dh": {"name", "convention", "a", "d", "alpha", "offset", "beta", "limits", "joint_convention", "description",
           "joint_names"},
    "frame": {"name", "convention", "joints", "joint_convention", "description"},
}
_FRAME_JOINT_FIELDS = {"name", "type", "xyz", "rpy", "axis", "limits"}


def _check_fields(raw: Mapping, form: str, where: str) -> None:
    unknown = sorted({split_unit(k)[0] for k in raw} - _ROBOT_FIELDS[form])
    if unknown:
        raise KinrelError(f"{where}: unknown field(s) {', '.join(unknown)} for a {form} robot; expected "
                          f"{', '.join(sorted(_ROBOT_FIELDS[form]))} (lengths/angles with a unit suffix)")


def _urdf_robot(raw: Mapping, where: str, base_dir: Path) -> RobotModel:
    from kinrel.geometry.urdf import read_urdf

    _check_fields(raw, "urdf", where)
    for k in ("urdf", "base_link", "tip_link", "joint_convention", "name"):
        if k in raw and not (isinstance(raw[k], str) and raw[k]):
            raise KinrelError(f"{where}.{k}: expected a text, got {_show(raw[k])}")
    path = Path(raw["urdf"])
    path = path if path.is_absolute() else base_dir / path
    try:
        return read_urdf(path, base_link=raw.get("base_link"), tip_link=raw.get("tip_link"),
                         joint_convention=raw.get("joint_convention", "mechanical"), name=raw.get("name"))
    except KinrelError as exc:  # the reader's messages name the URDF's field; say where in the study it is
        raise KinrelError(f"{where}.{exc}") from None


def _frame_robot(raw: Mapping, where: str) -> RobotModel:
    _check_fields(raw, "frame", where)
    joints = raw.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, Mapping) for j in joints):
        raise KinrelError(f"{where}.joints: expected [[robot.joints]] tables (xyz_mm, rpy_deg, axis, limits_deg), "
                          f"got {_show(joints)}")
    origins, axes, limits, types, names = [], [], [], [], []
    for i, j in enumerate(joints):
        w = f"{where}.joints[{i}]"
        unknown = sorted({split_unit(k)[0] for k in j} - _FRAME_JOINT_FIELDS)
        if unknown:
            raise KinrelError(f"{w}: unknown field(s) {', '.join(unknown)}; expected {', '.join(sorted(_FRAME_JOINT_FIELDS))}")
        typ = j.get("type", "revolute")
        if typ not in ("revolute", "prismatic"):
            raise KinrelError(f"{w}.type: expected revolute or prismatic, got {_show(typ)}")
        xyz = _vector(_quantity(j, "xyz", "length", w, required=False, default=[0.0, 0.0, 0.0]), 3, f"{w}.xyz")
        rpy = _vector(_quantity(j, "rpy", "angle", w, required=False, default=[0.0, 0.0, 0.0]), 3, f"{w}.rpy")
        axis = _vector(j.get("axis", [0, 0, 1]), 3, f"{w}.axis")
        axis = [_number(v, f"{w}.axis") for v in axis]
        lim = _quantity(j, "limits", "length" if typ == "prismatic" else "angle", w, required=typ == "prismatic",
                        default=[-math.pi, math.pi])
        origins.append(make_transform(wpr_to_matrix(rpy), xyz))
        norm = math.sqrt(sum(v * v for v in axis))
        if norm == 0:
            raise KinrelError(f"{w}.axis: expected a direction such as [0, 0, 1], got [0, 0, 0]")
        axes.append([v / norm for v in axis])
        limits.append(_vector(lim, 2, f"{w}.limits"))
        types.append(typ)
        names.append(j.get("name"))
    if any(n is not None for n in names) and not all(isinstance(n, str) for n in names):
        raise KinrelError(f"{where}.joints: name every joint or none (named joints name the parameters "
                          "<joint>.x ... <joint>.theta)")
    return RobotModel(
        name=str(raw.get("name", "inline")),
        convention="frame",
        origins=np.array(origins),
        axes=np.array(axes),
        limits=np.array(limits),
        joint_names=None if names[0] is None else tuple(names),
        joint_types=tuple(types),
        description=str(raw.get("description", "inline general-frame model from a study file")),
    )


def _robot(raw, where="robot", base_dir: Path | None = None) -> RobotModel:
    if isinstance(raw, str):
        return get_robot(raw)
    if not isinstance(raw, Mapping):
        raise KinrelError(f"{where}: expected a catalogue name or a table, got {raw!r}")
    if "urdf" in raw:
        return _urdf_robot(raw, where, Path.cwd() if base_dir is None else base_dir)
    if "name" in raw and "convention" not in raw:
        _check_fields(raw, "catalogue", where)
        model = get_robot(raw["name"])
    elif raw.get("convention") == "frame":
        model = _frame_robot(raw, where)
    else:
        conv = raw.get("convention")
        if conv not in ("dh", "mdh"):
            raise KinrelError(f"{where}.convention: expected 'dh', 'mdh' or 'frame' for an inline model "
                              f"(or urdf = \"file.urdf\", or a catalogue name), got {conv!r}")
        _check_fields(raw, "dh", where)
        kw = {f: _quantity(raw, f, "length", where) for f in ("a", "d")}
        kw["alpha"] = _quantity(raw, "alpha", "angle", where)
        for f in ("offset", "beta"):
            v = _quantity(raw, f, "angle", where, required=False)
            if v is not None:
                kw[f] = v
        lim = _quantity(raw, "limits", "angle", where, required=False)
        if "joint_names" in raw:
            kw["joint_names"] = _names(raw["joint_names"], f"{where}.joint_names")
        model = RobotModel(
            name=str(raw.get("name", "inline")),
            convention=conv,
            limits=lim,
            description=str(raw.get("description", "inline model from a study file")),
            **kw,
        )
    jc = raw.get("joint_convention")
    if jc is not None:
        if jc == "mechanical":
            model = model.with_joint_convention("mechanical")
        elif jc != model.joint_convention:
            choices = sorted({"mechanical", model.joint_convention})
            want = " or ".join(repr(c) for c in choices)
            raise KinrelError(f"{where}.joint_convention: expected {want} (this robot's convention"
                              f"{'s' if len(choices) > 1 else ''}), got {jc!r}")
    return model


_SIGMA_TABLE_PREFIX = "sigma_"


def _flat_names(table: Mapping, leaf: str | None = None, prefix: str = "") -> dict[str, Any]:
    """Parameter tables with TOML dotted keys (``joint_2.x = 0.1`` is a nested table) as flat names.

    ``leaf``: a key that marks a nested table as a value (a law's ``type``), not a level of names.
    """
    out: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping) and (leaf is None or leaf not in v):
            out.update(_flat_names(v, leaf, name + "."))
        else:
            out[name] = v
    return out


def _param_unit_check(name: str, unit: str, where: str):
    kind = UNITS[unit][0]
    want = "angle" if is_angle(name) else "length"
    if kind != want:
        raise KinrelError(f"{where}.{name}: {name} is {'an' if want == 'angle' else 'a'} {want}, but the table's unit is {unit!r}")


def _errors(model: RobotModel, raw: Mapping, where="errors") -> ErrorModel:
    if not isinstance(raw, Mapping):
        raise KinrelError(f"{where}: expected a table, got {raw!r}")
    known = {"groups", "laws", "correlations", "per_move", "per_move_groups", "repeatability_at"}
    sigma: dict[str, float] = {}
    # a datasheet ISO 9283 repeatability -> equal joint-angle sigmas (theta_i) at a reference configuration
    rp = _quantity(raw, "repeatability", "length", where, required=False)
    if rp is not None:
        from kinrel.uncertainty.errormodel import sigma_from_repeatability

        at = raw.get("repeatability_at")
        if at is None:
            raise KinrelError(f"{where}.repeatability_at: name the configuration the datasheet RP refers to "
                              f"(one of {', '.join(model.configurations)})")
        s_theta = sigma_from_repeatability(model, model.configuration(at), rp)
        for n in model.parameter_names:
            if parameter_group(n) == "encoder" and is_angle(n):
                sigma[n] = s_theta
    mean: dict[str, float] = {}
    # groups: manufacturing_mm, misalignment_deg, encoder_deg, tool_mm, tool_deg, base_mm, base_deg
    for key, value in _table(raw.get("groups") or {}, f"{where}.groups").items():
        g, unit = split_unit(key)
        if unit is None:
            raise KinrelError(f"{where}.groups.{key}: give the unit in the key, e.g. {key}_mm or {key}_deg")
        if g not in GROUPS:
            raise KinrelError(f"{where}.groups.{key}: expected one of {', '.join(GROUPS)} (with a unit suffix), got {g!r}")
        s = scale(value, UNITS[unit][1], f"{where}.groups.{key}")
        if s < 0:
            raise KinrelError(f"{where}.groups.{key}: expected a sigma >= 0, got {value}")
        kind = UNITS[unit][0]
        members = [n for n in model.parameter_names if parameter_group(n) == g and (is_angle(n) == (kind == "angle"))]
        if not members:
            raise KinrelError(f"{where}.groups.{key}: group {g!r} has no {kind} parameters")
        for n in members:
            sigma[n] = s
    for key, table in raw.items():
        if key in known:
            continue
        base, unit = split_unit(key)
        if base == "repeatability" and unit is not None:
            continue
        if base not in ("sigma", "mean") or unit is None:
            raise KinrelError(
                f"{where}.{key}: unknown field; expected groups, sigma_<unit>, mean_<unit>, laws, correlations, per_move"
            )
        if not isinstance(table, Mapping):
            raise KinrelError(f"{where}.{key}: expected a table of parameter = value")
        for n, v in _flat_names(table).items():
            if n not in model.parameter_index:
                raise KinrelError(
                    f"{where}.{key}.{n}: unknown parameter for robot {model.name}; valid names: "
                    f"{', '.join(model.parameter_names)}"
                )
            _param_unit_check(n, unit, f"{where}.{key}")
            val = scale(v, UNITS[unit][1], f"{where}.{key}.{n}")
            if not isinstance(val, (int, float)):
                raise KinrelError(f"{where}.{key}.{n}: expected one number, got {type(v).__name__} {str(v)[:40]}")
            if base == "sigma":
                if val < 0:
                    raise KinrelError(f"{where}.{key}.{n}: expected a sigma >= 0, got {v}")
                sigma[n] = val
            else:
                mean[n] = val
    laws = {}
    for n, spec in _flat_names(_table(raw.get("laws") or {}, f"{where}.laws"), leaf="type").items():
        w = f"{where}.laws.{n}"
        if n not in model.parameter_index:
            raise KinrelError(f"{w}: unknown parameter for robot {model.name}")
        if not isinstance(spec, Mapping) or "type" not in spec:
            raise KinrelError(f"{w}: expected a table with type = normal|uniform|truncnormal|mixture|gennorm")
        kind = "angle" if is_angle(n) else "length"
        t = spec["type"]
        if t == "normal":
            laws[n] = Normal(_quantity(spec, "sigma", kind, w))
        elif t == "uniform":
            laws[n] = Uniform(_quantity(spec, "half_width", kind, w))
        elif t == "truncnormal":
            laws[n] = TruncatedNormal(_quantity(spec, "sigma", kind, w), _quantity(spec, "lower", kind, w),
                                      _quantity(spec, "upper", kind, w))
        elif t == "mixture":
            laws[n] = Mixture(_number(spec.get("weight", 0.5), f"{w}.weight"),
                              tuple(_vector(_quantity(spec, "means", kind, w), 2, f"{w}.means")),
                              tuple(_vector(_quantity(spec, "sigmas", kind, w), 2, f"{w}.sigmas")))
        elif t == "gennorm":
            if "shape" not in spec:
                raise KinrelError(f"{w}.shape: expected the generalised normal's shape (2 normal, 1 Laplace, "
                                  "large: near uniform), got none")
            laws[n] = GeneralizedNormal(_quantity(spec, "sigma", kind, w), _number(spec["shape"], f"{w}.shape"))
        else:
            raise KinrelError(f"{w}.type: expected one of normal, uniform, truncnormal, mixture, gennorm; got {t!r}")
    corr = []
    items = raw.get("correlations") or []
    if not isinstance(items, list):
        raise KinrelError(f"{where}.correlations: expected a list of [\"name\", \"name\", rho], got {_show(items)}")
    seen: dict[frozenset, tuple[int, float]] = {}
    for i, item in enumerate(items):
        wi = f"{where}.correlations[{i}]"
        if not (isinstance(item, list) and len(item) == 3 and isinstance(item[0], str) and isinstance(item[1], str)):
            raise KinrelError(f"{wi}: expected [\"name\", \"name\", rho], got {_show(item)}")
        rho = _number(item[2], f"{wi} (rho)")
        if not -1.0 <= rho <= 1.0:
            raise KinrelError(f"{wi}: expected rho in [-1, 1], got {rho}")
        pair = frozenset(item[:2])
        if pair in seen:
            j, other = seen[pair]
            raise KinrelError(f"{wi}: the pair {item[0]}, {item[1]} is given twice (also correlations[{j}], rho = {other}); "
                              "give each pair once")
        seen[pair] = (i, rho)
        corr.append((item[0], item[1], rho))
    per_move = list(_names(raw.get("per_move") or [], f"{where}.per_move"))
    for g in _names(raw.get("per_move_groups") or [], f"{where}.per_move_groups"):
        if g not in GROUPS:
            raise KinrelError(f"{where}.per_move_groups: expected groups from {', '.join(GROUPS)}, got {g!r}")
        per_move += [n for n in model.parameter_names if parameter_group(n) == g and (sigma.get(n, 0) > 0 or n in laws)]
    return ErrorModel.from_spec(model, sigma=sigma, mean=mean, laws=laws, correlations=corr, per_move=per_move)


#: With prismatic joints, a joints list in degrees gives those joints in mm, one in radians in m.
_PRISMATIC_UNIT = {"deg": 1e-3, "rad": 1.0}


def _joint_values(model: RobotModel, table: Mapping, name: str, where: str) -> np.ndarray:
    """A ``<name>_<angle unit>`` list of joint values in SI (prismatic joints: mm with _deg, m with _rad)."""
    jv = _quantity(table, name, "angle", where)
    if not isinstance(jv, list):
        raise KinrelError(f"{where}.{name}: expected a list of {model.n} joint values, got one number")
    q = as_float_array(jv, f"{where}.{name}")
    if model.prismatic.any() and q.shape == (model.n,):
        unit = next(u for k in table for b, u in [split_unit(k)] if b == name)
        if unit not in _PRISMATIC_UNIT:
            raise KinrelError(f"{where}.{name}_{unit}: {model.name} has prismatic joints; give the joints as "
                              f"{name}_deg (prismatic ones in mm) or {name}_rad (prismatic ones in m)")
        q = np.where(model.prismatic, q / UNITS[unit][1] * _PRISMATIC_UNIT[unit], q)
    return q


def _targets(model: RobotModel, raw, where="targets") -> tuple[Target, ...]:
    from kinrel.geometry.inverse import ik

    if not isinstance(raw, list) or not raw:
        raise KinrelError(f"{where}: expected at least one [[targets]] table")
    out, names = [], set()
    for i, t in enumerate(raw):
        w = f"{where}[{i}]"
        if not isinstance(t, Mapping) or "name" not in t:
            raise KinrelError(f"{w}: expected a table with a name")
        if not isinstance(t["name"], str) or not t["name"]:
            raise KinrelError(f"{w}.name: expected a text name, got {_show(t['name'])}")
        name = t["name"]
        if name in names:
            raise KinrelError(f"{w}.name: {name!r} is used twice")
        names.add(name)
        w = f"{where}.{name}"
        free = t.get("free_axis", "none")
        if free not in ("none", "tool_z"):
            raise KinrelError(f"{w}.free_axis: expected \"none\" or \"tool_z\" (a tool symmetric about its z axis), "
                              f"got {_show(free)}")
        has_cfg = "configuration" in t
        has_joints = any(split_unit(k)[0] == "joints" for k in t)
        has_pose = any(split_unit(k)[0] == "position" for k in t)
        if has_cfg + has_joints + has_pose != 1:
            raise KinrelError(f"{w}: expected exactly one of configuration, joints_<unit>, or position_<unit> + wpr_<unit>")
        if has_cfg:
            q = model.configuration(t["configuration"])
            out.append(Target(name, q, "configuration"))
        elif has_joints:
            q = model.check_joints(_joint_values(model, t, "joints", w), name=f"{w}.joints")
            out.append(Target(name, q, "joints"))
        else:
            T = _transform({k: v for k, v in t.items() if split_unit(k)[0] in ("position", "wpr")}, w)
            sols = ik(model, T)
            branch = t.get("branch")
            near = _joint_values(model, t, "near", w) if any(split_unit(k)[0] == "near" for k in t) else None
            idx = list(range(len(sols)))
            if branch is not None:
                idx = [j for j in idx if sols.branch[j] == branch]
                if not idx:
                    raise KinrelError(f"{w}.branch: expected one of {', '.join(sorted(set(sols.branch)))}; got {branch!r}")
            ref = np.zeros(model.n) if near is None else np.asarray(near)
            j = min(idx, key=lambda j: float(np.abs(sols.q[j] - ref).max()))
            out.append(Target(name, sols.q[j], "pose", sols.branch[j], T))
        if free != "none":  # a symmetric tool (docs/maps.md)
            import dataclasses

            out[-1] = dataclasses.replace(out[-1], free_axis=free)
    return tuple(out)


_UNITLESS_DOMAIN_FIELDS = {"type", "convention", "mode", "side", "axis", "axes_rotation", "rotation"}
#: The quantity of every dimensioned domain field: a length given in degrees (or an angle in
#: millimetres) is refused, not silently converted with the wrong factor.
_DOMAIN_FIELD_KINDS = {
    "radius": "length", "height": "length", "center": "length", "semi_axes": "length", "half_widths": "length",
    "lower": "length", "upper": "length", "radius_max": "length",
    "delta": "angle", "max_tilt": "angle", "tilt_max": "angle", "max_angle": "angle",
    **{f"{f}_{form}": "angle" for f in ("rotation", "axes_rotation") for form in ("wpr", "zyx", "vector")},
}


_ROTATION_FIELDS = ("rotation", "axes_rotation")


def _rotation_angles(table: dict, where: str) -> dict:
    """``rotation_wpr`` / ``_zyx`` / ``_vector`` (angles, SI after to_si) -> the ``rotation`` matrix a domain takes."""
    from kinrel.domains.base import ROTATION_FORMS, rotation_from

    out = dict(table)
    for key in _ROTATION_FIELDS:
        given = [f"{key}_{form}" for form in ROTATION_FORMS if f"{key}_{form}" in out]
        if len(given) + (key in out) > 1:
            raise KinrelError(f"{where}: give the {key} once, got {', '.join(given + ([key] if key in out else []))}")
        if given:
            form = given[0].rsplit("_", 1)[1]
            out[key] = rotation_from(form, out.pop(given[0]), f"{where}.{key}").tolist()
    return out


def _domain(raw: Mapping, where: str):
    import dataclasses

    import kinrel.domains as domains

    if not isinstance(raw, Mapping):
        raise KinrelError(f"{where}: expected a table with a type (e.g. type = \"cylinder\"), got {type(raw).__name__}")
    for key in raw:
        base, unit = split_unit(key)
        if unit is None and key not in _UNITLESS_DOMAIN_FIELDS:
            raise KinrelError(f"{where}.{key}: give the unit in the key (e.g. {key}_mm or {key}_deg)")
        want = _DOMAIN_FIELD_KINDS.get(base)
        if unit is not None and want is not None and UNITS[unit][0] != want:
            eg = "mm" if want == "length" else "deg"
            raise KinrelError(f"{where}.{key}: {base} is {'a' if want == 'length' else 'an'} {want}; "
                              f"give it with {'a' if want == 'length' else 'an'} {want} unit, e.g. {base}_{eg}")
    table = to_si(raw, where)
    table = _rotation_angles(table, where)

    if "type" not in table:
        raise KinrelError(f"{where}: expected a table with a type (e.g. type = \"cylinder\")")
    dom = domains.from_dict(table)
    allowed = set(dom.to_dict()) | {"type"}
    if dataclasses.is_dataclass(dom):  # fields the constructor takes (e.g. a box's half_widths)
        allowed |= {f.name for f in dataclasses.fields(dom) if f.init}
    unknown = set(table) - allowed
    if unknown:
        raise KinrelError(
            f"{where}: unknown field(s) {', '.join(sorted(unknown))} for type {table['type']!r}; "
            f"expected {', '.join(sorted(allowed - {'type'}))} (lengths/angles with a unit suffix)"
        )
    return dom


def _tolerance(raw, where="tolerance"):
    import kinrel.domains as domains

    if not isinstance(raw, Mapping):
        raise KinrelError(f"{where}: expected a table with position and/or orientation")
    unknown = set(raw) - {"position", "orientation", "coupled"}
    if unknown:
        raise KinrelError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; expected position, orientation, coupled")
    parts = {k: _domain(raw[k], f"{where}.{k}") for k in ("position", "orientation", "coupled") if k in raw}
    for k in ("position", "orientation"):
        if k in parts and parts[k].kind != k:
            raise KinrelError(f"{where}.{k}: expected a {k} domain, got type {raw[k].get('type')!r}")
    if "coupled" in parts and raw["coupled"].get("type") != "coupled":
        raise KinrelError(f"{where}.coupled: expected type = \"coupled\"")
    if not parts:
        raise KinrelError(f"{where}: expected a position and/or an orientation tolerance")
    if "position" in parts and "orientation" in parts:
        dom = domains.Product(parts["position"], parts["orientation"])
    else:
        dom = parts.get("position") or parts.get("orientation")
    if "coupled" in parts:
        dom = parts["coupled"] if dom is None else domains.Intersection(dom, parts["coupled"])
    return dom


_KEEP_OUT_FIELDS = {"robot", "column_radius", "column_top", "link_radius", "floor", "boxes"}
_KEEP_OUT_LENGTHS = ("column_radius", "column_top", "link_radius", "floor")


def parse_keep_out(raw, model: RobotModel, where: str = "map.keep_out"):
    """The ``[map.keep_out]`` table (docs/maps.md) as a :class:`kinrel.workspace.keepout.KeepOut`.

    ``None`` (no table) gives the robot's own keep-out (column about J1, self-collision, no
    floor); ``robot = false`` leaves only the floor and the boxes.
    """
    from kinrel.workspace.keepout import LINK_RADIUS, KeepOutBox, robot_keep_out

    raw = {} if raw is None else _table(raw, where, "a table (robot, column_radius_mm, column_top_mm, "
                                                      "link_radius_mm, floor_mm, boxes)")
    unknown = {split_unit(k)[0] for k in raw} - _KEEP_OUT_FIELDS
    if unknown:
        raise KinrelError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; expected robot, column_radius_mm, "
                          "column_top_mm, link_radius_mm, floor_mm, boxes")
    robot = raw.get("robot", True)
    if not isinstance(robot, bool):
        raise KinrelError(f"{where}.robot: expected true or false, got {_show(robot)}")
    vals = {}
    for name in _KEEP_OUT_LENGTHS:
        v = _quantity(raw, name, "length", where, required=False)
        if v is not None:
            vals[name] = _number(v, f"{where}.{name}_mm")
            if name in ("column_radius", "link_radius") and not vals[name] > 0:
                raise KinrelError(f"{where}.{name}_mm: expected a length > 0, got {vals[name] * 1e3:g} mm")
    boxes = raw.get("boxes", [])
    if not isinstance(boxes, list):
        raise KinrelError(f"{where}.boxes: expected a list of tables {{name, lower_mm, upper_mm}}, got {_show(boxes)}")
    out = []
    for k, b in enumerate(boxes):
        bw = f"{where}.boxes[{k}]"
        b = _table(b, bw, "a table {name, lower_mm, upper_mm}")
        extra = {split_unit(key)[0] for key in b} - {"name", "lower", "upper"}
        if extra:
            raise KinrelError(f"{bw}: unknown field(s) {', '.join(sorted(extra))}; expected name, lower_mm, upper_mm")
        lo = _vector(_quantity(b, "lower", "length", bw), 3, f"{bw}.lower")
        hi = _vector(_quantity(b, "upper", "length", bw), 3, f"{bw}.upper")
        name = b.get("name", f"box {k + 1}")
        if not isinstance(name, str):
            raise KinrelError(f"{bw}.name: expected text, got {_show(name)}")
        lo = [_number(v, f"{bw}.lower_mm") for v in lo]
        hi = [_number(v, f"{bw}.upper_mm") for v in hi]
        if not all(a < c for a, c in zip(lo, hi)):
            raise KinrelError(f"{bw}: expected lower_mm < upper_mm on x, y and z, got lower {[v * 1e3 for v in lo]} "
                              f"and upper {[v * 1e3 for v in hi]} mm")
        out.append(KeepOutBox(tuple(lo), tuple(hi), name))
    if not robot:
        for name in ("column_radius", "column_top", "link_radius"):
            if name in vals:
                raise KinrelError(f"{where}.{name}_mm: applies to the robot's keep-out; remove it or set robot = true")
    return robot_keep_out(model, column=robot, column_radius=vals.get("column_radius"),
                          column_top=vals.get("column_top"), floor=vals.get("floor"),
                          link_radius=vals.get("link_radius", LINK_RADIUS if robot else None), boxes=out)


def parse_study(raw: Mapping[str, Any], *, source: str = "<dict>") -> Study:
    """Validate a parsed TOML document and build the :class:`Study`."""
    if not isinstance(raw, Mapping):
        raise KinrelError("study: expected a table")
    allowed = {"study", "robot", "tool", "base", "errors", "targets", "tolerance", "estimator", "degradation", "map",
               "trajectory", "report"}
    unknown = set(raw) - allowed
    if unknown:
        raise KinrelError(f"study: unknown section(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(allowed))}")
    for need in ("robot", "errors", "targets", "tolerance"):
        if need not in raw:
            raise KinrelError(f"study: missing section [{need}]")
    meta = _table(raw.get("study", {}), "study", "a [study] table (name, description)")
    model = _robot(raw["robot"], base_dir=Path(source).parent if source != "<dict>" else None)
    if "tool" in raw:
        model = model.with_tool(model.tool @ _transform(_table(raw["tool"], "tool", "a table with position_mm and wpr_deg"), "tool"))
    base_raw, localisation = raw.get("base"), None
    if isinstance(base_raw, Mapping) and "localisation" in base_raw:  # a mobile base: kinrel.study.mobile
        from kinrel.study.mobile import parse_localisation

        localisation = parse_localisation(base_raw["localisation"])
        base_raw = {k: v for k, v in base_raw.items() if k != "localisation"}
    if "base" in raw:
        model = model.with_base(_transform(base_raw, "base") @ model.base)
    errors = _errors(model, raw["errors"])
    if localisation is not None:
        errors = localisation.apply(errors)
    if errors.size == 0:
        raise KinrelError("errors: no parameter has a sigma > 0; nothing is random")
    targets = _targets(model, raw["targets"])
    tol = _tolerance(raw["tolerance"])
    if isinstance(raw.get("map"), Mapping) and "keep_out" in raw["map"]:
        parse_keep_out(raw["map"]["keep_out"], model)  # refused at load, not when the map is drawn
    est = to_si(raw.get("estimator", {}), "estimator")
    return Study(
        name=str(meta.get("name", Path(source).stem if source != "<dict>" else "study")),
        description=str(meta.get("description", "")),
        model=model,
        errors=errors,
        targets=targets,
        tolerance=tol,
        estimator=MappingProxyType(est),
        source=source,
        raw=MappingProxyType(dict(raw)),
    )


def load_study(path) -> Study:
    """Read and validate a study file (TOML, UTF-8).

    Parameters
    ----------
    path : str or os.PathLike
        The study file.

    Returns
    -------
    Study

    Raises
    ------
    KinrelError
        The file cannot be read, is not UTF-8 TOML, or a field is invalid (the message names it).
    """
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bytes):
        raise KinrelError(f"path: expected a study file path (str or os.PathLike), got {type(path).__name__}")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise KinrelError(f"study: cannot read {str(p)!r} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise KinrelError(f"study: {p.name} is not UTF-8 text (byte {exc.start}); save the study file as UTF-8 TOML") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise KinrelError(f"study: {p.name} is not valid TOML ({exc})") from None
    except RecursionError:
        raise KinrelError(f"study: {p.name} nests arrays or tables too deeply to be a study file") from None
    return parse_study(raw, source=str(p))
