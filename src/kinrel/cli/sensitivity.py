"""``kinrel sensitivity STUDY.toml``: Sobol' indices of failure per group of error sources, per target."""
from __future__ import annotations

from kinrel._core.validation import KinrelError
from kinrel.cli._common import dump_json


def register(sub) -> None:
    p = sub.add_parser(
        "sensitivity",
        help="which error source drives failure (Sobol' indices)",
        description="First-order and total Sobol' indices of the failure indicator 1[X not in tolerance] with respect to "
        "groups of error sources (exact Monte Carlo, pick-freeze), beside the first-order variance shares of the pose. "
        "Cost: N (G + 2) exact evaluations for G groups.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--target", metavar="NAME", help="only this target")
    p.add_argument("--samples", type=int, default=100_000, metavar="N",
                   help="rows of the pick-freeze matrices A and B (default 100000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0; the same seed gives the same numbers)")
    p.add_argument("--confidence", type=float, default=0.95, metavar="C", help="interval level (default 0.95)")
    p.add_argument("--per-parameter", action="store_true", help="one group per parameter instead of the error sources")
    p.add_argument("--group", action="append", default=[], metavar="NAME=P1,P2,...",
                   help="a user group of parameters (repeatable); the others keep their source group")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def _user_groups(specs: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for s in specs:
        name, sep, members = s.partition("=")
        names = [m.strip() for m in members.split(",") if m.strip()]
        if not sep or not name.strip() or not names:
            raise KinrelError(f"--group: expected NAME=PARAM[,PARAM...], got {s!r}")
        if name.strip() in out:
            raise KinrelError(f"--group: the group {name.strip()!r} is given twice")
        out[name.strip()] = names
    return out


def _interval(ci) -> str:
    return f"[{ci[0]:6.3f}, {ci[1]:6.3f}]"


def run(args) -> int:
    from kinrel.reliability.montecarlo import sobol_indices
    from kinrel.reliability.registry import problems
    from kinrel.study.files import load_study

    if args.samples < 2:
        raise KinrelError(f"--samples: expected an integer >= 2, got {args.samples}")
    if args.per_parameter and args.group:
        raise KinrelError("--group: cannot be combined with --per-parameter; use one or the other")
    groups = "parameters" if args.per_parameter else (_user_groups(args.group) or None)
    study = load_study(args.study)
    results = [sobol_indices(p, groups=groups, n=args.samples, seed=args.seed, confidence=args.confidence)
               for p in problems(study, args.target)]
    if args.json:
        dump_json({"study": study.name, "results": [r.to_dict() for r in results]})
        return 0
    pct = f"{args.confidence * 100:g}%"
    print(f"study: {study.name}  ({study.model.name}, {len(study.errors.names)} random parameters)")
    for r in results:
        lo, hi = r.failure_ci
        print(f"\n  target {r.target}: P_f = {r.failure_probability:.4g} [{lo:.4g}, {hi:.4g}], N = {r.samples:,}, "
              f"{r.evaluations:,} evaluations, {r.elapsed_s:.2f} s (set-up {r.setup_s:.2f} s)")
        print(f"    {'group':<16} {'S first':>8} {pct + ' CI':>18} {'S total':>8} {pct + ' CI':>18} "
              f"{'pos share':>9} {'ori share':>9}")
        for g, name in enumerate(r.groups):
            print(f"    {name:<16} {r.first[g]:>8.3f} {_interval(r.first_ci[g]):>18} {r.total[g]:>8.3f} "
                  f"{_interval(r.total_ci[g]):>18} {r.shares['position'][g] * 100:>8.1f}% "
                  f"{r.shares['orientation'][g] * 100:>8.1f}%")
        print(f"    sum of first-order indices {r.first_sum:.3f} {_interval(r.first_sum_ci)}; "
              f"most important (largest total index): {r.most_important}")
        for w in r.warnings:
            print(f"    warning: {w}")
    print("\n  S first: share of the failure variance removed by fixing the group alone; S total: share involving it "
          "(interactions included).\n  pos/ori share: the group's share of the first-order pose variance (linear, no "
          "tolerance).")
    return 0
