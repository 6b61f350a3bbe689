"""``kinrel assess STUDY.toml``: reliability of each target of a study."""
from __future__ import annotations

import sys

import numpy as np

from kinrel._core.validation import KinrelError
from kinrel.cli._common import SAMPLES_HELP, check_samples, dump_json, progress_bar
from kinrel.reliability.registry import ESTIMATORS


def register(sub) -> None:
    p = sub.add_parser(
        "assess",
        help="reliability of a study's targets",
        description="Estimate R = P(pose in tolerance) for each target of a study file. JSON is SI.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--target", metavar="NAME", help="only this target")
    p.add_argument("--method", choices=tuple(ESTIMATORS), help="estimator (default: the study's, else analytic)")
    p.add_argument("--samples", type=int, metavar="N", help=SAMPLES_HELP)
    p.add_argument("--ci-half-width", type=float, metavar="H", help="target 95%% CI half-width on R (default 5e-4)")
    p.add_argument("--rel-ci", type=float, metavar="F", help="target relative half-width on 1 - R (rare events)")
    p.add_argument("--seed", type=int, metavar="S", help="random seed (default 0; the same seed gives the same numbers)")
    p.add_argument("--time-budget", type=float, metavar="S", help="stop sampling after S seconds (the interval says "
                   "what was reached)")
    p.add_argument("--baselines", action="store_true",
                   help="also compute the paper's baselines (worst-case stack-up, joint-clearance Monte Carlo)")
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    p.set_defaults(func=run)


def study_record(study) -> dict:
    return {
        "name": study.name,
        "description": study.description,
        "source": study.source,
        "robot": study.model.name,
        "targets": [t.name for t in study.targets],
        "configurations": {t.name: configuration(t) for t in study.targets},
        "parameters": study.errors.table(),
        "tolerance": study.tolerance.to_dict(),
    }


def configuration(t) -> dict:
    """The joint angles a target is evaluated at (SI, user convention) and how they were found (IK for a pose)."""
    return {"q": [float(v) for v in t.q], "source": t.source, "branch": t.branch,
            "pose": None if t.pose is None else t.pose.tolist()}


def _ms(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds * 1e3:.1f}ms"


def _envelope(study, target, results) -> list:
    """Per result of the first-order ``analytic`` method: its validity indicator (with a warning outside the envelope)."""
    if not any(r.method == "analytic" for r in results):
        return [None] * len(results)
    from kinrel.reliability import problems
    from kinrel.reliability.analytic.secondorder import envelope_warning, first_order_validity

    out = []
    for r, p in zip(results, problems(study, target)):
        v = first_order_validity(p) if r.method == "analytic" else None
        if v is not None:
            v["warning"] = envelope_warning(v)
        out.append(v)
    return out


def run(args) -> int:
    from kinrel.reliability import assess
    from kinrel.study.files import load_study

    check_samples(args)
    if args.time_budget is not None and not (0 < args.time_budget < float("inf")):
        raise KinrelError(f"--time-budget: expected a number of seconds > 0, got {args.time_budget:g}")
    if args.ci_half_width is not None and not (0 < args.ci_half_width < 0.5):
        raise KinrelError(f"--ci-half-width: expected a number in (0, 0.5), got {args.ci_half_width:g}")
    if args.rel_ci is not None and not (0 < args.rel_ci < 1):
        raise KinrelError(f"--rel-ci: expected a number in (0, 1), got {args.rel_ci:g}")
    study = load_study(args.study)
    opts = {"samples": args.samples, "ci_half_width": args.ci_half_width, "rel_ci": args.rel_ci, "seed": args.seed,
            "time_budget": args.time_budget, "baselines": True if args.baselines else None}
    with progress_bar(enabled=not args.json or sys.stderr.isatty()) as bar:
        results = assess(study, target=args.target, method=args.method, progress=bar, **opts)
    envelope = _envelope(study, args.target, results)
    if args.json:
        recs = [r.to_dict() for r in results]
        for rec, v in zip(recs, envelope):
            if v is not None:
                rec["first_order_validity"] = v
        dump_json({"study": study_record(study), "results": recs})
        return 0
    print(f"study: {study.name}  ({study.model.name}, {len(study.errors.names)} random parameters)")
    if study.description:
        print(f"  {study.description}")
    head = (f"  {'target':<12} {'method':<10} {'R':>10} {'95% CI':>23} {'R_pos':>10} {'R_ori':>10} {'1-R':>10} {'N':>10} "
            f"{'time':>9} {'set-up':>9}")
    print(head)
    for r, v in zip(results, envelope):
        ci = "" if r.ci is None else f"[{r.ci[0]:.6f}, {r.ci[1]:.6f}]"
        fmt = lambda v: "" if v is None else f"{v:.6f}"  # noqa: E731
        n = "" if r.samples is None else f"{r.samples:,}"
        print(f"  {r.target:<12} {r.method:<10} {r.reliability:>10.6f} {ci:>23} {fmt(r.position_reliability):>10} "
              f"{fmt(r.orientation_reliability):>10} {r.failure_probability:>10.3e} {n:>10} {r.elapsed_s * 1e3:>7.2f}ms "
              f"{_ms(r.setup_s):>9}")
        t = next((t for t in study.targets if t.name == r.target), None)
        if t is not None and t.pose is not None:
            deg = ", ".join(f"{v:.3f}" for v in np.degrees(t.q))
            print(f"      configuration (IK{'' if t.branch is None else ', branch ' + t.branch}): q = [{deg}] deg")
        for note in r.notes:
            print(f"      note: {note}")
        base = r.details.get("baselines") or {}
        if "worst_case" in base and base["worst_case"].get("reliability") is not None:
            print(f"      baseline: worst-case +-3 sigma stack-up R = {base['worst_case']['reliability']:g} (the paper's "
                  "deterministic check, not a probability: 1 if all parameters at 3 sigma at once stay in tolerance, else 0)")
        if "joint_clearance" in base:
            jc = base["joint_clearance"]
            ci = f" [{jc['ci'][0]:.6f}, {jc['ci'][1]:.6f}]" if jc.get("ci") else ""
            print(f"      baseline: joint-clearance model (joint angles only) R = {jc['reliability']:.6f}{ci}")
        if r.details.get("first_order_bias") is not None:
            sig = "significant" if r.details.get("first_order_bias_significant") else "not significant"
            print(f"      exact - first-order R = {r.details['first_order_bias']:+.2e} ({sig})")
        for w in r.warnings:
            print(f"      warning: {w}")
        if v is not None and v.get("warning"):
            print(f"      warning: {v['warning']}")
    print("  time: the estimate's own work; set-up: one-time loading of compiled code, rules, the problem's compile")
    return 0
