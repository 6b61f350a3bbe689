"""``kinrel ik ROBOT X Y Z W P R``: every inverse-kinematics solution within the limits."""
from __future__ import annotations

import re

import numpy as np

from kinrel._core.units import ANGLE_UNITS, LENGTH_UNITS
from kinrel._core.validation import KinrelError
from kinrel.cli._common import add_robot_argument, dump_json, get_model, read_numeric_csv

_VALUE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-z]*)\s*$")
_NAMES = ("X", "Y", "Z", "W", "P", "R")


def register(sub) -> None:
    p = sub.add_parser(
        "ik",
        help="inverse kinematics",
        description="All IK solutions inside the joint limits for a pose X Y Z W P R (W, P, R: fixed X-Y-Z "
        "angles). X Y Z in m (mm with --mm), W P R in rad (deg with --deg); a value may carry its own unit "
        "(600mm, 0.6m, 180deg, 3.14rad). One line per branch (the whole-turn variant nearest zero; "
        "--all-turns lists every variant) with its label, and the CONFIG string on a FANUC arm. "
        "JSON lists every solution in radians, in the joint convention fk takes.",
    )
    add_robot_argument(p)
    p.add_argument("pose", nargs="*", metavar="V", help="X Y Z W P R, each optionally with a unit (mm, m, deg, rad)")
    p.add_argument("--csv", metavar="FILE", help="one pose per row: x,y,z,w,p,r in the units of --mm/--deg "
                   "('-' reads stdin)")
    p.add_argument("--mm", action="store_true", help="X, Y, Z in millimetres")
    p.add_argument("--deg", action="store_true", help="W, P, R in degrees (plain output in degrees)")
    p.add_argument("--mechanical", action="store_true", help="mechanical joint convention instead of the maker's")
    p.add_argument("--method", default="auto", choices=("auto", "analytic", "numerical"),
                   help="closed form where the chain has one (auto), insist on it (analytic), or the "
                   "multi-start numerical search")
    p.add_argument("--all-turns", action="store_true", help="list every whole-turn variant of each branch")
    p.add_argument("--starts", type=int, default=64, metavar="N", help="random starts of the numerical search")
    p.add_argument("--seed", type=int, default=0, help="seed of the numerical search")
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    # values such as -90deg are positional values, not options
    p._negative_number_matcher = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?[a-z]*$")
    # one pose and at most the default starts: a few kernel calls, which run as Python (kinrel.cli._few_poses)
    p.set_defaults(func=run, few_poses=lambda a: a.csv is None and a.starts <= 64)


def _parse_pose(values: list[str], mm: bool, deg: bool) -> np.ndarray:
    """Six values with optional unit suffixes -> (1, 6) SI array."""
    if len(values) != 6:
        raise KinrelError(f"pose: expected 6 values X Y Z W P R, got {len(values)}")
    out = []
    for i, v in enumerate(values):
        length = i < 3
        table = LENGTH_UNITS if length else ANGLE_UNITS
        default = ("mm" if mm else "m") if length else ("deg" if deg else "rad")
        match = _VALUE.match(v)
        unit = match.group(2) or default if match else None
        if match is None or unit not in table:
            kind = "length" if length else "angle"
            raise KinrelError(f"pose: {_NAMES[i]} = {v!r}: expected a finite number with an optional {kind} unit "
                              f"({', '.join(table)})")
        x = float(match.group(1)) * table[unit]
        if not np.isfinite(x):
            raise KinrelError(f"pose: {_NAMES[i]} = {v!r}: expected a finite number")
        out.append(x)
    return np.array([out])


def _is_fanuc(model, method: str) -> bool:
    text = f"{model.name} {model.description}".lower()
    return model.n == 6 and method in ("fanuc", "spherical_wrist") and "fanuc" in text


def _shown(r, all_turns: bool) -> list[int]:
    """Indices of the solutions to print: all, or per branch the variant with the fewest turns."""
    if all_turns:
        return list(range(len(r)))
    best: dict[str, int] = {}
    for i, (b, t) in enumerate(zip(r.branch, r.turns)):
        if b not in best or np.abs(t).sum() < np.abs(r.turns[best[b]]).sum():
            best[b] = i
    return sorted(best.values())


def run(args) -> int:
    from kinrel.geometry.fanuc import fanuc_config
    from kinrel.geometry.inverse import ik
    from kinrel.geometry.rotations import make_transform, wpr_to_matrix

    model = get_model(args)
    if args.csv is not None:
        if args.pose:
            raise KinrelError("pose: give X Y Z W P R or --csv FILE, not both")
        rows = read_numeric_csv(args.csv, "--csv", 6)
        rows = rows * np.array([1e-3 if args.mm else 1.0] * 3 + [np.pi / 180 if args.deg else 1.0] * 3)
    else:
        rows = _parse_pose(args.pose, args.mm, args.deg)
    T = make_transform(wpr_to_matrix(rows[:, 3:]), rows[:, :3])
    results = [ik(model, T[i], method=args.method, seed=args.seed, starts=args.starts) for i in range(T.shape[0])]
    fanuc = [_is_fanuc(model, r.method) for r in results]
    if args.json:
        recs = []
        for r, f in zip(results, fanuc):
            rec = {"solutions": r.q.tolist(), "branches": list(r.branch), "turns": r.turns.tolist(),
                   "residual": r.residual.tolist(), "singular": r.singular, "method": r.method,
                   "complete": r.complete, "note": r.note}
            if f:
                rec["config"] = [fanuc_config(b, q) for b, q in zip(r.branch, r.q)]
            recs.append(rec)
        dump_json(recs if args.csv is not None else recs[0])
        return 0
    unit = "deg" if args.deg else "rad"
    for i, (r, f) in enumerate(zip(results, fanuc)):
        shown = _shown(r, args.all_turns)
        n_branches = len({b.split(" #")[0] for b in r.branch})
        how = "closed form" if r.complete else "numerical"
        print(f"pose {i + 1}: {len(r)} solution(s) within limits, {n_branches} branch(es) "
              f"({how}: {r.method}; {model.joint_convention} convention, {unit})")
        for k in shown:
            vals = np.degrees(r.q[k]) if args.deg else r.q[k]
            line = "  " + "  ".join(f"{v:10.4f}" for v in vals) + f"   {r.branch[k]}"
            if f:
                line += f"   CONFIG '{fanuc_config(r.branch[k], r.q[k])}'"
            if not args.all_turns:
                extra = sum(1 for b in r.branch if b == r.branch[k]) - 1
                if extra:
                    line += f"   (+{extra} whole-turn variant{'s' if extra > 1 else ''})"
            print(line)
        if r.singular:
            print("  note: the pose is singular; one representative of each branch's continuum is shown")
        if r.note:
            print(f"  note: {r.note}")
    return 0
