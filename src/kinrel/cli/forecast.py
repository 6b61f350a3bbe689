"""``kinrel forecast STUDY.toml``: R(t) as the arm wears, and when to recalibrate."""
from __future__ import annotations

import sys

from kinrel.cli._common import dump_json, progress_bar


def register(sub) -> None:
    p = sub.add_parser(
        "forecast",
        help="reliability over operating time and the recalibration interval",
        description="Forecast R(t) of each target from the study's [degradation] section (Sigma_q(t) = "
        "Sigma_q(0) + beta Phi(t), calibrations as resets). Times in hours.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("--target", metavar="NAME")
    p.add_argument("--points", type=int, default=41, help="points of the R(t) grid (default 41)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from kinrel._core.validation import KinrelError
    from kinrel.study.files import load_study
    from kinrel.study.forecast import forecast_study

    if not 2 <= args.points <= 100_000:
        raise KinrelError(f"--points: expected an integer in [2, 100000], got {args.points}")
    study = load_study(args.study)
    with progress_bar(enabled=not args.json or sys.stderr.isatty()) as bar:
        fc = forecast_study(study, target=args.target, n_times=args.points, progress=bar)
    if args.json:
        dump_json({"study": study.name, **fc.to_dict()})
        return 0
    s = fc.spec
    print(f"study: {study.name}   degradation: k = {s.shape:g}, eta = {s.scale:g} h, gain = {s.gain:.4g} "
          f"(se {s.gain_se:.2g}), gamma = {s.gamma:g} ({s.reset}); {s.source}")
    print(f"R_min = {s.r_min:g}, horizon {s.horizon:g} h")
    for t in fc.targets:
        cross = "never within the horizon" if t.crossing is None else f"{t.crossing:,.0f} h"
        print(f"  {t.target:<12} R(0) = {t.r0:.6f}   R(horizon) = {t.reliability[-1]:.6f} "
              f"[{t.lower[-1]:.6f}, {t.upper[-1]:.6f}]   R < R_min at {cross}")
        if t.schedule_times.size:
            sched = ", ".join(f"{x:,.0f}" for x in t.schedule_times[:8])
            more = " ..." if t.schedule_times.size > 8 else ""
            print(f"  {'':<12} recalibrate at (h): {sched}{more}")
    if s.validation is not None:
        print("  horizon validation (fit on early checks, predict a later one):")
        for r in s.validation.as_dicts():
            print("   " + "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))
    return 0
