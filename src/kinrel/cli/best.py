"""``kinrel best STUDY.toml``: every IK branch of each target pose ranked by reliability.

For a redundant arm (7 joints) the "branches" are the self-motion components, each at its
most reliable configuration; for a target with a free tool axis (``free_axis = "tool_z"``)
each branch at its most reliable rotation about the tool axis (docs/maps.md). Either way
the gain over the target's own configuration is reported.
"""
from __future__ import annotations

import csv
import math

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json


def register(sub) -> None:
    p = sub.add_parser(
        "best",
        help="IK branches of each target ranked by reliability (theta* = argmax R)",
        description="For each target pose (a target given by joints uses its FK pose) list every IK branch "
        "with R, the limiting factor and the distances to singularities, most reliable first. A 7-joint arm: "
        "the most reliable configuration of each self-motion component; a free tool axis: each branch at its "
        "most reliable rotation about the tool axis; both with the gain over the target's own configuration.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--target", metavar="NAME", help="only this target")
    p.add_argument("--method", choices=("analytic", "cv", "mc", "auto"), default="analytic",
                   help="estimator per branch (default analytic)")
    p.add_argument("--ci-half-width", type=float, metavar="H", default=1e-3, help="sampled methods (default 1e-3)")
    p.add_argument("--seed", type=int, metavar="S", default=0)
    p.add_argument("--free-axis", choices=("none", "tool_z"),
                   help="rotation about the tool z axis free (a symmetric tool); default: each target's free_axis")
    p.add_argument("--min-sigma", type=float, metavar="S", default=0.02,
                   help="searches (free axis, redundancy): smallest singular value of the length-scaled Jacobian "
                   "allowed (default 0.02)")
    p.add_argument("--limit-margin-deg", type=float, metavar="D", default=5.0,
                   help="searches: stay this far inside the joint limits (default 5)")
    p.add_argument("--out", metavar="FILE.csv", help="write the ranking (one row per target x branch)")
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    p.set_defaults(func=run)


COLUMNS = ["target", "rank", "branch", "is_target_branch", "reliability", "half_width", "position_reliability",
           "orientation_reliability", "limiting", "condition_number", "sigma_min", "elbow_rad", "wrist_rad",
           "shoulder_m", "angle_rad"]


def _own(study, t, args) -> dict:
    """R at the target's own configuration (the reference of the gain)."""
    import warnings

    from kinrel._core.validation import KinrelWarning
    from kinrel.reliability import Problem, estimate
    from kinrel.workspace import evaluate_configurations

    if args.method == "analytic":  # the vectorised first-order R, as rank_branches evaluates the branches
        ev = evaluate_configurations(study.errors, study.tolerance, t.q, singularities=False, parts=False)
        return {"q": t.q.tolist(), "reliability": float(ev["reliability"][0]),
                "half_width": float(ev["analytic_error"][0])}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", KinrelWarning)
        r = estimate(Problem(study.errors, t.q, study.tolerance, t.name), args.method, ci_half_width=args.ci_half_width,
                     seed=args.seed, baselines=False)
    return {"q": t.q.tolist(), "reliability": r.reliability, "half_width": r.half_width}


def run(args) -> int:
    from kinrel.geometry.kinematics import fk
    from kinrel.study.files import load_study
    from kinrel.workspace import rank_branches

    if not 0 < args.ci_half_width < 0.5:
        raise KinrelError(f"--ci-half-width: expected a number in (0, 0.5), got {args.ci_half_width:g}")
    if args.min_sigma < 0:
        raise KinrelError(f"--min-sigma: expected a number >= 0, got {args.min_sigma:g}")
    if not 0 <= args.limit_margin_deg < 180:
        raise KinrelError(f"--limit-margin-deg: expected a number in [0, 180), got {args.limit_margin_deg:g}")
    study = load_study(args.study)
    if args.out:
        from kinrel.cli._common import check_output_file, study_inputs

        check_output_file(args.out, study_inputs(args.study, study))
    targets = [study.target(args.target)] if args.target else list(study.targets)
    records = []
    for t in targets:
        free = args.free_axis or t.free_axis
        pose = t.pose if t.pose is not None else fk(study.model, t.q)
        ranked = rank_branches(study.errors, study.tolerance, pose, method=args.method,
                               ci_half_width=args.ci_half_width, seed=args.seed, free_axis=free,
                               min_sigma=args.min_sigma, limit_margin=math.radians(args.limit_margin_deg))
        rec = {"target": t.name, "pose": pose.tolist(), "free_axis": free,
               "family": "self-motion" if study.model.n > 6 else ("free axis" if free == "tool_z" else "branches")}
        if rec["family"] == "branches":
            d = [float(np.abs(np.asarray(b.q) - t.q).max()) for b in ranked]
            own = int(np.argmin(d))
            rec.update({"target_branch": ranked[own].branch, "target_rank": own + 1,
                        "gain_over_target": ranked[0].reliability - ranked[own].reliability})
        else:
            mine = _own(study, t, args)
            rec.update({"target_branch": None, "target_rank": None, "target_configuration": mine,
                        "gain_over_target": ranked[0].reliability - mine["reliability"]})
        rec["branches"] = [b.to_dict() for b in ranked]
        records.append(rec)
    if args.out:
        from kinrel._core.files import atomic_write

        with atomic_write(args.out, newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in records:
                for k, b in enumerate(r["branches"]):
                    w.writerow([r["target"], k + 1, b["branch"], int(k + 1 == r["target_rank"]), b["reliability"],
                                b["half_width"], b["position_reliability"], b["orientation_reliability"],
                                b["limiting"], b["condition_number"], b["sigma_min"], b["elbow"], b["wrist"],
                                b["shoulder"], "" if b["angle"] is None else b["angle"]])
    if args.json:
        dump_json({"study": study.name, "method": args.method, "targets": records})
        return 0
    print(f"study: {study.name}  ({study.model.name}), method {args.method}")
    for r in records:
        if r["family"] == "branches":
            print(f"  target {r['target']}: {len(r['branches'])} branches; the target's own is {r['target_branch']} "
                  f"(rank {r['target_rank']})")
        else:
            what = ("self-motion components" if r["family"] == "self-motion" else "branches, each at its best rotation "
                    "about the tool axis")
            own = r["target_configuration"]
            print(f"  target {r['target']}: {len(r['branches'])} {what}; the target's own configuration has "
                  f"R = {own['reliability']:.6f}, the best {r['branches'][0]['reliability']:.6f} "
                  f"(gain {r['gain_over_target']:+.6f}) at q = "
                  f"[{', '.join(f'{math.degrees(v):.1f}' for v in r['branches'][0]['q'])}] deg"
                  + ("" if r["branches"][0]["angle"] is None else
                     f", tool turned {math.degrees(r['branches'][0]['angle']):.1f} deg about its axis"))
        print(f"    {'#':>2} {'branch':<18} {'R':>10} {'R_pos':>10} {'R_ori':>10} {'limit':<12} {'cond':>8} "
              f"{'elbow':>8} {'wrist':>8}" + (f" {'angle':>8}" if r["free_axis"] == "tool_z" else ""))
        for k, b in enumerate(r["branches"]):
            mark = "*" if k + 1 == r["target_rank"] else " "
            f = lambda v: "" if v is None else f"{math.degrees(v):7.1f}°"  # noqa: E731
            print(f"   {mark}{k + 1:>2} {b['branch']:<18} {b['reliability']:>10.6f} {b['position_reliability']:>10.6f} "
                  f"{b['orientation_reliability']:>10.6f} {b['limiting']:<12} {b['condition_number']:>8.2f} "
                  f"{f(b['elbow']):>8} {f(b['wrist']):>8}" + (f" {f(b['angle']):>8}" if r["free_axis"] == "tool_z"
                                                              else ""))
    if args.out:
        print(f"  wrote {args.out}")
    return 0
