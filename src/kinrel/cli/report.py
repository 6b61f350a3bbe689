"""``kinrel report STUDY.toml -o report.html``: one self-contained HTML report of a study."""
from __future__ import annotations

import sys

from kinrel._core.validation import KinrelError
from kinrel.cli._common import SAMPLES_HELP, dump_json, progress_bar


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="HTML report of a study (inputs, results, figures, warnings)",
        description="Run a study (its estimator, plus analytic and a Monte Carlo check where available) and "
        "write one self-contained HTML file that opens offline. JSON is SI.",
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("-o", "--output", metavar="FILE.html", help="report file (default: STUDY name + .html)")
    p.add_argument("--methods", metavar="M1,M2", help="comma-separated estimators (default: the study's, analytic, mc)")
    p.add_argument("--samples", type=int, metavar="N", help=SAMPLES_HELP)
    p.add_argument("--seed", type=int, metavar="S", help="random seed (sampling methods and pose clouds)")
    p.add_argument("--target", metavar="NAME", help="only this target")
    p.add_argument("--cloud-samples", type=int, default=4000, metavar="N",
                   help="exact pose samples per target for the cloud figures (default 4000; 0: none)")
    p.add_argument("--failure-log", metavar="LOG.csv", help="add the cumulative failure curve with its NHPP fit")
    p.add_argument("--accuracy-checks", metavar="CHECKS.csv", help="add R(t) under the fitted degradation")
    p.add_argument("--r-min", type=float, metavar="R", help="required reliability (figures, calibration plan)")
    p.add_argument("--horizon", type=float, metavar="HOURS", help="end of the R(t) plot (h)")
    p.add_argument("--measured", action="append", default=[], metavar="TARGET=FILE",
                   help="repeated measurements of a target (CSV, docs/measurement.md; registered to World): adds the "
                   "measured vs model ellipses and variances (repeatable)")
    p.add_argument("--measured-columns", metavar="COLS", help="column layout of the measurement files, e.g. reflector,x,y,z")
    p.add_argument("--dpi", type=int, default=110, metavar="DPI", help="resolution of the embedded figures")
    p.add_argument("--json", action="store_true", help="print a JSON summary (the path written and the results)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from kinrel.cli._common import check_samples
    from kinrel.report import measured_deviations, write_report
    from kinrel.study.files import load_study

    check_samples(args)
    if args.samples is not None and args.samples <= 0:
        raise KinrelError(f"--samples: expected a positive integer, got {args.samples}")
    if args.cloud_samples < 0:
        raise KinrelError(f"--cloud-samples: expected an integer >= 0, got {args.cloud_samples}")
    if args.r_min is not None and not (0 < args.r_min < 1):
        raise KinrelError(f"--r-min: expected a number in (0, 1), got {args.r_min:g}")
    if not 20 <= args.dpi <= 600:
        raise KinrelError(f"--dpi: expected a number in [20, 600], got {args.dpi}")
    methods = None
    if args.methods:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        if not methods:
            raise KinrelError(f"--methods: expected comma-separated names, got {args.methods!r}")
    study = load_study(args.study)
    measured = {}
    for item in args.measured:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise KinrelError(f"--measured: expected TARGET=FILE, got {item!r}")
        measured[name] = measured_deviations(study, name, path, columns=args.measured_columns)
    out = args.output or str(Path(args.study).with_suffix(".html").name)
    from kinrel.cli._common import check_output_file, study_inputs

    inputs = study_inputs(args.study, study) + [args.failure_log, args.accuracy_checks]
    inputs += [item.partition("=")[2] for item in args.measured]
    check_output_file(out, inputs, name="--output")
    with progress_bar(enabled=True) as bar:
        summary = write_report(
            study, out, methods=methods, samples=args.samples, seed=args.seed, target=args.target,
            cloud_samples=args.cloud_samples, failure_log=args.failure_log, accuracy_checks=args.accuracy_checks,
            r_min=args.r_min, horizon=args.horizon, dpi=args.dpi, progress=bar, measured=measured or None,
        )
    if args.json:
        dump_json(summary)
        return 0
    print(f"report: {summary['report']}")
    for r in summary["results"]:
        ci = "" if "ci" not in r else f"  95% CI [{r['ci'][0]:.6f}, {r['ci'][1]:.6f}]"
        print(f"  {r['target']:<14} {r['method']:<10} R = {r['reliability']:.6f}{ci}")
    for w in summary["warnings"]:
        sys.stderr.write(f"kinrel: warning: {w}\n")
    return 0
