"""A study's ``[map]`` section and the map it describes (docs/maps.md).

* :func:`study_section` — any table of a study in SI (unit suffixes converted).
* :func:`map_settings` — the ``[map]`` section, checked for unknown fields.
* :func:`study_map` — the joint or plane map of that section
  (:func:`kinrel.workspace.joint_map` / :func:`kinrel.workspace.plane_map`).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

from kinrel._core.units import UNITS, split_unit, to_si
from kinrel._core.validation import KinrelError
from kinrel.geometry.rotations import wpr_to_matrix
from kinrel.workspace import Execution, ReliabilityMap, joint_map, plane_map

__all__ = ["MAP_KEYS", "study_section", "map_settings", "map_keep_out", "study_map"]

MAP_KEYS = frozenset({"type", "joints", "range", "plane_range", "size", "reference", "origin", "axis_u", "axis_v", "wpr",
                      "method", "ci_half_width", "seed", "r_min", "chunk_size", "free_axis", "angles", "keep_out"})


#: the quantity of the dimensioned fields of [map] and [trajectory]: a length given in degrees (or an angle
#: in millimetres) is refused, not converted with the wrong factor ("range" of a joint map: see _check_kinds)
_SECTION_KINDS = {"plane_range": "length", "origin": "length", "wpr": "angle", "max_step": "angle",
                  "range": "angle"}


def _check_kinds(study, name: str, raw: Mapping) -> None:
    prismatic = bool(np.any(getattr(study.model, "prismatic", False)))
    for key in raw:
        base, unit = split_unit(key)
        want = _SECTION_KINDS.get(base)
        if unit is None or want is None or (base == "range" and prismatic):
            continue
        if UNITS[unit][0] != want:
            eg = "mm" if want == "length" else "deg"
            raise KinrelError(f"{name}.{key}: {base} is {'a' if want == 'length' else 'an'} {want}; give it with "
                              f"{'a' if want == 'length' else 'an'} {want} unit, e.g. {base}_{eg}")


def study_section(study, name: str) -> dict:
    """A study's ``[name]`` table in SI (unit suffixes converted), ``{}`` when absent."""
    raw = study.raw.get(name, {})
    if not isinstance(raw, Mapping):
        raise KinrelError(f"{name}: expected a table")
    _check_kinds(study, name, raw)
    return to_si(raw, name)


def map_settings(study) -> dict:
    """The study's ``[map]`` section in SI, checked for unknown fields (docs/maps.md)."""
    cfg = study_section(study, "map")
    unknown = set(cfg) - MAP_KEYS
    if unknown:
        raise KinrelError(f"map: unknown field(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(MAP_KEYS))} "
                          "(lengths/angles with a unit suffix)")
    return cfg


def map_keep_out(study):
    """The keep-out volumes of the study's maps (``[map.keep_out]``; default: the robot's own, docs/maps.md)."""
    from kinrel.study.files import parse_keep_out

    raw = study.raw.get("map", {})
    return parse_keep_out(raw.get("keep_out") if isinstance(raw, Mapping) else None, study.model)


def _pairs(v, where):
    a = np.asarray(v, dtype=float)
    if a.shape == (4,):
        a = a.reshape(2, 2)
    if a.shape != (2, 2):
        raise KinrelError(f"{where}: expected [[lo, hi], [lo, hi]], got {v!r}")
    return a


def study_map(study, *, kind=None, reference=None, joints=None, ranges=None, size=None, origin=None, axis_u=None,
              axis_v=None, plane_range=None, wpr=None, method=None, ci_half_width=None, seed=None,
              execution: Execution | None = None, keep_out=None, validity: bool = False) -> ReliabilityMap:
    """The map a study's ``[map]`` section describes; keyword arguments (SI) override it.

    Joint maps fix the other joints at the ``reference`` target (default: the first target);
    plane maps use ``origin``, in-plane axes ``axis_u``/``axis_v``, ``plane_range`` and the tool
    orientation ``wpr``. Both exclude the cells where the arm enters a keep-out volume
    (``keep_out``, default :func:`map_keep_out`). ``execution`` (:class:`kinrel.workspace.Execution`) goes to
    :func:`~kinrel.workspace.joint_map` / :func:`~kinrel.workspace.plane_map`; without a
    chunk size of its own it takes the section's ``chunk_size``.

    Parameters
    ----------
    study : Study
    kind : {"joints", "plane"}, optional
    reference : str, optional
        Target whose joints the joint map keeps fixed.
    joints : (int, int), optional
        1-based joint numbers of a joint map.
    ranges, plane_range : ((lo, hi), (lo, hi)) float, optional
        Joint ranges (rad) / plane coordinate ranges (m).
    size : (int, int), optional
    origin, axis_u, axis_v : (3,) float, optional
        The plane (m) of a plane map.
    wpr : (3,) float, optional
        Tool orientation of a plane map (rad).
    method, ci_half_width, seed
        As for :func:`kinrel.workspace.joint_map`.
    execution : Execution, optional
    keep_out : KeepOut, optional
    validity : bool
        Also the first-order validity layer (:attr:`ReliabilityMap.envelope`).

    Returns
    -------
    ReliabilityMap
    """
    cfg = map_settings(study)
    kind = kind or cfg.get("type", "joints")
    if kind not in ("joints", "plane"):
        raise KinrelError(f"map.type: expected 'joints' or 'plane', got {kind!r}")
    size = size or cfg.get("size", [50, 50])
    if len(size) != 2:
        raise KinrelError(f"size: expected two grid sizes, got {size!r}")
    for s in size:
        if isinstance(s, bool) or int(s) != s or s <= 0:
            raise KinrelError(f"size: expected grid sizes >= 1, got {size[0]} x {size[1]}")
    size = [int(s) for s in size]
    execution = Execution() if execution is None else execution
    if isinstance(execution, Execution) and execution.chunk_size is None and cfg.get("chunk_size") is not None:
        execution = dataclasses.replace(execution, chunk_size=cfg["chunk_size"])
    common = dict(
        method=method or cfg.get("method", "analytic"),
        ci_half_width=float(ci_half_width if ci_half_width is not None else cfg.get("ci_half_width", 1e-3)),
        seed=seed if seed is not None else cfg.get("seed", 0),
        execution=execution,
        metadata={"study": study.name, "source": study.source},
        keep_out=map_keep_out(study) if keep_out is None else keep_out,
        validity=validity,
    )
    free_axis = cfg.get("free_axis", "none")
    if kind == "joints":
        if free_axis != "none":
            raise KinrelError("map.free_axis: applies to plane maps (a joint map fixes the configurations); "
                              "remove it or use type = \"plane\"")
        ref = reference or cfg.get("reference")
        q_ref = study.target(ref).q if ref is not None else study.targets[0].q
        joints = joints or cfg.get("joints", [2, 3])
        rng = ranges if ranges is not None else (_pairs(cfg["range"], "map.range") if "range" in cfg else None)
        return joint_map(study.errors, study.tolerance, q_ref, tuple(int(j) for j in joints), rng, size, **common)
    origin = np.asarray(origin if origin is not None else cfg.get("origin", [0, 0, 0.3]), float)
    au = axis_u or cfg.get("axis_u", [1, 0, 0])
    av = axis_v or cfg.get("axis_v", [0, 1, 0])
    rng = plane_range if plane_range is not None else _pairs(cfg.get("plane_range", [[-0.9, 0.9], [-0.9, 0.9]]),
                                                              "map.plane_range")
    w = np.asarray(wpr if wpr is not None else cfg.get("wpr", [math.pi, 0, 0]), float)
    return plane_map(study.errors, study.tolerance, wpr_to_matrix(w), origin, (au, av), rng, size,
                     free_axis=free_axis, angles=int(cfg.get("angles", 36)), **common)
