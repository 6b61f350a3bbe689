"""``kinrel trajectory STUDY.toml``: reliability along the study's ``[trajectory]`` path."""
from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json, progress_bar
from kinrel.cli.map import add_scale_out, check_common, check_out, execution_options, out_paths, write_outputs

_KEYS = {"waypoints", "targets", "interpolation", "points", "max_step", "r_min", "method", "ci_half_width", "seed",
         "draws", "per_move", "start_branch", "operation", "chunk_size", "free_axis"}


def register(sub) -> None:
    p = sub.add_parser(
        "trajectory",
        help="reliability along a Cartesian path (per point and for the whole operation)",
        description="Continuous IK branch choice maximising the minimum R, per-point R and P(all points succeed) "
        "with static errors drawn once per path and per-move errors redrawn at every point. CSV: docs/maps.md.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--interpolation", choices=("none", "linear", "circular"))
    p.add_argument("--points", type=int, metavar="N", help="path points (interpolated)")
    p.add_argument("--max-step-deg", type=float, metavar="D", help="largest joint move between points (default 20)")
    p.add_argument("--start-branch", metavar="LABEL", help="IK branch at the first point")
    p.add_argument("--method", choices=("analytic", "cv", "mc"), help="per-point R (default analytic)")
    p.add_argument("--ci-half-width", type=float, metavar="H", help="per-point 95%% half-width (default 1e-3)")
    p.add_argument("--seed", type=int, metavar="S")
    p.add_argument("--r-min", type=float, metavar="R", help="report the points with R < R")
    p.add_argument("--draws", type=int, metavar="N", help="static draws for the operation probability (default 4096)")
    p.add_argument("--per-move", choices=("conditional", "sampled"), help="per-move errors: Gaussian conditional "
                   "probability (default) or one draw per point")
    p.add_argument("--no-operation", action="store_true", help="skip the whole-operation probability")
    add_scale_out(p)
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    p.set_defaults(func=run)


def _waypoints(study, cfg):
    from kinrel.geometry.kinematics import fk
    from kinrel.geometry.rotations import make_transform, wpr_to_matrix

    if "waypoints" in cfg and "targets" in cfg:
        raise KinrelError("trajectory: give either waypoints or targets, not both")
    if "targets" in cfg:
        names = cfg["targets"]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise KinrelError(f"trajectory.targets: expected a list of target names, e.g. [\"compact\", \"medium\"], "
                              f"got {type(names).__name__} {str(names)[:60]!r}")
        return np.array([study.target(n).pose if study.target(n).pose is not None else fk(study.model, study.target(n).q)
                         for n in cfg["targets"]])
    wps = cfg.get("waypoints")
    if not isinstance(wps, list) or not wps:
        raise KinrelError("trajectory: expected waypoints = [{position_mm = [...], wpr_deg = [...]}, ...] or "
                          "targets = [\"name\", ...]")
    from kinrel._core.units import to_si

    out = []
    for i, w in enumerate(wps):
        w = to_si(w, f"trajectory.waypoints[{i}]") if isinstance(w, dict) else w
        if not isinstance(w, dict) or "position" not in w:
            raise KinrelError(f"trajectory.waypoints[{i}]: expected position_<unit> (and wpr_<unit>)")
        p, r = np.asarray(w["position"], float), np.asarray(w.get("wpr", [math.pi, 0, 0]), float)
        if p.shape != (3,) or r.shape != (3,):
            raise KinrelError(f"trajectory.waypoints[{i}]: expected 3 values for position and wpr")
        out.append(make_transform(wpr_to_matrix(r), p))
    return np.array(out)


def run(args) -> int:
    from kinrel.study.files import load_study
    from kinrel.workspace import RunInterrupted, make_path, trajectory_reliability

    check_common(args)
    if args.points is not None and args.points < 1:
        raise KinrelError(f"--points: expected an integer >= 1, got {args.points}")
    if args.draws is not None and args.draws < 2:
        raise KinrelError(f"--draws: expected an integer >= 2, got {args.draws}")
    files, chunks = out_paths(args.out, "trajectory")
    files = [f for f in files if f.suffix.lower() == ".csv"]
    execution = execution_options(args, chunks)
    study = load_study(args.study)
    from kinrel.cli._common import study_inputs

    check_out(args.out, files, chunks, study_inputs(args.study, study))
    if "trajectory" not in study.raw:
        raise KinrelError("trajectory: the study has no [trajectory] section (see docs/maps.md)")
    from kinrel.study.maps import study_section

    cfg = study_section(study, "trajectory")
    unknown = set(cfg) - _KEYS
    if unknown:
        raise KinrelError(f"trajectory: unknown field(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(_KEYS))}")
    W = _waypoints(study, cfg)
    interp = args.interpolation or cfg.get("interpolation", "linear")
    pts = args.points or cfg.get("points")
    poses = make_path(W, interpolation=interp, points=pts if interp != "none" else None)
    if args.max_step_deg is not None and not 0 < args.max_step_deg <= 360:
        raise KinrelError(f"--max-step-deg: expected a number in (0, 360], got {args.max_step_deg:g}")
    max_step = math.radians(args.max_step_deg) if args.max_step_deg is not None else cfg.get("max_step", math.radians(20))
    if isinstance(max_step, bool) or not isinstance(max_step, (int, float)) or not 0 < max_step <= 2 * math.pi:
        raise KinrelError(f"trajectory.max_step_deg: expected a number in (0, 360], got {cfg.get('max_step')!r}")
    max_step = float(max_step)
    if execution.chunk_size is None and cfg.get("chunk_size") is not None:
        execution = dataclasses.replace(execution, chunk_size=cfg["chunk_size"])
    try:
        with progress_bar(enabled=True) as bar:
            res = trajectory_reliability(
                study.errors, study.tolerance, poses,
                method=args.method or cfg.get("method", "analytic"),
                ci_half_width=args.ci_half_width or float(cfg.get("ci_half_width", 1e-3)),
                seed=args.seed if args.seed is not None else cfg.get("seed", 0),
                r_min=args.r_min if args.r_min is not None else cfg.get("r_min"),
                max_step=max_step, start_branch=args.start_branch or cfg.get("start_branch"),
                operation=not args.no_operation and bool(cfg.get("operation", True)),
                draws=args.draws or int(cfg.get("draws", 4096)),
                per_move=args.per_move or cfg.get("per_move", "conditional"),
                execution=dataclasses.replace(execution, progress=bar), free_axis=cfg.get("free_axis", "none"))
    except RunInterrupted as exc:
        sys.stderr.write(f"kinrel: {exc}\n")
        return 3
    write_outputs(files, res.to_csv)
    summ = res.summary()
    summ["files"] = [str(f) for f in files]
    if args.json:
        summ["per_point"] = {"reliability": res.reliability.tolist(), "half_width": res.half_width.tolist(),
                             "branch": list(res.path.branch)}
        dump_json({"study": study.name, **summ})
        return 0
    print(f"study: {study.name}  ({study.model.name}), {summ['points']} points ({interp}), per-point method {res.method}")
    print(f"  branches used: {', '.join(summ['branches'])}; joint motion {math.degrees(res.path.motion):.1f} deg")
    print(f"  per-point R: min {summ['min_reliability']:.6f} (point {summ['argmin']}), mean {summ['mean_reliability']:.6f}")
    if res.r_min is not None:
        segs = ", ".join(f"{a}-{b}" for a, b in res.below_segments()) or "none"
        print(f"  points with R < {res.r_min}: {summ['below_r_min']} (runs: {segs})")
    if res.operation is not None:
        op = res.operation
        print(f"  whole operation: P(all points succeed) = {op.reliability:.6f}  95% CI [{op.ci[0]:.6f}, {op.ci[1]:.6f}] "
              f"({op.draws} static draws, per-move: {op.per_move})")
        if op.product_of_marginals is not None:
            print(f"    (product of the per-point marginals, which ignores the static dependence: "
                  f"{op.product_of_marginals:.6g})")
    for f in files:
        print(f"  wrote {f}")
    return 0
