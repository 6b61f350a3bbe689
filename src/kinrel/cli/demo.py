"""``kinrel demo [DIR]`` and ``python -m kinrel.cli.demo`` (``make demo``): the FANUC insertion study's HTML report.

The demo study (three targets of a FANUC LR Mate 200iD/7L inserting a peg) and its two
SYNTHETIC data files — a failure log and accuracy checks — ship inside the package
(``kinrel/_demo``; in a source checkout these are links to the files of ``examples/``, the
one copy). ``kinrel demo DIR`` copies the three files into DIR (default ``kinrel-demo``)
and runs the study: the study's analytic estimator plus a Monte Carlo check, the NHPP fit
of the failure log, the degradation fitted to the accuracy checks and a calibration plan
for R_min (:func:`demo_r_min`), written as ``DIR/fanuc_lrmate200id7l_insertion.html``.
``--no-run`` only writes the files and prints the ``kinrel report`` command that makes the report.

``python -m kinrel.cli.demo`` runs the packaged study in place and writes
``out/fanuc_lrmate200id7l_insertion.html`` (relative to the current directory;
``--output`` changes it). Both print where the report is.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

STUDY_FILE = "fanuc_lrmate200id7l_insertion.toml"
FAILURE_LOG = "failure_log_synthetic.csv"
ACCURACY_CHECKS = "accuracy_checks_synthetic.csv"
#: the files of the demo, in kinrel/_demo (package data)
DEMO_FILES = (STUDY_FILE, FAILURE_LOG, ACCURACY_CHECKS)
DEFAULT_DIR = "kinrel-demo"
DEFAULT_OUTPUT = Path("out") / "fanuc_lrmate200id7l_insertion.html"


def demo_data_dir() -> Path:
    """The folder of the packaged demo files (``kinrel/_demo``)."""
    return Path(__file__).resolve().parents[1] / "_demo"


#: the packaged study, its links resolved (in a checkout: the file of examples/)
STUDY = (demo_data_dir() / STUDY_FILE).resolve()


def demo_r_min(study) -> float:
    """The demo's required reliability: 2 % below the lowest first-order R of the targets at t = 0.

    (A demonstration threshold, so that the calibration plan has something to do; a real
    plan takes R_min from the process.)
    """
    from kinrel.reliability import problems
    from kinrel.reliability.analytic.gaussian import probability

    r0 = min(probability(study.tolerance, p.first_order.mean, p.first_order.cov).reliability for p in problems(study))
    return math.floor(0.98 * r0 * 100.0) / 100.0


def write_demo_files(directory) -> list[Path]:
    """Copy the demo study and its data files into ``directory`` (created if missing).

    A file already there with the same content is kept; one that differs is never
    overwritten (:class:`~kinrel.KinrelError` naming it and the way out).

    Returns
    -------
    list of Path
        The study file, the failure log and the accuracy checks, in that order.
    """
    from kinrel._core.files import atomic_write
    from kinrel._core.validation import KinrelError

    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise KinrelError(f"DIR: expected a directory for the demo files, got the file {str(d)!r}; choose another DIR")
    src = demo_data_dir()
    out = []
    for name in DEMO_FILES:
        try:
            data = (src / name).read_bytes()
        except OSError as exc:  # a broken installation: say so instead of a traceback
            raise KinrelError(f"demo data: cannot read {src / name} ({exc.__class__.__name__}); reinstall kinrel") from None
        target = d / name
        if target.exists():
            if not target.is_file() or target.read_bytes() != data:
                raise KinrelError(f"DIR: {str(target)!r} exists and differs from the demo's {name}; "
                                  "choose another DIR or remove the file")
        else:
            d.mkdir(parents=True, exist_ok=True)
            with atomic_write(target, "wb", encoding=None) as f:
                f.write(data)
        out.append(target)
    return out


def run_demo(study_path, output, failure_log=None, accuracy_checks=None, *, prog: str = "kinrel demo") -> int:
    """Run the study at ``study_path`` with its data files and write its report to ``output``."""
    from kinrel import KinrelError
    from kinrel.cli._common import progress_bar
    from kinrel.report import write_report
    from kinrel.study.files import load_study

    extra = {}
    if failure_log is not None and Path(failure_log).exists():
        extra["failure_log"] = failure_log
    t0 = time.perf_counter()
    try:
        study = load_study(study_path)
        if accuracy_checks is not None and Path(accuracy_checks).exists() and "degradation" not in study.raw:
            extra.update(accuracy_checks=accuracy_checks, r_min=demo_r_min(study))
        print(f"{prog}: {study.name} — {study.description}")
        with progress_bar(enabled=True) as bar:
            summary = write_report(study, output, progress=bar, **extra)
    except KinrelError as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        return 2
    for r in summary["results"]:
        ci = "" if "ci" not in r else f"  95% CI [{r['ci'][0]:.4f}, {r['ci'][1]:.4f}]"
        print(f"  {r['target']:<10} {r['method']:<9} R = {r['reliability']:.4f}{ci}")
    for w in summary["warnings"]:
        print(f"  warning: {w}")
    print(f"report written to {Path(output).resolve()}  ({time.perf_counter() - t0:.1f} s)")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="write the demo study and its data files to DIR and make its HTML report",
        description="Copy the FANUC LR Mate 200iD/7L insertion study and its SYNTHETIC failure log and accuracy "
        "checks into DIR, then run the study and write DIR/fanuc_lrmate200id7l_insertion.html.",
    )
    p.add_argument("directory", nargs="?", default=DEFAULT_DIR, metavar="DIR",
                   help=f"where the demo files and the report go (default {DEFAULT_DIR}; created if missing)")
    p.add_argument("--no-run", action="store_true", help="only write the files and print the command that makes the report")
    p.set_defaults(func=_command)


def _command(args) -> int:
    study, log, checks = write_demo_files(args.directory)
    output = Path(args.directory) / Path(STUDY_FILE).with_suffix(".html").name
    print(f"kinrel demo: wrote {', '.join(str(p) for p in (study, log, checks))}")
    if args.no_run:
        from kinrel.study.files import load_study

        r_min = demo_r_min(load_study(study))
        print("make its report with:")
        print(f"  kinrel report {study} --failure-log {log} --accuracy-checks {checks} --r-min {r_min:g} -o {output}")
        return 0
    return run_demo(study, output, log, checks)


def main(argv: list[str] | None = None) -> int:
    """``python -m kinrel.cli.demo``: write the demo report; returns the exit code."""
    data = demo_data_dir()
    ap = argparse.ArgumentParser(prog="python -m kinrel.cli.demo", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(DEFAULT_OUTPUT), help=f"report file (default {DEFAULT_OUTPUT})")
    ap.add_argument("--study", default=str(STUDY), help="study file (default: the FANUC insertion example)")
    args = ap.parse_args(argv)
    return run_demo(args.study, args.output, data / FAILURE_LOG, data / ACCURACY_CHECKS, prog="kinrel demo")


if __name__ == "__main__":
    sys.exit(main())
